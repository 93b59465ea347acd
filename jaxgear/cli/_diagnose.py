"""``jaxgear diagnose``: the bearing verdict of a recording (SK band, SES, fault lines)."""

from __future__ import annotations

import json
import os

from ._options import say


def add_parser(sub) -> None:
    g = sub.add_parser("diagnose", help="diagnose a bearing from a recording (SK band, SES)")
    g.add_argument("file", help=".mat (CWRU, MFPT), .npz (jaxgear), .npy/.csv/.wav (with --fs)")
    g.add_argument("--channel", help="CWRU channel DE (default), FE or BA; .npz array name")
    g.add_argument("--fs", type=float, help="sample rate [Hz] (required for .npy/.csv)")
    g.add_argument(
        "--bearing",
        help="catalogue bearing (default: skf6205 for CWRU, mfpt for "
        "MFPT, the simulated bearing for jaxgear .npz)",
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
        help="use the nominal speed as is (default: refine it within +-0.5 %%)",
    )
    g.add_argument("--whiten", action="store_true", help="cepstrum pre-whitening first")
    g.add_argument("--json", help="write the diagnosis as JSON")
    g.add_argument("--plot", help="write the kurtogram / PSD / SES figure")
    g.set_defaults(handler=run)


def run(a) -> None:
    import jaxgear as jg

    from ..diagnostics._kurtogram import kurtogram
    from ..diagnostics._loaders import AtomicOutputs, check_number, check_output, load
    from ..diagnostics._verdict import check_record, diagnose

    check_number(a.fs, "--fs")
    check_number(a.shaft_hz, "--shaft-hz")
    if a.json:
        check_output(a.json, "--json")
    if a.plot:
        check_output(a.plot, "--plot", figure=True)
    rec = load(a.file, channel=a.channel, fs=a.fs)
    if a.fs is not None and rec.meta.get("expected_fs") and a.fs != rec.meta["expected_fs"]:
        say(
            f"jaxgear: warning: --fs {a.fs:g}, but {rec.meta['fs_source']} is sampled at "
            f"{rec.meta['expected_fs']:g} Hz"
        )
    if rec.meta.get("fs_assumed"):
        say(f"jaxgear: note: {a.file} states no sample rate; assuming {rec.fs:g} Hz (--fs)")
    if a.geometry:
        try:
            n, db, dp, alpha = (float(v) for v in a.geometry.split(","))
        except ValueError:
            raise jg.ParameterError(
                f"--geometry expects N,D_BALL_MM,D_PITCH_MM,ALPHA_DEG, got {a.geometry!r}"
            ) from None
        geometry = jg.custom_bearing(int(n), db, dp, alpha)
    else:
        name = a.bearing or {"cwru": "skf6205", "mfpt": "mfpt"}.get(rec.meta.get("format"))
        if name is None and rec.meta.get("format") == "npz":
            block = rec.meta.get("fault", {}).get("block")
            params = rec.meta.get("params", {}).get("blocks", {}).get(block, {}).get("geometry")
            if params:
                geometry = jg.BearingGeometry(**{k: v for k, v in params.items()})
                name = "from-file"
        if name is None:
            raise jg.ParameterError("no bearing known for this file: give --bearing or --geometry")
        if name != "from-file":
            geometry = jg.bearing(name)
    shaft = a.shaft_hz if a.shaft_hz is not None else rec.shaft_hz
    if shaft is None:
        raise jg.ParameterError("no shaft speed in the file: give --shaft-hz")
    if a.shaft_hz is None and not (isinstance(shaft, (int, float)) and shaft > 0):
        raise jg.ParameterError(f"the file's shaft speed {shaft!r} is unusable: give --shaft-hz")
    check_record(rec.signal, rec.fs, geometry, shaft)  # before any work
    d = diagnose(
        rec.signal, rec.fs, geometry, shaft, estimate_speed=not a.no_speed_estimate, whiten=a.whiten
    )
    out = {**d.as_dict(), "file": str(a.file), "bearing": geometry.name}
    print(
        f"{a.file}: verdict {d.verdict} (margin {d.margin_db:.1f} dB), band "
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
