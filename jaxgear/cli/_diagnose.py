"""``jaxgear diagnose``: the bearing verdict of a recording (SK band, SES, fault lines)."""

from __future__ import annotations

import json
import math
import os

from ._options import PLAIN_ARRAYS, check_distinct_outputs, say


def add_parser(sub) -> None:
    g = sub.add_parser("diagnose", help="diagnose a bearing from a recording (SK band, SES)")
    g.add_argument("file", help=".mat (CWRU, MFPT), .npz (jaxgear), .npy/.csv/.wav (with --fs)")
    g.add_argument(
        "--channel",
        help="CWRU channel DE, FE or BA (default DE; FE for fan-end records, the faulted "
        "bearing's); .npz array name (.npy/.csv/.wav: none, the first column is read)",
    )
    g.add_argument("--fs", type=float, help="sample rate [Hz] (required for .npy/.csv)")
    g.add_argument(
        "--bearing",
        help="catalogue bearing (default: skf6205 for CWRU drive-end records, skf6203 for "
        "fan-end ones, told apart by the file name or the CWRU record; mfpt for MFPT, the "
        "simulated bearing for jaxgear .npz)",
    )
    g.add_argument(
        "--geometry",
        metavar="N,D_BALL_MM,D_PITCH_MM,ALPHA_DEG",
        help="bearing geometry instead of --bearing",
    )
    g.add_argument("--shaft-hz", type=float, help="nominal shaft speed [Hz] (default: the file's)")
    g.add_argument(
        "--no-speed-estimate",
        action="store_true",
        help="use the nominal speed (--shaft-hz or the file's) as is (default: refine it "
        "within +-0.5 %%); a file with no speed needs --shaft-hz",
    )
    g.add_argument(
        "--speed-range",
        metavar="RPM_LO,RPM_HI",
        help="tacho-less speed search [rpm] when the file states no speed (default for "
        "CWRU: 1720,1800, the motor's 3 hp load to synchronous speed)",
    )
    g.add_argument(
        "--tacho",
        metavar="CHANNEL",
        help="varying speed: diagnose in orders, the shaft angle from this array of the .npz "
        "(jaxgear simulate writes tacho_times: pulse times [s], tacho: a once-per-rev pulse "
        "train, shaft_angle: the angle [rad] per sample)",
    )
    g.add_argument(
        "--speed-profile",
        metavar="SPEC",
        help="varying speed: diagnose in orders, the shaft angle from this profile (the "
        "syntax of jaxgear simulate --speed-profile: constant:HZ, ramp:F0:F1[:T[:START]], "
        "updown:..., sine:MEAN:DEPTH:HZ[:PHASE], table:FILE.csv; or FILE.csv)",
    )
    g.add_argument("--whiten", action="store_true", help="cepstrum pre-whitening only")
    g.add_argument("--json", help="write the diagnosis as JSON")
    g.add_argument(
        "--plot",
        help="write the kurtogram / PSD / SES figure (with --tacho / --speed-profile: the "
        "speed, the order-domain SES and the time-domain SES); 'none' or left out: no figure",
    )
    g.set_defaults(handler=run)


