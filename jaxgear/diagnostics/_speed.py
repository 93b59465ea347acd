"""Shaft speed from the vibration itself: a refinement near a stated speed, and a
tacho-less estimate over a plausible range when a file states none.

Both score a candidate speed by the comb of its shaft harmonics in the spectrum of the
whole record (Hann window, interpolated between bins: the main lobe peaks at the line).
The refinement (`estimate_shaft_speed`) sums the comb's power within +-0.5 % of the
stated speed. The tacho-less search (`estimate_speed_range`) must also reject lines that
are not shaft harmonics (resonances, the supply): there the spectrum is first whitened by
its running median and taken in dB, clipped at 0, so one strong line cannot outweigh a
comb, and the score is the comb's mean level.
"""

from __future__ import annotations

import math

import numpy as np

from .._errors import ParameterError

SPEED_HARMONICS = 30  # shaft harmonics of the tacho-less comb: rotor lines reach ~1 kHz
WHITEN_REL = 0.01  # running-median width of the whitening, relative to the comb's reach
RUNNER_UP_REL = 0.005  # a rival comb is one more than 0.5 % of the speed away
#: the combs checked outside the search range, as (p, q): speeds p / q x the best one's
#: (p, q <= 5, in lowest terms). If the speed were p / q x the best, the best comb would
#: meet its lines in 1 of p harmonics and stand about 1 / p as high above the floor of
#: combs that meet none; if the best is the speed, the other meets its lines in 1 of q
#: and stands about 1 / q as high as the best. The other is taken as the speed where it
#: stands more than sqrt(p / q) x as high, the geometric middle of the two.
#: Below the best only q <= 3: combs at 1/4 and 1/5 of the shaft speed meet the cage
#: lines (FTF is about 0.4 x shaft in deep-groove bearings: 0.398 in the SKF 6205) and
#: stood higher than that on 12 of the 15 shared CWRU records at their true speed.
OUTSIDE_RATIOS = tuple(
    sorted(
        (
            (p, q)
            for p in range(1, 6)
            for q in range(1, 6)
            if p != q and math.gcd(p, q) == 1 and (p > q or q <= 3)
        ),
        key=lambda pq: pq[0] / pq[1],
    )
)
#: CWRU motor (2 hp Reliance, 4 poles on 60 Hz): 3 hp load to synchronous speed [rpm]
CWRU_SPEED_RANGE_RPM = (1720.0, 1800.0)


def _positive(v, what: str) -> float:
    if isinstance(v, (str, bytes, bool)):  # float("12000") would pass: a number is asked
        raise ParameterError(f"{what} must be a number, got {v!r}")
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} must be a number, got {v!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(f"{what} must be a positive finite number, got {v!r}")
    return v


#: shaft harmonics 1, 2, 3, 5, 6, 7 this far above the local median (mean, dB) at a trial
#: rate say the record is at that rate (`shaft_comb_db`; the CWRU loader's test for a
#: file whose name states no rate). Measured on the shared CWRU records read at 48 kHz:
#: 15.0-24.5 dB for the three 48 kHz records, -2.1 to 5.4 dB for the twelve 12 kHz ones
#: (read 4x too fast, the "harmonics" fall between the real ones)
RATE_COMB_DB = 10.0


def shaft_comb_db(x, fs: float, shaft_hz: float) -> float | None:
    """Mean level [dB above the local median, `line_db`] of the shaft harmonics 1, 2, 3,
    5, 6, 7 (not 4: a record read 4x too slowly puts its 4th harmonic's multiples there)
    in the spectrum of ``x`` read at ``fs``; None when the record is shorter than 1 s at
    ``fs`` (bins coarser than 1 Hz)."""
    from ._spectra import line_db

    x = np.asarray(x, dtype=float)
    if x.size < fs:
        return None
    amp = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size)))
    df = fs / x.size
    f = np.arange(amp.size) * df
    out = []
    for h in (1, 2, 3, 5, 6, 7):
        fh = h * shaft_hz
        if fh > 0.45 * fs:
            break
        w = max(2, int(0.005 * fh / df))  # the speed may drift 0.5 %
        out.append(line_db(f, amp, fh, tol_bins=w, median_hz=max(5.0, 0.1 * fh))[0])
    return float(np.mean(out)) if out else None


