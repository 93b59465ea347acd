"""Bearing diagnostics: pre-whitening, shaft-speed estimate, fault-line scoring, verdict.

The chain follows Randall & Antoni (MSSP 25 (2011) 485-520) and the seed paper's
section 5: cepstrum pre-whitening (optional), a band chosen by the fast kurtogram,
the squared envelope spectrum (SES) of that band, and the level of each
characteristic line in dB above the local median of the SES.

Verdict: each fault family has a score, the mean over its first `HARMONICS` harmonics
of the line level (negative levels count as 0): outer = BPFO, inner = BPFI, ball =
2xBSF. The largest score wins if it reaches `VERDICT_DB`, otherwise the verdict is
``none``; the margin is the winner's lead over the runner-up. The band is the
kurtogram's best; if its SES shows no fault, the next `TOP_BANDS` - 1 most impulsive
bands are tried in order (impulsiveness can come from sources other than the bearing),
and the first that shows one is kept. Averaging harmonics keeps a single coincident
line (e.g. a BPFI sideband landing on 2xBSF) from deciding.

A record the analysis cannot resolve is a `ParameterError` naming why (`check_record`):
a rate or speed that is not a positive finite number, fault lines too close to the
Nyquist frequency for an envelope band to hold them, a record shorter than
`MIN_DURATION` or `MIN_SAMPLES`, or a flat signal. Every number of a `Diagnosis` is
finite.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ._errors import ParameterError
from ._geometry import BearingGeometry
from ._kinematics import fault_frequencies
from ._kurtogram import envelope_kurtosis, kurtogram
from ._spectra import squared_envelope_spectrum

HARMONICS = 3
VERDICT_DB = 10.0
TOP_BANDS = 3
ROUTES = ("raw", "cpw", "drs")
DEFAULT_ROUTES = ("raw", "drs")
#: The DRS route is skipped when the random part holds less than this fraction of the
#: record's variance: a noise-free simulated gearbox keeps ~3e-6 of it (its DRS band
#: choice is then residue and gave a false outer-race verdict); the 15 shared CWRU
#: records keep 0.07-0.78.
DRS_MIN_FRACTION = 0.01
CLEAR_DB = 15.0
MIN_MARGIN_DB = 2.0  # a lead under this is a guess between families: verdict none
CLEAR_MARGIN_DB = 5.0
LINE_TOL = 0.006  # relative search half-width of a line: recordings drift (MFPT: -0.46 %)
SHAFT_GUARD = 0.004  # relative half-width about shaft harmonics left out of a fault line's search
SHAFT_LINE_RATIO = 2.0  # a shaft harmonic guards its bins if it stands 6 dB above the median
BALL_TOL = (0.015, 0.006)  # ball and cage lines: below, by the rolling elements' slip
FAMILIES = {"outer": "bpfo", "inner": "bpfi", "ball": "2xbsf"}
MIN_DURATION = 0.5  # s: SES bins of 2 Hz or finer, so each line's +-10 Hz has >= 7 bins
MIN_SAMPLES = 2048  # the kurtogram's narrowest bands (fs/128) hold >= 16 samples
MIN_BAND_HZ = 600.0  # narrowest envelope band the kurtogram may choose
SPEED_HARMONICS = 30  # shaft harmonics of the speed comb


def _number(v, what: str) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} must be a number, got {v!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(f"{what} must be a positive finite number, got {v!r}")
    return v


def check_record(x, fs: float, geometry: BearingGeometry, shaft_hz: float) -> None:
    """Raise `ParameterError` if the record cannot be diagnosed: ``fs`` or
    ``shaft_hz`` not positive and finite, fault lines too high for the rate (an
    envelope band of max(600 Hz, 3x the highest line) must fit below fs/2), a record
    shorter than max(`MIN_SAMPLES`, `MIN_DURATION` fs), a flat or non-finite signal."""
    fs = _number(fs, "fs (the sample rate)")
    shaft_hz = _number(shaft_hz, "shaft speed")
    x = np.asarray(x, dtype=float)
    ff = fault_frequencies(geometry, shaft_hz).as_dict()
    top = max(("bpfo", "bpfi", "2xbsf"), key=lambda k: float(ff[k]))
    need = max(MIN_BAND_HZ, 3 * float(ff[top]))
    if need > fs / 2:
        raise ParameterError(
            f"fs = {fs:g} Hz is too low for shaft speed {shaft_hz:g} Hz: the envelope band "
            f"must be at least {need:g} Hz wide (max(600 Hz, 3x {top.upper()} = "
            f"{float(ff[top]):.4g} Hz)), more than fs/2 = {fs / 2:g} Hz; check the sample "
            "rate and the shaft speed"
        )
    n_min = max(MIN_SAMPLES, math.ceil(MIN_DURATION * fs))
    if x.ndim != 1 or x.size < n_min:
        raise ParameterError(
            f"record too short to diagnose: {x.size} samples ({x.size / fs:.3g} s at "
            f"{fs:g} Hz); at least {n_min} samples (max({MIN_DURATION:g} s, {MIN_SAMPLES} "
            "samples)) are needed"
        )
    if not np.all(np.isfinite(x)):
        raise ParameterError("the signal has non-finite values")
    if not np.ptp(x) > 0:
        raise ParameterError(
            f"the signal is flat (every sample is {x[0]:g}): no vibration to diagnose"
        )


def prewhiten(x) -> np.ndarray:
    """Cepstrum pre-whitening (Randall & Sawalhi): ifft(X / |X|), real part."""
    x = np.asarray(x, dtype=float)
    spec = np.fft.fft(x - x.mean())
    return np.real(np.fft.ifft(spec / np.maximum(np.abs(spec), 1e-300)))


def orders(freqs, shaft_hz: float) -> np.ndarray:
    """Frequency axis [Hz] as orders of the shaft speed."""
    return np.asarray(freqs) / shaft_hz


def estimate_shaft_speed(
    x, fs: float, nominal: float, rel_range: float = 0.005, harmonics: int = SPEED_HARMONICS
) -> float:
    """Shaft speed [Hz] within +-rel_range of ``nominal``: `estimate_speed_range` over
    that range. Returns ``nominal`` if no comb stands out (its mean whitened level
    under 1 dB). The range is narrow on purpose: recordings drift a little from their
    nominal speed, and a wide search locks onto other machine lines."""
    nominal = _number(nominal, "shaft speed")
    speed, info = estimate_speed_range(
        x, fs, nominal * (1 - rel_range), nominal * (1 + rel_range), harmonics=harmonics
    )
    return speed if info["score_db"] >= 1.0 else float(nominal)


@dataclasses.dataclass(frozen=True)
class Diagnosis:
    """Result of `diagnose` (JSON-ready with `as_dict`).

    ``band_hz``, ``kurtosis``, ``lines`` and ``route`` are those of the envelope
    spectrum that decided (the winning family's best); ``scores`` are each family's
    best over every route and band tried; ``evidence`` splits the deciding spectrum's
    family levels into fundamental, harmonics and sidebands; ``confidence`` is
    ``clear`` (winner >= `CLEAR_DB` and margin >= `CLEAR_MARGIN_DB`), ``weak`` or
    ``none``; ``speed`` says where the shaft speed came from; ``candidates`` lists each
    route and band tried with its scores.
    """

    fs: float
    shaft_hz: float
    band_hz: tuple[float, float]
    kurtosis: float
    lines: dict  # name -> {"hz", "db", "peak_hz"} (fundamentals, harmonics, sidebands)
    scores: dict  # family -> dB
    verdict: str
    margin_db: float
    route: str = "raw"
    evidence: dict = dataclasses.field(default_factory=dict)
    confidence: str = "none"
    speed: dict = dataclasses.field(default_factory=dict)
    candidates: list = dataclasses.field(default_factory=list)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _line(f, s, hz, shaft, tol, *, avoid_shaft=True):
    """(dB above the local median, peak frequency) of the SES ``s`` near ``hz``: the
    largest bin within hz (1 - tol[0]) .. hz (1 + tol[1]) (at least one bin either
    side), leaving out, with ``avoid_shaft``, the bins within 2 of a shaft harmonic (a
    fault line is not a shaft line, and lines of shaft-locked sources are common in an
    SES); the median is over hz +- max(10 Hz, hz / 2), less the search window."""
    df = f[1] - f[0]
    k0 = min(max(int(round(hz / df)), 1), len(s) - 1)
    lo = max(1, min(k0 - 1, int(np.floor(hz * (1 - tol[0]) / df))))
    hi = min(len(s) - 1, max(k0 + 1, int(np.ceil(hz * (1 + tol[1]) / df))))
    k = np.arange(lo, hi + 1)
    half = max(10.0, 0.5 * hz)
    win = (np.abs(f - hz) <= half) & ((np.arange(len(s)) < lo) | (np.arange(len(s)) > hi))
    win[0] = False
    if not win.any():
        return 0.0, float(hz)
    tiny = np.finfo(float).tiny
    med = max(float(np.median(s[win])), tiny)
    if avoid_shaft:
        # leave out the bins about a shaft harmonic that is itself a line of this SES
        # (>= 6 dB above the local median); a harmonic that is not there guards nothing
        # (UNSW's BPFI, 71.1 Hz at 10 Hz, sits a bin from the 7th)
        order = k * df / shaft
        m = np.round(order)
        near = np.abs(order - m) * shaft <= np.maximum(2 * df, SHAFT_GUARD * k * df)
        k_m = np.clip(np.round(m * shaft / df).astype(int), 0, len(s) - 1)
        present = s[k_m] >= SHAFT_LINE_RATIO * med
        k = k[~(near & present) | (m == 0)]
    if k.size == 0:
        return 0.0, float(hz)
    j = k[int(np.argmax(s[k]))]
    return float(20.0 * np.log10(max(float(s[j]), tiny) / med)), float(f[j])


def _db(lines, key):
    if key not in lines or "shared_with" in lines[key]:
        return 0.0
    return max(lines[key]["db"], 0.0)


def _family_lines(name: str) -> list[str]:
    side = "shaft" if name == "bpfi" else "ftf"
    return [name, f"2x{name}", f"3x{name}", f"{name}-{side}", f"{name}+{side}"]


def attribute_shared_peaks(lines: dict, df: float) -> None:
    """Mark (``shared_with``) the lines whose peak is another family's peak (within
    1.5 bins), keeping it for the family whose predicted frequency is nearer (relative):
    e.g. the SKF 6203's 2xBSF lies 1 % from BPFI - shaft, and one SES peak must not
    count for two families."""
    owner = {k: fam for fam, name in FAMILIES.items() for k in _family_lines(name) if k in lines}
    keys = sorted(owner)
    for i, a in enumerate(keys):
        for b in keys[i + 1 :]:
            if owner[a] == owner[b]:
                continue
            la, lb = lines[a], lines[b]
            if abs(la["peak_hz"] - lb["peak_hz"]) > 1.5 * df:
                continue
            ra = abs(la["peak_hz"] - la["hz"]) / la["hz"]
            rb = abs(lb["peak_hz"] - lb["hz"]) / lb["hz"]
            loser, winner = (a, b) if ra > rb else (b, a)
            lines[loser]["shared_with"] = winner


def family_evidence(lines: dict) -> dict:
    """Per family: ``fundamental``, ``harmonics`` (mean of the 2nd and 3rd) and
    ``sidebands`` (inner: the better of BPFI -+ shaft; ball: of 2xBSF -+ FTF; outer: of
    BPFO -+ FTF, which a fault fixed in the load zone does not have), in dB, >= 0."""
    out = {}
    for family, name in FAMILIES.items():
        side = {"outer": "ftf", "inner": "shaft", "ball": "ftf"}[family]
        out[family] = {
            "fundamental": round(_db(lines, name), 2),
            "harmonics": round(0.5 * (_db(lines, f"2x{name}") + _db(lines, f"3x{name}")), 2),
            "sidebands": round(max(_db(lines, f"{name}-{side}"), _db(lines, f"{name}+{side}")), 2),
        }
    return out


def family_scores(lines: dict) -> dict:
    """Family scores [dB]: the mean over the first `HARMONICS` harmonics of the line
    levels (each >= 0); an inner-race fault passes through the load zone once a shaft
    turn, so its score also averages in its better shaft sideband (a BPFI-like line
    with no sideband, e.g. a sideband of an outer-race series, counts for less)."""
    scores = {}
    for family, name in FAMILIES.items():
        vals = [_db(lines, name)] + [_db(lines, f"{h}x{name}") for h in range(2, HARMONICS + 1)]
        if family == "inner":
            vals.append(max(_db(lines, "bpfi-shaft"), _db(lines, "bpfi+shaft")))
        scores[family] = round(float(np.mean(vals)), 2)
    return scores


def score_lines(
    x, fs: float, geometry: BearingGeometry, shaft_hz: float, band: tuple[float, float]
) -> tuple[dict, dict, str, float]:
    """Line levels of the SES of ``band``, family scores, verdict and margin."""
    f, s = squared_envelope_spectrum(np.asarray(x, dtype=float), fs, band)
    return score_ses(np.asarray(f), np.asarray(s), geometry, shaft_hz)


def score_ses(f, s, geometry: BearingGeometry, shaft_hz: float) -> tuple[dict, dict, str, float]:
    """`score_lines` on a computed SES (frequencies ``f``, magnitude ``s``)."""
    ff = {k: float(v) for k, v in fault_frequencies(geometry, shaft_hz).as_dict().items()}
    lines = {}

    def level(name, hz, tol):
        if hz >= f[-1] * 0.9:
            return
        db, peak = _line(f, s, hz, shaft_hz, tol, avoid_shaft=name != "shaft")
        lines[name] = {"hz": round(hz, 3), "db": round(db, 2), "peak_hz": round(peak, 3)}

    for name in ("ftf", "bpfo", "bpfi", "bsf", "2xbsf"):
        tol = BALL_TOL if name in ("ftf", "bsf", "2xbsf") else (LINE_TOL, LINE_TOL)
        for h in range(1, HARMONICS + 1):
            level(name if h == 1 else f"{h}x{name}", h * ff[name], tol)
    level("shaft", ff["shaft"], (LINE_TOL, LINE_TOL))
    for sign, tag in ((-1, "-"), (1, "+")):
        level(f"bpfi{tag}shaft", ff["bpfi"] + sign * ff["shaft"], (LINE_TOL, LINE_TOL))
        level(f"2xbsf{tag}ftf", ff["2xbsf"] + sign * ff["ftf"], BALL_TOL)
        level(f"bpfo{tag}ftf", ff["bpfo"] + sign * ff["ftf"], (LINE_TOL, LINE_TOL))
    attribute_shared_peaks(lines, float(f[1] - f[0]))
    scores = family_scores(lines)
    ranked = sorted(scores, key=scores.get, reverse=True)
    top, second = scores[ranked[0]], scores[ranked[1]]
    verdict = ranked[0] if top >= VERDICT_DB else "none"
    return lines, scores, verdict, round(top - second, 2)


def route_signal(x, fs: float, route: str) -> np.ndarray:
    """The record as a route of Smith & Randall's benchmark sees it: ``raw``; ``cpw``
    (cepstrum pre-whitening); ``drs`` (the random part after discrete/random
    separation, `jaxgear._drs.drs`)."""
    if route == "raw":
        return np.asarray(x, dtype=float)
    if route == "cpw":
        return prewhiten(x)
    if route == "drs":
        from ._drs import drs

        return drs(x, fs)[0]
    raise ParameterError(f"unknown route {route!r}; expected one of {', '.join(ROUTES)}")


def diagnose(
    x,
    fs: float,
    geometry: BearingGeometry,
    shaft_hz: float | None,
    *,
    estimate_speed: bool = True,
    speed_range: tuple[float, float] | None = None,
    band: tuple[float, float] | None = None,
    max_level: int = 6,
    whiten: bool = False,
    routes: tuple[str, ...] | None = None,
) -> Diagnosis:
    """Diagnose one record: speed, kurtogram bands per route, SES line scoring, verdict.

    Args:
        x: signal. fs: sample rate [Hz]. geometry: the bearing.
        shaft_hz: nominal speed [Hz]; None: estimated tacho-less over ``speed_range``.
        estimate_speed: refine ``shaft_hz`` from the spectrum (+-0.5 %).
        speed_range: (low, high) [Hz] for the tacho-less estimate (needed when
            ``shaft_hz`` is None).
        band: envelope band [Hz]; default the kurtogram's choice among bands at least
            max(600 Hz, 3x the highest fault line) wide.
        whiten: cepstrum pre-whitening only (the same as ``routes=("cpw",)``).
        routes: signal routes tried (`route_signal`); default `DEFAULT_ROUTES`.
    """
    x = np.asarray(x, dtype=float)
    if shaft_hz is None:
        if speed_range is None:
            raise ParameterError("no shaft speed: give shaft_hz or a speed_range to search")
        lo, hi = (_number(v, "speed range") for v in speed_range)
        check_record(x, fs, geometry, hi)
        found, info = estimate_speed_range(x, fs, lo, hi)
        shaft_hz, speed_info = found, {"source": "estimated", **info}
    else:
        speed_info = {"source": "given", "nominal_hz": float(shaft_hz)}
    check_record(x, fs, geometry, shaft_hz)
    fs, shaft_hz = float(fs), float(shaft_hz)
    speed = estimate_shaft_speed(x, fs, shaft_hz) if estimate_speed else float(shaft_hz)
    speed_info["refined"] = bool(estimate_speed)
    speed_info["hz"] = round(speed, 4)
    speed_info["rpm"] = round(60 * speed, 2)
    routes = ("cpw",) if whiten and routes is None else (routes or DEFAULT_ROUTES)
    ff = fault_frequencies(geometry, speed).as_dict()
    min_bw = max(MIN_BAND_HZ, 3 * max(float(ff["bpfi"]), float(ff["2xbsf"]), float(ff["bpfo"])))
    if band is not None:
        lo, hi = (float(b) for b in band)
        if not (0 <= lo < hi <= fs / 2):
            raise ParameterError(f"band must satisfy 0 <= low < high <= fs/2, got {band!r}")
    results = []  # (route, band, kurtosis, lines, scores)
    xv = float(np.var(np.asarray(x, dtype=float)))
    for route in list(routes):
        y = route_signal(x, fs, route)
        if route == "drs" and len(routes) > 1 and float(np.var(y)) < DRS_MIN_FRACTION * xv:
            # an (almost) deterministic record: its "random part" is residue, not signal
            routes = tuple(r for r in routes if r != "drs")
            continue
        if band is not None:
            spec = np.fft.fft(y - y.mean())
            k = np.arange(int(np.ceil(lo * y.size / fs)), int(np.floor(hi * y.size / fs)) + 1)
            kurt = envelope_kurtosis(spec[k])
            candidates = [((lo, hi), kurt if np.isfinite(kurt) else 0.0)]
        else:  # the kurtogram's most impulsive bands
            candidates = kurtogram(y, fs, max_level=max_level, min_bandwidth=min_bw).top(TOP_BANDS)
        for b, k in candidates:
            b = (max(b[0], 1.0), b[1])
            lines, scores, _, _ = score_lines(y, fs, geometry, speed, b)
            results.append((route, b, float(k), lines, scores))
    chosen = []  # per route: its first band (most impulsive first) that shows a fault
    for route in routes:
        mine = [r for r in results if r[0] == route]
        shows = [r for r in mine if max(r[4].values()) >= VERDICT_DB]
        chosen.append(shows[0] if shows else mine[0])
    route, b, k, lines, scores = max(chosen, key=lambda r: max(r[4].values()))
    ranked = sorted(scores, key=scores.get, reverse=True)
    top, second = scores[ranked[0]], scores[ranked[1]]
    verdict = ranked[0] if top >= VERDICT_DB and top - second >= MIN_MARGIN_DB else "none"
    margin = round(top - second, 2)
    confidence = (
        "none"
        if verdict == "none"
        else ("clear" if top >= CLEAR_DB and margin >= CLEAR_MARGIN_DB else "weak")
    )
    numbers = [speed, k, margin, *b, *scores.values()]
    numbers += [v for d in lines.values() for v in d.values() if not isinstance(v, str)]
    if not all(math.isfinite(v) for v in numbers):  # cannot happen after check_record
        raise ParameterError("the diagnosis has non-finite values: the record is degenerate")
    tried = [
        {
            "route": r,
            "band_hz": [round(bb[0], 1), round(bb[1], 1)],
            "kurtosis": round(kk, 3),
            "scores": sc,
        }
        for r, bb, kk, _, sc in results
    ]
    return Diagnosis(
        fs,
        speed,
        (float(b[0]), float(b[1])),
        float(k),
        lines,
        scores,
        verdict,
        margin,
        route,
        family_evidence(lines),
        confidence,
        speed_info,
        tried,
    )


def estimate_speed_range(
    x,
    fs: float,
    low_hz: float,
    high_hz: float,
    *,
    harmonics: int = SPEED_HARMONICS,
    mains_hz: float | None = None,
) -> tuple[float, dict]:
    """Tacho-less shaft speed [Hz] in [low_hz, high_hz]: the comb of the first
    ``harmonics`` shaft harmonics with the most evidence in the spectrum.

    The spectrum (Hann, whole record) is whitened by its running median (1 % of the
    frequency), taken in dB and clipped at 0, so that one strong line (a resonance, the
    supply) cannot outweigh a comb; with ``mains_hz`` the bins within 0.25 Hz of the
    supply's harmonics are dropped (an induction motor's synchronous speed is a
    sub-multiple of the supply, just above its running speed). A candidate's score is
    the mean over harmonics of the whitened level (interpolated between bins: the
    Hann window's main lobe makes it peak at the line).

    Returns (speed, info) with info: ``low_hz``, ``high_hz``, ``score_db`` (the best
    comb's mean level), ``runner_up_db`` (the best comb more than 0.5 % away),
    ``confidence`` in [0, 1] (1 - runner_up / best), ``method``.
    """
    import scipy.ndimage

    low_hz, high_hz = _number(low_hz, "speed range low"), _number(high_hz, "speed range high")
    if not low_hz < high_hz:
        raise ParameterError(f"speed range must have low < high, got {low_hz:g}, {high_hz:g}")
    x = np.asarray(x, dtype=float)
    power = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size))) ** 2
    df = fs / x.size
    f = np.arange(power.size) * df
    width = max(5, int(0.01 * high_hz * harmonics / df) | 1)
    base = scipy.ndimage.median_filter(power, size=width, mode="nearest")
    level = np.clip(10 * np.log10(np.maximum(power, 1e-300) / np.maximum(base, 1e-300)), 0, None)
    if mains_hz:
        near = np.abs(f - mains_hz * np.round(f / mains_hz)) <= max(0.25, 1.5 * df)
        level[near & (f > 0.5 * mains_hz)] = 0.0
    h = np.arange(1, harmonics + 1)
    step = df / (2 * harmonics)
    grid = np.arange(low_hz, high_hz + step, step)
    hf = h[None, :] * grid[:, None]
    ok = hf < f[-1]
    vals = np.where(ok, np.interp(hf, f, level), 0.0)
    score = vals.sum(axis=1) / np.maximum(ok.sum(axis=1), 1)
    best = int(np.argmax(score))
    far = np.abs(grid - grid[best]) > 0.005 * grid[best]
    runner = float(np.max(score[far])) if far.any() else 0.0
    top = float(score[best])
    info = {
        "method": f"tacho-less comb of {harmonics} shaft harmonics",
        "low_hz": round(low_hz, 4),
        "high_hz": round(high_hz, 4),
        "score_db": round(top, 2),
        "runner_up_db": round(runner, 2),
        "confidence": round(1.0 - runner / top, 3) if top > 0 else 0.0,
    }
    return float(grid[best]), info
