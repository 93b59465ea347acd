"""Fault verdicts in orders: the diagnosis chain of `_verdict` on the order-domain
squared envelope spectrum of a record at varying speed.

At a varying speed a bearing's fault lines sweep with the shaft and the plain SES
smears them; in orders (cycles per shaft revolution) they stay put: BPFO, BPFI, 2xBSF
and FTF are the fault frequencies at a shaft rate of 1 Hz times the bearing's speed
ratio to the tracked shaft. The chain is the time-domain one (`diagnose`) with the SES
replaced:

1. the envelope band from the fast kurtogram of the *time* record (a structural
   resonance does not move with speed), bands at least max(600 Hz, 3x the highest
   fault line at the highest speed) wide, the `TOP_BANDS` most impulsive tried in turn,
   routes ``raw`` then ``cpw`` as in `diagnose`;
2. the squared envelope of that band resampled at equal shaft angle
   (`order_envelope_spectrum`, Borghesani et al. 2013);
3. the family evidence of `_evidence` on it. Its tolerances are relative, except the
   local-median window of a line (+-max(10 Hz, f / 2)) and the bin counts, which are
   read at the record's mean shaft speed: the order axis is scaled to "equivalent Hz"
   = order x mean speed, so a record at constant speed gets the time-domain scores
   to within the resampling, and every order in the result is that axis / mean speed;
4. the verdict: best family >= `VERDICT_DB`, >= `MIN_MARGIN_DB` ahead, else ``none``.

The shaft angle comes from a tacho (`angle_from_channel`: pulse times, a sampled pulse
train, or an angle per sample, as the ``.npz`` of ``jaxgear simulate`` holds them),
a speed profile (`jaxgear.shaft_angle`) or a speed curve (`angle_from_speed`).
NumPy/SciPy, not for use under jit.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._errors import ParameterError, one_signal
from .._physics.geometry import BearingGeometry
from .._physics.kinematics import fault_frequencies
from ._evidence import family_evidence, family_scores, measure
from ._orders import angle_from_tacho, order_envelope_spectrum
from ._speed import _positive
from ._verdict import (
    ALL_ROUTES,
    MIN_BAND_HZ,
    MIN_SAMPLES,
    ROUTES,
    _decide,
    _geometry,
    confidence_of,
    search_bands,
)

#: Fewest whole shaft revolutions an order diagnosis accepts: the local-median window
#: of the lowest fault line (BPFO ~ 3 orders, +-BPFO / 2) then holds >= 24 bins of
#: 1 / revs orders, and 3 harmonics of every family fit the record's order resolution.
MIN_REVS = 8
#: Highest order of the envelope kept, as a multiple of the highest fault order: the
#: third harmonic of BPFI with its shaft sidebands, and the search margins above it.
ORDER_HEADROOM = 4.0
_FAULT_KEYS = ("bpfo", "bpfi", "2xbsf", "bsf", "ftf", "shaft")


@dataclasses.dataclass(frozen=True)
class OrderDiagnosis:
    """Result of `diagnose_orders` (JSON-ready with `as_dict`).

    Attributes:
        fs: sample rate [Hz].
        fault_orders: kinematic fault orders per revolution of the tracked shaft
            (``bpfo``, ``bpfi``, ``2xbsf``, ``bsf``, ``ftf``, ``shaft``) [1/rev].
        speed: the tracked shaft's speed over the record: ``min_hz``, ``mean_hz``,
            ``max_hz`` and ``revs`` (whole revolutions analysed).
        band_hz, kurtosis, route: the envelope band (time domain) that decided, its
            envelope kurtosis and route (or those of the first tried, for ``none``).
        lines: name -> {"order" (kinematic), "db", "peak_order", ["family",
            "explained_by"]}: the level [dB above the local median of the order SES].
        scores, verdict, margin_db, evidence, confidence: as in `Diagnosis`.
        order_resolution: bin spacing of the order-domain SES [orders] (1 / revs).
        tried: each route and band tried with its scores.
    """

    fs: float
    fault_orders: dict
    speed: dict
    band_hz: tuple[float, float]
    kurtosis: float
    lines: dict
    scores: dict
    verdict: str
    margin_db: float
    route: str = "raw"
    evidence: dict = dataclasses.field(default_factory=dict)
    confidence: str = "none"
    order_resolution: float = 0.0
    tried: list = dataclasses.field(default_factory=list)
    domain: str = "order"

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def rising_edges(pulse_train, fs: float) -> np.ndarray:
    """Times [s] at which a sampled pulse train (a TTL tacho) rises through the
    midpoint of its range, each linearly interpolated between its two samples."""
    x = np.asarray(pulse_train, dtype=float).ravel()
    if not np.ptp(x) > 0:
        return np.zeros(0)
    mid = 0.5 * (x.min() + x.max())
    k = np.flatnonzero((x[:-1] < mid) & (x[1:] >= mid))
    return (k + (mid - x[k]) / (x[k + 1] - x[k])) / fs


def angle_from_channel(channel, fs: float, n: int, *, pulses_per_rev: int = 1, name="tacho"):
    """Shaft angle [rad] of a record of ``n`` samples at ``fs`` [Hz] from a tacho
    channel, and the samples it covers.

    The channel is read by its form (the arrays ``jaxgear simulate`` writes):

    - ``n`` strictly increasing values: the shaft angle [rad] at each sample
      (``shaft_angle``); every sample is kept;
    - ``n`` other values: a sampled pulse train (``tacho``, TTL-like): its rising
      edges (`rising_edges`) are the pulses;
    - any other length: pulse times [s] (``tacho_times``).

    Pulses are turned into an angle by `angle_from_tacho` (``pulses_per_rev`` per
    revolution) over the samples between the first and the last pulse only.

    Returns:
        (angle, keep): the angle at the kept samples and the slice of them.

    Raises:
        ParameterError: not a 1-d finite channel, fewer than `MIN_REVS` revolutions
            of pulses, or pulses outside the record.
    """
    c = np.asarray(channel, dtype=float)
    if c.ndim != 1 or c.size == 0 or not np.all(np.isfinite(c)):
        raise ParameterError(f"tacho channel {name!r} must be a 1-d finite array, got {c.shape}")
    if c.size == n and np.all(np.diff(c) > 0):
        return c, slice(0, n)
    pulses = rising_edges(c, fs) if c.size == n else c
    need = MIN_REVS * int(pulses_per_rev) + 1
    if pulses.size < need:
        raise ParameterError(
            f"tacho channel {name!r} has {pulses.size} pulses; order tracking needs at least "
            f"{need} ({MIN_REVS} revolutions at {pulses_per_rev} per revolution)"
        )
    if np.any(np.diff(pulses) <= 0):
        raise ParameterError(f"tacho channel {name!r}: pulse times must strictly increase")
    t_end = (n - 1) / fs
    if pulses[0] < 0 or pulses[-1] > t_end:
        raise ParameterError(
            f"tacho channel {name!r}: pulses at {pulses[0]:.4g}-{pulses[-1]:.4g} s lie "
            f"outside the record (0-{t_end:.4g} s)"
        )
    lo, hi = int(np.ceil(pulses[0] * fs)), int(np.floor(pulses[-1] * fs)) + 1
    t = np.arange(lo, hi) / fs
    return angle_from_tacho(pulses, t, pulses_per_rev), slice(lo, hi)


def _check(x, fs, angle, top_order):
    """The order analogue of `check_record` (its messages name the order terms)."""
    if x.ndim != 1 or angle.shape != x.shape:
        raise ParameterError(
            f"x and angle must be 1-d of one length, got {x.shape} and {angle.shape}"
        )
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(angle))):
        raise ParameterError("the signal or the shaft angle has non-finite values")
    if x.size < MIN_SAMPLES:
        raise ParameterError(
            f"record too short to diagnose: {x.size} samples; at least {MIN_SAMPLES} are needed"
        )
    if not np.ptp(x) > 0:
        raise ParameterError(f"the signal is flat (every sample is {x[0]:g}): nothing to diagnose")
    if np.any(np.diff(angle) <= 0):
        raise ParameterError("the shaft angle must increase at every sample (speed > 0)")
    revs = (angle[-1] - angle[0]) / (2 * np.pi)
    if revs < MIN_REVS:
        raise ParameterError(
            f"the record spans {revs:.3g} shaft revolutions; an order diagnosis needs at "
            f"least {MIN_REVS} (a longer record, or a faster shaft)"
        )
    speed = np.gradient(angle, 1.0 / fs) / (2 * np.pi)
    need = max(MIN_BAND_HZ, 3 * top_order * float(speed.max()))
    if need > fs / 2:
        raise ParameterError(
            f"fs = {fs:g} Hz is too low for a shaft reaching {speed.max():.4g} Hz: the envelope "
            f"band must be at least {need:.4g} Hz wide (max(600 Hz, 3x the highest fault "
            f"order {top_order:.4g} x speed)), more than fs/2 = {fs / 2:g} Hz"
        )
    return speed, int(np.floor(revs)), need


def _order_lines(lines: dict, f_ref: float) -> dict:
    """`measure`'s lines on the equivalent-Hz axis, as orders."""
    out = {}
    for name, line in lines.items():
        d = {"order": round(line["hz"] / f_ref, 4), "db": line["db"]}
        d["peak_order"] = round(line["peak_hz"] / f_ref, 4)
        out[name] = {**d, **{k: v for k, v in line.items() if k in ("family", "explained_by")}}
    return out


