"""Bearing diagnostics: the verdict chain, from a record to a fault family.

The chain follows Randall & Antoni (MSSP 25 (2011) 485-520) and Smith & Randall's CWRU
benchmark (MSSP 64-65 (2015) 100-131): a band chosen by the fast kurtogram, the squared
envelope spectrum (SES) of that band, and each fault family's evidence in it
(`_evidence`: combs searched jointly with their harmonics, shaft lines and other
families' lines kept out, shaft sidebands for inner, cage sidebands for ball).

One fixed method, in `ROUTES` order: the record as it is (``raw``), then, only if no band
of it shows a fault, the record after cepstrum pre-whitening (``cpw``: it removes the
discrete lines that can mask a weak bearing series). An optional route, ``drs``
(`remove_discrete`: the record's discrete lines notched out of its spectrum, a
frequency-domain discrete/random separation), is not in the default chain: tried after it
(``routes=("raw", "cpw", "drs")``) on the shared records, it changes one verdict in 17
records and 68 quarter records, a quarter of ball 226 from none to ball, and reads no
part of the healthy 97 faulty (its first, phase-keeping form read 97 as outer:
`_separation`); benchmarks/diagnose_cwru.py --routes raw,cpw,drs [--pieces 4].

Optionally (``confirm=True``, not the default) a raw band's verdict must hold in the
random part (`confirmed`): a bearing fault is a second-order cyclostationary (random)
signal, its impacts jittered by slip, while gear and shaft faults and supply lines are
first-order (discrete) ones (Antoni & Randall, J. Vib. Acoust. 124 (2002) 165-171), and
discrete lines beating in a band put combs in the SES that no bearing makes. So the
family a raw band reads must also lead the others by `MIN_MARGIN_DB` in the SES of the
same band of the record with its discrete lines notched out (`remove_discrete`);
otherwise that band shows no fault and the search goes on (reported in ``tried``). On
the shared records cut in quarters (benchmarks/diagnose_cwru.py --confirm --pieces 4) it
takes out 11 of the 13 wrong-family readings (inner in ball 222 and 226, ball in inner
3001, inner in fan-end outer 302 and in 197, outer in 118) and three right ones, of the
0.014 in outer 197, which Smith & Randall also find not diagnosable: 37 of 68 quarters
right instead of 40; on whole records 10 of 17 instead of 12 (222, a weak ball, and 197
read none; 302 none instead of inner). It is not the default because impacts with no
jitter at all (synthetic ones) are discrete lines too, and the separation takes them
out with the rest.

Within a route the kurtogram's `TOP_BANDS` most impulsive bands are tried, most
impulsive first, and the first that shows a fault decides (impulsiveness can come from
sources other than the bearing). A band shows a fault when the best family scores at
least `VERDICT_DB` and leads the runner-up by at least `MIN_MARGIN_DB`; otherwise the
verdict is ``none``, not a guess. Confidence: ``clear`` (score >= `CLEAR_DB` and margin
>= `CLEAR_MARGIN_DB`), ``weak`` or ``none``.

Calibration (``significance``): the leading family's score in the deciding SES against
the same comb search at off-kinematic fault frequencies (`_evidence.null_combs`), with
``p`` the share of those null combs that score as high: reported, not a gate (the
measurement is in `_evidence`'s notes).

Measured and left out: a geometry-free inner-race fallback for a ``none`` verdict (for a
bearing other than the catalogue's: CWRU mounted its 0.028 in faults on "NTN equivalent"
bearings). It scanned the tried bands for a comb at 4.025-10.4x shaft (BPFI of any
deep-groove bearing of 7-16 balls, d/D 0.15-0.30), off shaft harmonics and the catalogue's
series, with a fundamental, harmonics and a +-1x shaft sideband each >= `COMB_MIN_DB`,
score >= `VERDICT_DB`, and a `MIN_MARGIN_DB` lead over the catalogue families, the scan's
unrelated candidates and `null_combs`. It read the 0.028 in inner 3001 inner (4.285x
shaft; 13/17 records, 42/68 quarters, no wrong family, 97 none), but it also read a
synthetic constant-amplitude outer-race series at 5.6x shaft inner: a sideband of 6-7.5 dB
is what noise beside a strong line reaches. Requiring the six +-1x shaft sidebands of the
first three lines to beat the same sidebands at 0.6-1.6x shaft spacing removes that, and
3001 with it (16.3 dB against 17.8 whole; 7.7/9.5 and 9.9/10.4 in its quarters): its
shaft sidebands are not distinguishable from its other lines, so the fallback fixes no
record that it can defend.

Inner-race verdicts need the load zone's modulation (2026-12-25, `modulated`): a BPFI
comb whose better shaft sideband stands below `SIDEBAND_DB` is no verdict. Record 97
decimated to 12 kHz (the data README's 12 kHz healthy reference) read inner, weak: a
BPFI comb of 11-15 dB in 2.25-3 kHz with 5.2 dB sidebands, gone from the random part
(``confirm``), i.e. discrete. Every right inner verdict on the shared records has
sidebands of 23-35 dB (the wrong-family 302 12.3); on 30 synthetic unmodulated BPFI
impact trains (2-6x noise) the sideband search found 0.4-10.0 dB, hence 10 dB, not
`COMB_MIN_DB`. On the shared records: no whole record changes; 3 wrong inner readings of
quarters and 1-s pieces (197, 226) become none, no right one is lost (40/68, 62/170).

Measured and left out (2026-12-21): the significance as a second way to a verdict. A
band whose leader scores below `VERDICT_DB` but at least `COMB_MIN_DB`, leads by
`MIN_MARGIN_DB` and beats every off-kinematic null comb (`null_combs`' ``excess_db`` >
0) was given that family. On the shared records it adds ball 185 (whole records 12 ->
13 of 17) and, in quarters, two ball quarters (185, 226) against one wrong reading
(fan-end outer 302 read ball): 40 -> 42 of 68. But on 60 synthetic records with no fault
(1 s of white or resonance-coloured noise with shaft harmonics, SKF 6205 at 29.95 Hz)
it called 4 faulty (0 with the default rule); with an excess of > 1 dB required, 1 of 60
and 185 still right, > 2 dB 1 of 60 and 185 none. A false-alarm rate of 2-7 % on
healthy machines, for one record, is not a trade the issue allows ("healthy never
called faulty").

Shaft speed: the given one refined within +-0.5 % (`estimate_shaft_speed`); with none
given, estimated tacho-less over ``speed_range`` (`estimate_speed_range`), reported with
its confidence in ``Diagnosis.speed``.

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

from .._errors import ParameterError, one_signal
from .._physics.geometry import BearingGeometry, bearing
from .._physics.kinematics import fault_frequencies
from ._evidence import FAMILIES as FAMILIES
from ._evidence import family_evidence as family_evidence
from ._evidence import family_scores, measure, null_combs
from ._kurtogram import envelope_kurtosis, kurtogram
from ._separation import remove_discrete
from ._spectra import _band, squared_envelope_spectrum
from ._speed import _positive
from ._speed import estimate_shaft_speed as estimate_shaft_speed
from ._speed import estimate_speed_range as estimate_speed_range

VERDICT_DB = 10.0  # a family score this high is a line well above the SES floor
MIN_MARGIN_DB = 3.0  # a lead under this is a guess between families: not a verdict
CLEAR_DB = 15.0  # "clear": the level the data README counts as a clear line
CLEAR_MARGIN_DB = 6.0
TOP_BANDS = 3
ROUTES = ("raw", "cpw")  # the default chain
ALL_ROUTES = ("raw", "cpw", "drs")  # drs: discrete/random separation (`_separation`)
MIN_DURATION = 0.5  # s: SES bins of 2 Hz or finer, so each line's +-10 Hz has >= 7 bins
MIN_SAMPLES = 2048  # the kurtogram's narrowest bands (fs/128) hold >= 16 samples
MIN_BAND_HZ = 600.0  # narrowest envelope band the kurtogram may choose
#: an inner-race verdict's shaft sideband must stand this high [dB]: beside an unmodulated
#: comb, the sideband search finds up to 10 dB of noise (module notes)
SIDEBAND_DB = 10.0


def check_record(x, fs: float, geometry: BearingGeometry, shaft_hz: float) -> None:
    """Raise `ParameterError` if the record cannot be diagnosed: ``fs`` or
    ``shaft_hz`` not positive and finite, fault lines too high for the rate (an
    envelope band of max(600 Hz, 3x the highest line) must fit below fs/2), a record
    shorter than max(`MIN_SAMPLES`, `MIN_DURATION` fs), a flat or non-finite signal."""
    fs = _positive(fs, "fs (the sample rate)")
    shaft_hz = _positive(shaft_hz, "shaft speed")
    x = np.asarray(x, dtype=float)
    ff = fault_frequencies(geometry, shaft_hz).as_dict()
    top = max(("bpfo", "bpfi", "2xbsf"), key=lambda k: float(ff[k]))
    need = max(MIN_BAND_HZ, 3 * float(ff[top]))
    if need > fs / 2:
        raise ParameterError(
            f"fs = {fs:g} Hz is too low for shaft speed {shaft_hz:g} Hz: the envelope band "
            f"must be at least {need:g} Hz wide (max(600 Hz, 3 x {top.upper()}), {top.upper()} "
            f"= {float(ff[top]):.4g} Hz), more than fs/2 = {fs / 2:g} Hz; check the sample "
            "rate and the shaft speed (in Hz: rpm / 60)"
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


@dataclasses.dataclass(frozen=True)
class Diagnosis:
    """Result of `diagnose` (JSON-ready with `as_dict`).

    ``band_hz``, ``kurtosis``, ``lines`` and ``route`` are those of the SES that decided
    (or of the first tried, for ``none``); ``scores`` and ``evidence`` (per family:
    fundamental, harmonics, sidebands [dB]) are read from it; ``confidence`` is
    ``clear``, ``weak`` or ``none``; ``speed`` says where the shaft speed came from
    (``source`` given or estimated, ``hz``, ``rpm``, and the tacho-less search's
    ``confidence``); ``tried`` lists each route and band tried with its scores.
    """

    fs: float
    shaft_hz: float
    band_hz: tuple[float, float]
    kurtosis: float
    lines: dict  # name -> {"hz", "db", "peak_hz", ["family", "explained_by"]}
    scores: dict  # family -> dB
    verdict: str
    margin_db: float
    route: str = "raw"
    evidence: dict = dataclasses.field(default_factory=dict)
    confidence: str = "none"
    speed: dict = dataclasses.field(default_factory=dict)
    tried: list = dataclasses.field(default_factory=list)
    significance: dict = dataclasses.field(default_factory=dict)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _decide(scores: dict, lines: dict | None = None) -> tuple[str, float]:
    """The verdict and margin of family ``scores``: the best family at `VERDICT_DB` and
    `MIN_MARGIN_DB` ahead of the next; with the SES ``lines``, an inner-race lead also
    needs its shaft-rate sideband (`modulated`), else ``none``."""
    ranked = sorted(scores, key=scores.get, reverse=True)
    top, margin = scores[ranked[0]], round(scores[ranked[0]] - scores[ranked[1]], 2)
    ok = top >= VERDICT_DB and margin >= MIN_MARGIN_DB
    if ok and lines is not None and ranked[0] == "inner":
        ok = modulated(family_evidence(lines)["inner"])
    return (ranked[0] if ok else "none"), margin


def modulated(inner_evidence: dict) -> bool:
    """Whether an inner-race series carries the load zone's once-a-turn modulation: its
    better shaft-rate sideband (``sidebands`` of `family_evidence`) at least `SIDEBAND_DB`
    above the SES floor. An inner-race defect turns with the shaft through the load zone
    of a radially loaded bearing, so its impacts are modulated at the shaft speed
    (Randall & Antoni 2011, sec. 2); a BPFI-spaced comb without that modulation is not
    read as one (module notes: measured)."""
    return inner_evidence["sidebands"] >= SIDEBAND_DB


def score_lines(
    x, fs: float, geometry: BearingGeometry, shaft_hz: float, band: tuple[float, float]
) -> tuple[dict, dict, str, float]:
    """Line levels of the SES of ``band``, family scores, verdict and margin."""
    f, s = squared_envelope_spectrum(np.asarray(x, dtype=float), fs, band)
    ff = {k: float(v) for k, v in fault_frequencies(geometry, shaft_hz).as_dict().items()}
    lines = measure(np.asarray(f), np.asarray(s), ff, float(shaft_hz))
    scores = family_scores(lines)
    return (lines, scores, *_decide(scores, lines))


def route_signal(x, route: str, fs: float | None = None) -> np.ndarray:
    """The record as a route sees it: ``raw``, ``cpw`` (cepstrum pre-whitening) or
    ``drs`` (its discrete lines taken out, `remove_discrete`; needs ``fs``)."""
    if route == "raw":
        return np.asarray(x, dtype=float)
    if route == "cpw":
        return prewhiten(x)
    if route == "drs" and fs is not None:
        return remove_discrete(x, fs)
    raise ParameterError(
        f"unknown route {route!r} (or drs without fs); expected one of {', '.join(ALL_ROUTES)}"
    )


def _geometry(geometry) -> BearingGeometry:
    """A `BearingGeometry`, or a catalogue name (`jaxgear.bearing`) read as one."""
    if isinstance(geometry, str):
        return bearing(geometry)
    if not isinstance(geometry, BearingGeometry):
        raise ParameterError(
            "geometry must be a BearingGeometry or a catalogue name such as 'skf6205', "
            f"got {type(geometry).__name__}"
        )
    return geometry


def _speed(x, fs, geometry, shaft_hz, estimate_speed, speed_range):
    if shaft_hz is None:
        if speed_range is None:
            raise ParameterError("no shaft speed: give shaft_hz or a speed_range to search")
        try:
            lo, hi = speed_range
        except (TypeError, ValueError):
            raise ParameterError(
                f"speed_range must be (low, high) in Hz, got {speed_range!r}"
            ) from None
        lo, hi = (_positive(v, "speed range [Hz]") for v in (lo, hi))
        if not lo < hi:
            raise ParameterError(f"speed_range must be (low, high), low < high: {speed_range!r}")
        check_record(x, fs, geometry, hi)
        found, info = estimate_speed_range(x, fs, lo, hi)
        return found, {"source": "estimated", **info, "hz": round(found, 4),
                       "rpm": round(60 * found, 2)}  # fmt: skip
    check_record(x, fs, geometry, shaft_hz)
    speed = estimate_shaft_speed(x, fs, float(shaft_hz)) if estimate_speed else float(shaft_hz)
    info = {"source": "given", "nominal_hz": float(shaft_hz), "refined": bool(estimate_speed)}
    return speed, {**info, "hz": round(speed, 4), "rpm": round(60 * speed, 2)}


def confirmed(scores_random: dict, verdict: str) -> bool:
    """Whether ``verdict`` (a family) leads every other family by at least
    `MIN_MARGIN_DB` in ``scores_random``, the scores of the same band after discrete
    removal (module notes)."""
    others = [v for k, v in scores_random.items() if k != verdict]
    return scores_random[verdict] - max(others) >= MIN_MARGIN_DB


def search_bands(
    x, fs: float, routes, band, max_level: int, min_bw: float, score, confirm: bool = False
):
    """The verdict's search: each route in turn, the given ``band`` or the kurtogram's
    `TOP_BANDS` most impulsive bands, most impulsive first, until one gives a fault
    verdict (on the raw route, one `confirmed` in the random part, if ``confirm``).
    ``score(y, band)`` -> (lines, scores, verdict, margin, ...) scores the routed record
    ``y`` in a band (time or order domain).

    Returns:
        (route, band, kurtosis, score's result, tried): the deciding band, or the
        first one tried when none gives a fault; ``tried`` lists every band tried.
    """
    if band is not None:
        lo, hi = _band(fs, band)
    tried, first, random_part = [], None, None
    for route in routes:
        y = route_signal(x, route, fs)
        if band is not None:
            spec = np.fft.fft(y - y.mean())
            k = np.arange(int(np.ceil(lo * y.size / fs)), int(np.floor(hi * y.size / fs)) + 1)
            kurt = envelope_kurtosis(spec[k])
            candidates = [((lo, hi), kurt if np.isfinite(kurt) else 0.0)]
        else:  # the kurtogram's most impulsive bands, most impulsive first
            candidates = kurtogram(y, fs, max_level=max_level, min_bandwidth=min_bw).top(TOP_BANDS)
        for b, kurt in candidates:
            b = (max(b[0], 1.0), b[1])
            res = score(y, b)
            entry = {"route": route, "band_hz": [round(b[0], 1), round(b[1], 1)],
                     "kurtosis": round(float(kurt), 3), "scores": res[1]}  # fmt: skip
            if res[2] != "none" and confirm and route == "raw":
                if random_part is None:
                    random_part = remove_discrete(x, fs)
                entry["random_part_scores"] = score(random_part, b)[1]
                if not confirmed(entry["random_part_scores"], res[2]):
                    entry["unconfirmed"] = res[2]  # this band shows no fault
                    res = (res[0], res[1], "none", *res[3:])
            tried.append(entry)
            result = (route, b, float(kurt), res)
            first = first or result
            if res[2] != "none":
                return (*result, tried)
    return (*first, tried)


def confidence_of(scores: dict, verdict: str, margin: float) -> str:
    """``clear`` (lead score >= `CLEAR_DB` and margin >= `CLEAR_MARGIN_DB`), ``weak``
    (any other fault verdict) or ``none``."""
    if verdict == "none":
        return "none"
    return "clear" if max(scores.values()) >= CLEAR_DB and margin >= CLEAR_MARGIN_DB else "weak"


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
    routes: tuple[str, ...] = ROUTES,
    confirm: bool = False,
) -> Diagnosis:
    """Diagnose one record: speed, kurtogram bands per route, family evidence, verdict.

    Args:
        x: signal, one channel (1-D, or one row or column). fs: sample rate [Hz].
        geometry: the bearing, a `BearingGeometry` or a catalogue name ("skf6205").
        shaft_hz: nominal speed [Hz]; None: estimated tacho-less over ``speed_range``.
        estimate_speed: refine ``shaft_hz`` from the spectrum (+-0.5 %).
        speed_range: (low, high) [Hz] searched when ``shaft_hz`` is None. An estimate of
            confidence 0 (a shaft series outside the range stands higher: the range
            likely misses the speed) gives no verdict: ``none``, the family it would
            have been in ``speed["withheld_verdict"]``.
        band: envelope band [Hz]; default the kurtogram's choice among bands at least
            max(600 Hz, 3x the highest fault line) wide.
        whiten: cepstrum pre-whitening only (the same as ``routes=("cpw",)``).
        routes: the routes tried in order (module notes), from `ALL_ROUTES`.
        confirm: a raw band's verdict must also lead in the random part (module notes).
    """
    x = one_signal(x, "the record", ": diagnose one channel at a time")
    fs = _positive(fs, "fs (the sample rate)")
    if isinstance(max_level, bool) or not isinstance(max_level, (int, np.integer)) or max_level < 1:
        raise ParameterError(f"max_level (kurtogram levels) must be an integer >= 1: {max_level!r}")
    geometry = _geometry(geometry)
    speed, speed_info = _speed(x, fs, geometry, shaft_hz, estimate_speed, speed_range)
    routes = ("cpw",) if whiten else tuple(routes)
    if not routes or any(r not in ALL_ROUTES for r in routes):
        raise ParameterError(f"routes must be some of {', '.join(ALL_ROUTES)}, got {routes!r}")
    ff = fault_frequencies(geometry, speed).as_dict()
    min_bw = max(MIN_BAND_HZ, 3 * max(float(ff["bpfi"]), float(ff["2xbsf"]), float(ff["bpfo"])))
    route, b, k, (lines, scores, verdict, margin), tried = search_bands(
        x, fs, routes, band, max_level, min_bw,
        lambda y, b: score_lines(y, fs, geometry, speed, b), confirm,
    )  # fmt: skip
    if speed_info.get("source") == "estimated" and speed_info.get("confidence") == 0:
        if verdict != "none":  # read at a speed the search itself doubts: no verdict
            speed_info["withheld_verdict"] = verdict
        verdict = "none"
    confidence = confidence_of(scores, verdict, margin)
    f, ses = squared_envelope_spectrum(route_signal(x, route, fs), fs, b)
    ff = {name: float(v) for name, v in ff.items()}
    lead = verdict if verdict != "none" else max(scores, key=scores.get)
    significance = null_combs(np.asarray(f), np.asarray(ses), ff, speed, lead)
    numbers = [speed, k, margin, *b, *scores.values()]
    numbers += [v for v in significance.values() if not isinstance(v, str)]
    numbers += [v for d in lines.values() for v in d.values() if not isinstance(v, str)]
    if not all(math.isfinite(v) for v in numbers):  # cannot happen after check_record
        raise ParameterError("the diagnosis has non-finite values: the record is degenerate")
    return Diagnosis(
        fs, speed, (float(b[0]), float(b[1])), k, lines, scores, verdict, margin,
        route, family_evidence(lines), confidence, speed_info, tried, significance,
    )  # fmt: skip