def run(a) -> None:
    import jaxgear as jg

    from ..diagnostics._kurtogram import kurtogram
    from ..diagnostics._loaders import AtomicOutputs, check_number, check_output, load
    from ..diagnostics._speed import CWRU_SPEED_RANGE_RPM, stated_speed_doubt
    from ..diagnostics._verdict import check_record, diagnose

    check_number(a.fs, "--fs")
    check_number(a.shaft_hz, "--shaft-hz")
    if a.plot is not None and a.plot.lower() == "none":
        a.plot = None  # as simulate --plot none: no figure
    if a.json:
        check_output(a.json, "--json", inputs=[a.file])
    if a.plot:
        check_output(a.plot, "--plot", figure=True, inputs=[a.file])
    check_distinct_outputs([("--json", a.json), ("--plot", a.plot)])
    if a.tacho is not None and a.speed_profile is not None:
        raise jg.ParameterError("give --tacho or --speed-profile, not both")
    orders = a.tacho is not None or a.speed_profile is not None
    if orders and (a.shaft_hz is not None or a.speed_range is not None):
        raise jg.ParameterError(
            "--tacho / --speed-profile give the speed: drop --shaft-hz and --speed-range"
        )
    if a.shaft_hz is not None and a.speed_range is not None:
        raise jg.ParameterError("give --shaft-hz or --speed-range, not both")
    ext = os.path.splitext(a.file)[1].lower()
    if a.channel is not None and ext in PLAIN_ARRAYS:
        raise jg.ParameterError(
            f"--channel names a CWRU channel or an .npz array; a {ext} file is read from its "
            "first column: drop --channel"
        )
    rec = load(a.file, channel=a.channel, fs=a.fs)
    if a.no_speed_estimate and not orders and a.shaft_hz is None and rec.shaft_hz is None:
        raise jg.ParameterError(
            f"--no-speed-estimate uses a nominal speed, and {a.file} states none: give "
            "--shaft-hz"
        )
    if a.fs is not None and rec.meta.get("expected_fs") and a.fs != rec.meta["expected_fs"]:
        say(
            f"jaxgear: warning: --fs {a.fs:g}, but {rec.meta['fs_source']} is sampled at "
            f"{rec.meta['expected_fs']:g} Hz"
        )
    if a.geometry:
        try:
            n, db, dp, alpha = (float(v) for v in a.geometry.split(","))
        except ValueError:
            raise jg.ParameterError(
                f"--geometry expects N,D_BALL_MM,D_PITCH_MM,ALPHA_DEG, got {a.geometry!r}"
            ) from None
        if not (math.isfinite(n) and n == int(n) and n > 0):
            raise jg.ParameterError(f"--geometry: the number of balls must be a positive "
                                    f"integer, got {n:g}")  # fmt: skip
        if a.bearing is not None:
            raise jg.ParameterError("give --bearing or --geometry, not both")
        geometry = jg.custom_bearing(int(n), db, dp, alpha)
    else:
        name = a.bearing or {"cwru": "skf6205", "mfpt": "mfpt"}.get(rec.meta.get("format"))
        cwru = rec.meta.get("cwru") or {}
        if a.bearing is None and rec.meta.get("fan_end"):
            name = "skf6203"  # a CWRU fan-end fault record: the fan-end bearing
        faulted = cwru.get("bearing")  # the catalogue's: None for CWRU's NTN bearings
        if a.bearing and faulted and a.bearing.lower() != faulted:
            end = "fan-end" if cwru["end"] == "FE" else "drive-end"
            rec.meta.setdefault("notes", []).append(
                f"CWRU record {cwru['record']}'s fault is in the {end} bearing, the "
                f"{faulted}; --bearing {a.bearing} reads another bearing's frequencies "
                "(a channel is an accelerometer, not a bearing: both see both bearings)"
            )
        if a.bearing is None and cwru and cwru.get("bearing") is None:  # CWRU's NTN bearings
            rec.meta.setdefault("notes", []).append(
                f"read with the {name}'s defect frequencies, which the NTN bearing's may not "
                "be (--bearing or --geometry for others)"
            )
        if name is None and rec.meta.get("format") == "npz":
            block = rec.meta.get("fault", {}).get("block")
            params = rec.meta.get("params", {}).get("blocks", {}).get(block, {}).get("geometry")
            if params:
                geometry = jg.BearingGeometry(**{k: v for k, v in params.items()})
                name = "from-file"
        if name is None:
            raise jg.ParameterError(
                "no bearing known for this file: give --bearing (one of "
                f"{', '.join(jg.catalogue())}) or --geometry N,D_BALL_MM,D_PITCH_MM,ALPHA_DEG"
            )
        if name != "from-file":
            geometry = jg.bearing(name)
    for note in rec.meta.get("notes", ()):
        if orders and rec.meta.get("speed_varies") and "--tacho" in note:
            continue  # the loader's advice, taken
        say(f"jaxgear: note: {a.file}: {note}")
    if orders:
        _run_orders(a, rec, geometry)
        return
    speed_range = None
    if a.speed_range is not None:
        try:
            lo, hi = (float(v) for v in a.speed_range.split(","))
        except ValueError:
            raise jg.ParameterError(
                f"--speed-range expects RPM_LO,RPM_HI, got {a.speed_range!r}"
            ) from None
        check_number(lo, "--speed-range low")
        check_number(hi, "--speed-range high")
        if not lo < hi:
            raise jg.ParameterError(f"--speed-range needs low < high, got {a.speed_range!r}")
        speed_range = (lo / 60.0, hi / 60.0)
    shaft = a.shaft_hz if a.shaft_hz is not None else rec.shaft_hz
    if shaft is None and speed_range is None and rec.meta.get("format") == "cwru":
        speed_range = tuple(r / 60.0 for r in CWRU_SPEED_RANGE_RPM)
    if shaft is None and speed_range is None:
        raise jg.ParameterError("no shaft speed in the file: give --shaft-hz or --speed-range")
    if shaft is not None and not (isinstance(shaft, (int, float)) and shaft > 0):
        raise jg.ParameterError(f"the file's shaft speed {shaft!r} is unusable: give --shaft-hz")
    if shaft is not None and speed_range is not None:  # the file's speed: no search
        say(
            f"jaxgear: note: --speed-range not used: {a.file} states its shaft speed "
            f"({60 * shaft:.0f} rpm)"
        )
    check_record(rec.signal, rec.fs, geometry, shaft or speed_range[1])  # before any work
    d = diagnose(
        rec.signal,
        rec.fs,
        geometry,
        shaft,
        estimate_speed=not a.no_speed_estimate,
        whiten=a.whiten,
        speed_range=speed_range,
    )
    if shaft is None:
        say(
            f"jaxgear: note: shaft speed estimated from the spectrum: {d.speed['rpm']:.1f} rpm "
            f"(confidence {d.speed['confidence']:.2f})"
        )
        if "outside_range_hz" in d.speed:
            say(
                "jaxgear: warning: a series of shaft lines outside the speed range stands "
                f"higher (one at {60 * d.speed['outside_range_hz']:.1f} rpm): the range may not "
                "hold the speed; widen --speed-range or give --shaft-hz"
            )
        if d.speed.get("withheld_verdict"):
            say(
                f"jaxgear: warning: verdict withheld (it would read "
                f"{d.speed['withheld_verdict']}): the speed it was read at has confidence 0"
            )
    out = {**d.as_dict(), "file": str(a.file), "bearing": geometry.name}
    if shaft is not None and rec.meta.get("format") in ("cwru", "mfpt"):  # one-shaft rigs
        doubt = stated_speed_doubt(rec.signal, rec.fs, float(shaft))  # a check, not a change
        if doubt:
            out["speed"]["doubt"] = doubt
            say(f"jaxgear: warning: the shaft speed used ({60 * shaft:.1f} rpm) looks wrong: "
                f"{doubt} (--shaft-hz sets it)")  # fmt: skip
    out["channel"] = rec.meta.get("channel")
    out["notes"] = list(rec.meta.get("notes", ()))
    print(
        f"{a.file}: verdict {d.verdict} ({d.confidence}, margin {d.margin_db:.1f} dB), band "
        f"{d.band_hz[0]:.0f}-{d.band_hz[1]:.0f} Hz, shaft {d.shaft_hz:.3f} Hz; scores "
        + ", ".join(f"{k} {v:.1f} dB" for k, v in d.scores.items())
    )
    # under temporary names, renamed when all are written: a failure leaves none
    with AtomicOutputs() as outputs:
        if a.json:
            text = json.dumps(out, indent=1, allow_nan=False)  # valid JSON: no NaN tokens
            with open(outputs.temp(a.json), "w", encoding="utf-8") as fh:
                fh.write(text)
        if a.plot:
            from ..diagnostics._plot import plot_diagnosis

            kg = kurtogram(rec.signal, rec.fs)
            plot_diagnosis(
                rec.signal,
                rec.fs,
                d,
                kg,
                jg.fault_frequencies(geometry, d.shaft_hz),
                outputs.temp(a.plot),
                title=f"{a.file}",
                fmt=os.path.splitext(a.plot)[1].lower().lstrip("."),
            )