def estimate_shaft_speed(
    x, fs: float, nominal: float, rel_range: float = 0.005, harmonics: int = 10
) -> float:
    """Shaft speed [Hz] within +-rel_range of ``nominal``: the comb of its first
    harmonics with the most power in the spectrum (interpolated between bins). Returns
    ``nominal`` if no comb stands out (2x the median over the search range) or the best
    lies on an end of the range (a slope of the spectrum, or a comb outside the range,
    not a peak within it: with no shaft lines, as in a simulation of a balanced rotor,
    it used to return an end, 0.5 % off). The range is narrow on purpose: recordings
    drift a little from their nominal speed, and a wide search locks onto other
    machine lines. On the 17 shared records (whole, a quarter, 0.5 s) no estimate lies
    on an end."""
    x = np.asarray(x, dtype=float)
    power = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size))) ** 2
    df = fs / x.size
    grid = nominal * (1 + np.linspace(-rel_range, rel_range, 201))
    score = np.zeros(grid.size)
    for h in range(1, harmonics + 1):
        score += np.interp(h * grid, np.arange(power.size) * df, power)
    best = int(np.argmax(score))
    interior = 0 < best < grid.size - 1
    return float(grid[best]) if interior and score[best] > 2 * np.median(score) else float(nominal)


def estimate_speed_range(
    x, fs: float, low_hz: float, high_hz: float, *, harmonics: int = SPEED_HARMONICS
) -> tuple[float, dict]:
    """Tacho-less shaft speed [Hz] in [low_hz, high_hz]: the comb of the first
    ``harmonics`` shaft harmonics with the highest mean whitened level (module notes).

    Returns:
        (speed [Hz], info) with info ``method``, ``low_hz``, ``high_hz``, ``score_db``
        (the best comb's mean level above the running median), ``runner_up_db`` (the
        best comb more than `RUNNER_UP_REL` away) and ``confidence`` in [0, 1]: 1 -
        runner_up / best (0: two combs as good, 1: no rival at all). A comb at a
        simple ratio p / q to the best one, outside the range, that stands more than
        sqrt(p / q) x as high as the best above the floor of the range's combs (their
        median; `OUTSIDE_RATIOS`) sets the confidence to 0 and is
        reported (``outside_range_hz``, ``outside_range_db``): the range probably misses
        the speed, and the best comb is a sub- or super-harmonic comb of it.
    """
    import scipy.ndimage

    fs = _positive(fs, "fs (the sample rate)")
    low_hz = _positive(low_hz, "speed range low")
    high_hz = _positive(high_hz, "speed range high")
    if not low_hz < high_hz:
        raise ParameterError(f"speed range must have low < high, got {low_hz:g}, {high_hz:g}")
    if high_hz >= fs / 2:
        raise ParameterError(f"speed range {high_hz:g} Hz is above fs/2 = {fs / 2:g} Hz")
    x = np.asarray(x, dtype=float)
    power = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size))) ** 2
    df = fs / x.size
    f = np.arange(power.size) * df
    width = max(5, int(WHITEN_REL * high_hz * harmonics / df) | 1)
    base = scipy.ndimage.median_filter(power, size=width, mode="nearest")
    tiny = np.finfo(float).tiny
    level = np.clip(10 * np.log10(np.maximum(power, tiny) / np.maximum(base, tiny)), 0, None)
    h = np.arange(1, harmonics + 1)
    step = df / (2 * harmonics)  # the top harmonic moves half a bin per step
    grid = np.arange(low_hz, high_hz + step, step)

    def comb(speeds):  # each speed's mean whitened level over its harmonics [dB]
        hf = h[None, :] * speeds[:, None]
        ok = hf < f[-1]
        vals = np.where(ok, np.interp(hf, f, level), 0.0)
        return vals.sum(axis=1) / np.maximum(ok.sum(axis=1), 1)

    score = comb(grid)
    best = int(np.argmax(score))
    far = np.abs(grid - grid[best]) > RUNNER_UP_REL * grid[best]
    runner = float(np.max(score[far])) if far.any() else 0.0
    top = float(score[best])
    # the range may miss the speed: a comb at a simple ratio to the best one, outside
    # the range, that stands higher (the best is then that speed's sub- or
    # super-harmonic comb)
    ratio = np.asarray([p / q for p, q in OUTSIDE_RATIOS])
    others = grid[best] * ratio
    keep = ((others < low_hz) | (others > high_hz)) & (others > 4 * df) & (others < 0.45 * fs)
    others, ratio = others[keep], ratio[keep]
    # above the floor of combs that meet no lines (the median over the range), each
    # comb's level over what it needs to count as the speed
    floor = float(np.median(score))
    raw = comb(others) if others.size else np.zeros(0)
    outside = (raw - floor) / np.sqrt(ratio)
    info = {
        "method": f"tacho-less comb of {harmonics} shaft harmonics (whitened spectrum)",
        "low_hz": round(low_hz, 4),
        "high_hz": round(high_hz, 4),
        "score_db": round(top, 2),
        "runner_up_db": round(runner, 2),
        "confidence": round(max(0.0, 1.0 - runner / top), 3) if top > 0 else 0.0,
    }
    if outside.size and outside.max() > top - floor:
        k = int(np.argmax(np.where(outside > top - floor, raw, -np.inf)))  # the strongest
        info["confidence"] = 0.0
        info["outside_range_hz"] = round(float(others[k]), 4)
        info["outside_range_db"] = round(float(raw[k]), 2)
    return float(grid[best]), info


