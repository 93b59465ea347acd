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

from .._errors import ParameterError
from .._physics.geometry import BearingGeometry
from .._physics.kinematics import fault_frequencies
from ._kurtogram import envelope_kurtosis, kurtogram
from ._spectra import line_db, squared_envelope_spectrum

HARMONICS = 3
VERDICT_DB = 10.0
TOP_BANDS = 3
LINE_TOL = 0.006  # relative search half-width of a line: recordings drift (MFPT: -0.46 %)
FAMILIES = {"outer": "bpfo", "inner": "bpfi", "ball": "2xbsf"}
MIN_DURATION = 0.5  # s: SES bins of 2 Hz or finer, so each line's +-10 Hz has >= 7 bins
MIN_SAMPLES = 2048  # the kurtogram's narrowest bands (fs/128) hold >= 16 samples
MIN_BAND_HZ = 600.0  # narrowest envelope band the kurtogram may choose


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
    x, fs: float, nominal: float, rel_range: float = 0.005, harmonics: int = 10
) -> float:
    """Shaft speed [Hz] within +-rel_range of ``nominal``: the comb of its first
    harmonics with the most power in the spectrum (interpolated between bins). Returns
    ``nominal`` if no comb stands out (2x the median over the search range). The range
    is narrow on purpose: recordings drift a little from their nominal speed, and a
    wide search locks onto other machine lines."""
    x = np.asarray(x, dtype=float)
    power = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size))) ** 2
    df = fs / x.size
    grid = nominal * (1 + np.linspace(-rel_range, rel_range, 201))
    score = np.zeros(grid.size)
    for h in range(1, harmonics + 1):
        score += np.interp(h * grid, np.arange(power.size) * df, power)
    best = int(np.argmax(score))
    return float(grid[best]) if score[best] > 2 * np.median(score) else float(nominal)


@dataclasses.dataclass(frozen=True)
class Diagnosis:
    """Result of `diagnose` (JSON-ready with `as_dict`)."""

    fs: float
    shaft_hz: float
    band_hz: tuple[float, float]
    kurtosis: float
    lines: dict  # name -> {"hz", "db"} (fundamentals, harmonics "2xbpfo"..., sidebands)
    scores: dict  # family -> dB
    verdict: str
    margin_db: float

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def score_lines(
    x, fs: float, geometry: BearingGeometry, shaft_hz: float, band: tuple[float, float]
) -> tuple[dict, dict, str, float]:
    """Line levels of the SES of ``band``, family scores, verdict and margin."""
    f, s = squared_envelope_spectrum(np.asarray(x, dtype=float), fs, band)
    s = np.asarray(s)
    ff = fault_frequencies(geometry, shaft_hz).as_dict()
    df = f[1] - f[0]
    lines = {}

    def level(name, hz):
        tol = max(1, int(np.ceil(LINE_TOL * hz / df)))  # speed drift
        db, peak = line_db(f, s, hz, tol_bins=tol)
        lines[name] = {"hz": round(hz, 3), "db": round(db, 2), "peak_hz": round(peak, 3)}
        return db

    for name in ("ftf", "bpfo", "bpfi", "bsf", "2xbsf"):
        for h in range(1, HARMONICS + 1):
            if h * ff[name] < f[-1] * 0.9:
                level(name if h == 1 else f"{h}x{name}", h * ff[name])
    for sign, tag in ((-1, "-"), (1, "+")):
        level(f"bpfi{tag}shaft", ff["bpfi"] + sign * ff["shaft"])
        level(f"2xbsf{tag}ftf", ff["2xbsf"] + sign * ff["ftf"])
        level(f"bpfo{tag}ftf", ff["bpfo"] + sign * ff["ftf"])
    scores = {}
    for family, name in FAMILIES.items():
        keys = [name] + [f"{h}x{name}" for h in range(2, HARMONICS + 1)]
        vals = [max(lines[k]["db"], 0.0) for k in keys if k in lines]
        scores[family] = round(float(np.mean(vals)), 2)
    ranked = sorted(scores, key=scores.get, reverse=True)
    top, second = scores[ranked[0]], scores[ranked[1]]
    verdict = ranked[0] if top >= VERDICT_DB else "none"
    return lines, scores, verdict, round(top - second, 2)


def diagnose(
    x,
    fs: float,
    geometry: BearingGeometry,
    shaft_hz: float,
    *,
    estimate_speed: bool = True,
    band: tuple[float, float] | None = None,
    max_level: int = 6,
    whiten: bool = False,
) -> Diagnosis:
    """Diagnose one record: speed estimate, kurtogram band, SES line scoring, verdict.

    Args:
        x: signal. fs: sample rate [Hz]. geometry: the bearing. shaft_hz: nominal speed.
        estimate_speed: refine ``shaft_hz`` from the spectrum (+-2 %).
        band: envelope band [Hz]; default the kurtogram's choice among bands at least
            max(600 Hz, 3x the highest fault line) wide.
        whiten: apply cepstrum pre-whitening first.
    """
    x = np.asarray(x, dtype=float)
    check_record(x, fs, geometry, shaft_hz)
    fs, shaft_hz = float(fs), float(shaft_hz)
    speed = estimate_shaft_speed(x, fs, shaft_hz) if estimate_speed else float(shaft_hz)
    y = prewhiten(x) if whiten else x
    ff = fault_frequencies(geometry, speed).as_dict()
    kg = kurtogram(
        y,
        fs,
        max_level=max_level,
        min_bandwidth=max(600.0, 3 * max(ff["bpfi"], ff["2xbsf"], ff["bpfo"])),
    )
    if band is not None:
        lo, hi = (float(b) for b in band)
        if not (0 <= lo < hi <= fs / 2):
            raise ParameterError(f"band must satisfy 0 <= low < high <= fs/2, got {band!r}")
        spec = np.fft.fft(y - y.mean())
        k = np.arange(int(np.ceil(lo * y.size / fs)), int(np.floor(hi * y.size / fs)) + 1)
        kurt = envelope_kurtosis(spec[k])
        candidates = [((lo, hi), kurt if np.isfinite(kurt) else 0.0)]
    else:  # the kurtogram's best bands, best first
        candidates = kg.top(TOP_BANDS)
    results = []
    for b, k in candidates:
        b = (max(b[0], 1.0), b[1])
        results.append((b, k, *score_lines(y, fs, geometry, speed, b)))
        if results[-1][4] != "none":
            break  # the first (most impulsive) band that shows a fault decides
    b, k, lines, scores, verdict, margin = results[-1] if results[-1][4] != "none" else results[0]
    numbers = [speed, k, margin, *b, *scores.values()]
    numbers += [v for d in lines.values() for v in d.values()]
    if not all(math.isfinite(v) for v in numbers):  # cannot happen after check_record
        raise ParameterError("the diagnosis has non-finite values: the record is degenerate")
    return Diagnosis(
        float(fs), speed, (float(b[0]), float(b[1])), float(k), lines, scores, verdict, margin
    )