def _angle(a, rec):
    """(shaft angle [rad], kept samples, source) from --tacho or --speed-profile."""
    import numpy as np

    import jaxgear as jg

    from ..diagnostics._order_verdict import angle_from_channel

    n = rec.signal.size
    if a.tacho is not None:
        if rec.meta.get("format") != "npz":
            raise jg.ParameterError(
                f"--tacho names an array of a jaxgear .npz; {a.file} is "
                f"{rec.meta.get('format', 'not one')}: give --speed-profile instead"
            )
        with np.load(a.file, allow_pickle=False) as z:
            if a.tacho not in z:
                raise jg.ParameterError(
                    f"{a.file}: no tacho channel {a.tacho!r} (arrays: {', '.join(z.files)})"
                )
            channel = np.asarray(z[a.tacho], dtype=float)
        angle, keep = angle_from_channel(channel, rec.fs, n, name=a.tacho)
        return angle, keep, {"tacho": a.tacho}
    spec = a.speed_profile
    if ":" not in spec and spec.lower().endswith(".csv"):
        spec = f"table:{spec}"
    duration = (n - 1) / rec.fs
    shaft_hz, profile = jg.parse_speed(spec, duration)
    angle = np.asarray(jg.shaft_angle(shaft_hz, profile, np.arange(n) / rec.fs))
    return angle, slice(0, n), {"speed_profile": a.speed_profile}