#: a stated speed is doubted when a shaft comb at a simple ratio to it (`OUTSIDE_RATIOS`),
#: or at 60x or 1/60 of it (rpm and Hz confused), stands higher than its own by this [dB]
DOUBT_DB = 3.0


def stated_speed_doubt(x, fs: float, shaft_hz: float) -> str | None:
    """Why a stated shaft speed [Hz] looks wrong, or None: the tacho-less search over
    +-5 % of it (`estimate_speed_range`) finds a shaft comb at a simple ratio to it that
    stands higher, or the comb at 60x or 1/60 of it (an RPM written as Hz, or the
    reverse) stands `DOUBT_DB` higher than its own. A check only: the stated speed is
    still used (helper-38: an RPM variable of 29.95 and a half speed read silently)."""
    x = np.asarray(x, dtype=float)
    if x.size < fs:  # bins coarser than 1 Hz: shaft combs do not resolve
        return None

    def search(centre):
        lo, hi = 0.95 * centre, 1.05 * centre
        if hi * SPEED_HARMONICS >= 0.45 * fs or lo * x.size / fs < 8:  # no comb to read
            return None
        return estimate_speed_range(x, fs, lo, hi)

    own = search(shaft_hz)
    if own is None:  # too slow (or fast) to read: only the unit slip can be told
        other = search(60.0 * shaft_hz)
        if other is not None and other[1]["confidence"] >= 0.5:
            return (f"a clear shaft series stands at {other[0]:.4g} Hz, 60x the stated "
                    f"{shaft_hz:.4g} Hz: rpm written where Hz are asked?")  # fmt: skip
        return None
    found, info = own
    if "outside_range_hz" in info:
        return (f"a shaft series at {info['outside_range_hz']:.4g} Hz stands higher than the "
                f"one at the stated {shaft_hz:.4g} Hz: is the speed a multiple or fraction "
                "of the true one?")  # fmt: skip
    for factor, what in ((60.0, "rpm written where Hz are asked"),
                         (1 / 60.0, "Hz written where rpm are asked")):  # fmt: skip
        other = search(shaft_hz * factor)
        if other is not None and other[1]["score_db"] > info["score_db"] + DOUBT_DB:
            return (f"the shaft series at {other[0]:.4g} Hz ({factor:g}x the stated "
                    f"{shaft_hz:.4g} Hz) stands {other[1]['score_db'] - info['score_db']:.1f} "
                    f"dB higher: {what}?")  # fmt: skip
    return None