def diagnose_orders(
    x,
    fs: float,
    geometry: BearingGeometry,
    angle,
    *,
    speed_ratio: float = 1.0,
    band: tuple[float, float] | None = None,
    max_level: int = 6,
    whiten: bool = False,
    routes: tuple[str, ...] = ROUTES,
) -> OrderDiagnosis:
    """Diagnose one record at varying speed in the order domain (module notes).

    Args:
        x: the record, shape (n,), sampled at ``fs`` [Hz].
        geometry: the bearing (or its catalogue name, as in `diagnose`).
        angle: the tracked shaft's angle [rad] at each sample, increasing (a
            simulation's ``Signal.shaft_angle``, `angle_from_channel`,
            `jaxgear.shaft_angle` of a profile, `angle_from_speed`).
        speed_ratio: revolutions of the bearing's inner ring per revolution of the
            tracked shaft [-] (1: the bearing is on that shaft).
        band: envelope band [Hz]; default the kurtogram's choice.
        max_level, whiten, routes: as in `diagnose`.

    Returns:
        an `OrderDiagnosis`.

    Raises:
        ParameterError: a bad rate, angle or band, fewer than `MIN_REVS` revolutions,
            fault lines too high for the rate, a short or flat record.
    """
    x = one_signal(x, "the record", ": diagnose one channel at a time")
    angle = np.asarray(angle, dtype=float)
    fs = _positive(fs, "fs (the sample rate)")
    geometry = _geometry(geometry)
    ratio = _positive(speed_ratio, "speed_ratio")
    ff_order = {k: float(v) for k, v in fault_frequencies(geometry, ratio).as_dict().items()}
    top_order = max(ff_order[k] for k in ("bpfo", "bpfi", "2xbsf"))
    speed, revs, min_bw = _check(x, fs, angle, top_order)
    # the equivalent-Hz axis: orders x the mean speed over the analysed revolutions
    f_ref = float((angle[-1] - angle[0]) / (2 * np.pi) / ((x.size - 1) / fs))
    ff = {k: v * f_ref for k, v in ff_order.items()}
    routes = ("cpw",) if whiten else tuple(routes)
    if not routes or any(r not in ALL_ROUTES for r in routes):
        raise ParameterError(f"routes must be some of {', '.join(ALL_ROUTES)}, got {routes!r}")
    max_order = ORDER_HEADROOM * top_order

    def score(y, b):
        orders, ses = order_envelope_spectrum(y, fs, angle, b, max_order=max_order)
        lines = measure(orders * f_ref, ses, ff, ff["shaft"])
        scores = family_scores(lines)
        return (lines, scores, *_decide(scores, lines), float(orders[1] - orders[0]))  # 1 / revs

    route, b, kurt, (lines, scores, verdict, margin, res), tried = search_bands(
        x, fs, routes, band, max_level, min_bw, score
    )
    confidence = confidence_of(scores, verdict, margin)
    numbers = [kurt, margin, *b, *scores.values()]
    numbers += [v for d in lines.values() for v in d.values() if not isinstance(v, str)]
    if not all(math.isfinite(v) for v in numbers):  # cannot happen after _check
        raise ParameterError("the diagnosis has non-finite values: the record is degenerate")
    speed_info = {
        "min_hz": round(float(speed.min()), 4),
        "mean_hz": round(f_ref, 4),
        "max_hz": round(float(speed.max()), 4),
        "revs": revs,
    }
    return OrderDiagnosis(
        fs, {k: round(ff_order[k], 6) for k in _FAULT_KEYS}, speed_info,
        (float(b[0]), float(b[1])), kurt, _order_lines(lines, f_ref), scores, verdict,
        margin, route, family_evidence(lines), confidence, res, tried,
    )  # fmt: skip