def _run_orders(a, rec, geometry) -> None:
    """The order-domain diagnosis (--tacho / --speed-profile)."""
    from ..diagnostics._loaders import AtomicOutputs
    from ..diagnostics._order_verdict import diagnose_orders

    angle, keep, source = _angle(a, rec)
    # the bearing's speed per revolution of the tracked (reference) shaft
    block = rec.meta.get("fault", {}).get("block")
    ratio = rec.meta.get("params", {}).get("blocks", {}).get(block, {}).get("speed_ratio", 1.0)
    d = diagnose_orders(
        rec.signal[keep], rec.fs, geometry, angle, speed_ratio=float(ratio), whiten=a.whiten
    )
    out = {**d.as_dict(), "file": str(a.file), "bearing": geometry.name, "angle": source}
    out["channel"] = rec.meta.get("channel")
    out["notes"] = list(rec.meta.get("notes", ()))
    sp = d.speed
    print(
        f"{a.file}: verdict {d.verdict} ({d.confidence}, margin {d.margin_db:.1f} dB) in orders, "
        f"band {d.band_hz[0]:.0f}-{d.band_hz[1]:.0f} Hz, shaft {sp['min_hz']:.3f}-"
        f"{sp['max_hz']:.3f} Hz over {sp['revs']} revs; scores "
        + ", ".join(f"{k} {v:.1f} dB" for k, v in d.scores.items())
    )
    with AtomicOutputs() as outputs:
        if a.json:
            text = json.dumps(out, indent=1, allow_nan=False)
            with open(outputs.temp(a.json), "w", encoding="utf-8") as fh:
                fh.write(text)
        if a.plot:
            from ..diagnostics._plot import plot_order_diagnosis

            plot_order_diagnosis(
                rec.signal[keep],
                rec.fs,
                angle,
                d,
                outputs.temp(a.plot),
                title=f"{a.file}: tracked shaft speed ({_source_text(source)})",
                fmt=os.path.splitext(a.plot)[1].lower().lstrip("."),
            )


def _source_text(source: dict) -> str:
    """'tacho NAME' or 'speed profile SPEC' for a figure's title."""
    (kind, value), = source.items()
    return f"{kind.replace('_', ' ')} {value}"
