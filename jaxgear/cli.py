"""The ``jaxgear`` command line: simulate, params, dofs, diagnose, fit, dataset.

User errors exit with status 2 and one line on stderr, never a traceback. All work
runs inside ``jax.enable_x64(True)`` (float64 is the default precision) without
changing JAX's global configuration.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time

EPILOG = "Units are SI unless an option says otherwise. Exit status 2: bad input."


class _Parser(argparse.ArgumentParser):
    """argparse with jaxgear's error format (one line on stderr, status 2) and negative
    numbers in any float syntax taken as values (``--dt -1e-6``), not as options."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE
        )

    def error(self, message):
        command = self.prog.partition(" ")[2]  # "jaxgear simulate" -> "simulate"
        where = f"{command}: " if command else ""
        self.exit(2, f"jaxgear: error: {where}{message} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="jaxgear", description=__doc__.splitlines()[0], epilog=EPILOG)
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="simulate a rig and write the sensor signal")
    s.add_argument(
        "--rig",
        default=None,
        help="built-in rig: unsw (default), cwru, mfpt or cwru-fitted; or --config's",
    )
    s.add_argument("--config", help="TOML parameter file (as printed by 'jaxgear params')")
    s.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="PATH=VALUE",
        help="override one parameter, e.g. blocks.de.geometry.kb=9e9 (repeatable)",
    )
    from ._faults import KINDS  # the fault-kind table: every kind it lists

    s.add_argument(
        "--fault",
        default="ball",
        choices=list(KINDS),
        help="fault on the sensor's bearing (default: ball, the paper's case; extended_*: "
        "a rough arc of 1/8 of the race)",
    )
    s.add_argument(
        "--fault-width-mm",
        type=float,
        default=None,
        help="fault slot width 2x [mm] (default: the rig's, 0.1778 mm = 0.007 in)",
    )
    s.add_argument("--bearing", help="catalogue bearing for the sensor's block (e.g. skf6205)")
    s.add_argument("--duration", type=float, default=1.0, help="recorded duration [s] (1.0)")
    s.add_argument("--fs", type=float, default=48000.0, help="output sample rate [Hz] (48000)")
    s.add_argument("--dt", type=float, default=None, help="largest integration step [s]")
    s.add_argument("--shaft-hz", type=float, default=None, help="shaft speed [Hz]")
    s.add_argument("--seed", type=int, default=0, help="slip seed (0); noise uses seed+1")
    s.add_argument("--noise", type=float, default=0.0, help="white noise std [m/s^2] (0)")
    s.add_argument(
        "--precision",
        default="float64",
        choices=["float64", "float32"],
        help="float precision of the solve (float64, validated; float32 is faster)",
    )
    s.add_argument("--out", default="jaxgear_signal.npz", help="output .npz (jaxgear_signal.npz)")
    s.add_argument(
        "--plot", default=None, help="figure path (default: --out with .png); 'none' for no figure"
    )

    q = sub.add_parser("params", help="print a rig's parameters as TOML")
    q.add_argument("--rig", default="unsw")
    q.add_argument(
        "--fittable", action="store_true", help="only what `jaxgear fit` trains by default"
    )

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

    d = sub.add_parser("dofs", help="print a rig's DOF table")
    d.add_argument("--rig", default="unsw")
    # subcommands defined beside the code they drive; each sets ``handler``
    from identification._cli import add_parser as add_fit_parser

    from ._dataset_cli import add_parser as add_dataset_parser

    add_fit_parser(sub)
    add_dataset_parser(sub)
    return p


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _build_rig(a):
    import equinox as eqx

    import jaxgear as jg
    from jaxgear._faults import KIND_TABLE
    from jaxgear._loaders import check_number
    from jaxgear._params import load_config, parse_assignment, set_path
    from jaxgear._rig import sensor_block

    check_number(a.shaft_hz, "--shaft-hz")
    check_number(a.fault_width_mm, "--fault-width-mm")
    check_number(a.seed, "--seed", low=0, strict=False, integer=True, high=2**63 - 2)
    if a.config:
        try:
            with open(a.config, encoding="utf-8") as fh:
                text = fh.read()
        except (OSError, UnicodeDecodeError) as e:
            why = getattr(e, "strerror", None) or "not UTF-8 text"
            raise jg.ParameterError(f"cannot read --config {a.config}: {why}") from None
        rig = load_config(text, jg.rig(a.rig or "unsw"))
        if a.rig and rig.name != a.rig:
            raise jg.ParameterError(
                f"--config {a.config} is for rig {rig.name!r}, but --rig is {a.rig!r}: "
                "drop --rig (the file's rig is used) or use a config of that rig"
            )
    else:
        rig = jg.rig(a.rig or "unsw")
    block = sensor_block(rig)
    if a.bearing:
        rig = eqx.tree_at(lambda r: r.blocks[block].geometry, rig, jg.bearing(a.bearing))
    if a.shaft_hz is not None:
        rig = set_path(rig, "operating.shaft_hz", a.shaft_hz)
    if a.fault != "none" or a.fault_width_mm is not None:
        kind = KIND_TABLE[a.fault]
        width = kind.default_width(rig.blocks[block].geometry)
        width = a.fault_width_mm * 1e-3 if a.fault_width_mm is not None else width
        # an outer-race fault sits at the centre of the load zone, as in the CWRU @6 records
        angle = jg.load_zone_angle(rig, block) if kind.race == "outer" else None
        rig = jg.with_fault(rig, block, jg.fault(a.fault, width, angle=angle, seed=a.seed))
    for text in a.set:
        rig = set_path(rig, *parse_assignment(text))
    return rig, block


def _simulate(a) -> None:
    import numpy as np

    import jaxgear as jg
    from jaxgear._loaders import AtomicOutputs, check_number, check_output
    from jaxgear._params import to_dict
    from jaxgear._plot import plot_signal
    from jaxgear._rig import resonance_hz, validate_rig
    from jaxgear._simulate import make_plan

    # every input and output is checked before any work
    check_number(a.duration, "--duration")
    check_number(a.fs, "--fs")
    check_number(a.dt, "--dt")
    check_number(a.noise, "--noise", strict=False)
    n_out = a.duration * a.fs
    if n_out > MAX_SAMPLES:
        raise jg.ParameterError(
            f"--duration {a.duration:g} s at --fs {a.fs:g} Hz is {n_out:.3g} samples "
            f"({8 * n_out / 2**30:.3g} GiB); one run is limited to {MAX_SAMPLES:.0e} samples "
            f"({8 * MAX_SAMPLES / 2**30:.2g} GiB): shorten --duration, lower --fs, or build "
            "a dataset (jaxgear dataset) of shorter records"
        )
    check_output(a.out, "--out", suffixes=(".npz",))
    plot = a.out[: -len(".npz")] + ".png" if a.plot is None else a.plot
    if plot.lower() != "none":
        check_output(plot, "--plot", figure=True)
    rig, block = _build_rig(a)
    kw = {} if a.dt is None else {"dt": a.dt}
    _, dt_used = make_plan(a.duration, a.fs, channels=(rig.sensor,), **kw)  # bad sizes fail here
    validate_rig(rig)  # every parameter's range, before the announcement below
    _check_rates(rig, a.fs, dt_used)
    _say(
        f"jaxgear: simulating {a.duration:g} s of rig {rig.name!r} "
        f"({a.fault} fault) at fs={a.fs:g} Hz; the first run of a shape compiles (~15 s)"
    )
    if not jg.xla_flags_active():
        _say(
            "jaxgear: note: running without the XLA loop setting (JAXGEAR_XLA_FLAGS=0 or a "
            "conflicting XLA_FLAGS): about 10x slower on the CPU; see "
            "jaxgear.recommended_xla_flags()"
        )
    t0 = time.perf_counter()
    sig = jg.simulate(
        rig,
        duration=a.duration,
        fs=a.fs,
        seed=a.seed,
        noise_std=a.noise,
        precision=a.precision,
        **kw,
    )
    _say(f"jaxgear: done in {time.perf_counter() - t0:.1f} s (compile + run)")
    geometry = rig.blocks[block].geometry
    speed = float(rig.operating.shaft_hz * rig.blocks[block].speed_ratio)
    freqs = jg.fault_frequencies(geometry, speed)
    meta = {
        **sig.meta,
        "jaxgear_version": jg.__version__,
        "fault": {"type": a.fault, "block": block, **to_dict(rig.blocks[block].fault)},
        "fault_frequencies_hz": freqs.as_dict(),
        "params": to_dict(rig),
    }
    # under temporary names, renamed when both are written: a failure leaves neither
    with AtomicOutputs() as outputs:
        with open(outputs.temp(a.out), "wb") as fh:
            np.savez(fh, accel=sig.accel, fs=np.float64(sig.fs), meta=json.dumps(meta))
        if plot.lower() != "none":
            fr = float(resonance_hz(rig.blocks[block]))
            band = (max(0.6 * fr, 1.0), min(1.4 * fr, 0.45 * a.fs))
            plot_signal(
                sig.accel,
                sig.fs,
                freqs,
                band,
                outputs.temp(plot),
                title=f"{rig.name}: {a.fault} fault, shaft {speed:.2f} Hz",
                fmt=os.path.splitext(plot)[1].lower().lstrip("."),
            )
    _say(f"jaxgear: wrote {a.out} ({sig.accel.size} samples)")
    if plot.lower() != "none":
        _say(f"jaxgear: wrote {plot}")


MAX_SAMPLES = 10**8  # output samples of one simulate run (0.75 GiB of float64)
RATE_FRACTION_FS = 0.15  # fault and mesh lines below 0.15 fs: 3 harmonics under 0.45 fs
STEPS_PER_PERIOD = 50  # integration steps per period of the fastest fault or mesh line


def _check_rates(rig, fs: float, dt: float) -> None:
    """The fastest characteristic line (BPFO, BPFI, 2xBSF of every bearing; the mesh
    frequency) must lie well below the output Nyquist and the integration rate."""
    import jaxgear as jg
    from jaxgear._loaders import check_number

    shaft = check_number(float(rig.operating.shaft_hz), "shaft speed operating.shaft_hz")
    lines = []
    for name, b in rig.blocks.items():
        ff = jg.fault_frequencies(b.geometry, shaft * float(b.speed_ratio)).as_dict()
        lines += [(float(ff[k]), f"{k.upper()} of bearing {name}") for k in ("bpfo", "bpfi")]
        lines.append((float(ff["2xbsf"]), f"2xBSF of bearing {name}"))
    lines += [(m.z1 * shaft, f"mesh frequency of {name}") for name, m in rig.meshes.items()]
    f, what = max(lines)
    limit = min(RATE_FRACTION_FS * fs, 1.0 / (STEPS_PER_PERIOD * dt))
    if f > limit:
        raise jg.ParameterError(
            f"shaft speed operating.shaft_hz = {shaft:g} Hz puts the {what} at {f:.4g} Hz; "
            f"it must stay below {RATE_FRACTION_FS:g} fs = {RATE_FRACTION_FS * fs:.4g} Hz "
            f"(harmonics under the output Nyquist) and 1/({STEPS_PER_PERIOD} dt) = "
            f"{1 / (STEPS_PER_PERIOD * dt):.4g} Hz: lower --shaft-hz or raise --fs"
        )


def _params(a) -> None:
    import jaxgear as jg
    from jaxgear._params import fittable_paths

    rig = jg.rig(a.rig)
    print(jg.to_toml(rig, only=fittable_paths(rig) if a.fittable else None), end="")


def _diagnose(a) -> None:
    import jaxgear as jg
    from jaxgear._diagnostics import check_record, diagnose
    from jaxgear._kurtogram import kurtogram
    from jaxgear._loaders import AtomicOutputs, check_number, check_output, load

    check_number(a.fs, "--fs")
    check_number(a.shaft_hz, "--shaft-hz")
    if a.json:
        check_output(a.json, "--json")
    if a.plot:
        check_output(a.plot, "--plot", figure=True)
    rec = load(a.file, channel=a.channel, fs=a.fs)
    if a.fs is not None and rec.meta.get("expected_fs") and a.fs != rec.meta["expected_fs"]:
        _say(
            f"jaxgear: warning: --fs {a.fs:g}, but {rec.meta['fs_source']} is sampled at "
            f"{rec.meta['expected_fs']:g} Hz"
        )
    if rec.meta.get("fs_assumed"):
        _say(f"jaxgear: note: {a.file} states no sample rate; assuming {rec.fs:g} Hz (--fs)")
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
            from jaxgear._plot import plot_diagnosis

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


def _dofs(a) -> None:
    import jaxgear as jg

    table = jg.dof_table(jg.rig(a.rig))
    width = max(len(d.name) for d in table)
    print(f"{'index':>5}  {'name':<{width}}  unit  meaning")
    for i, d in enumerate(table):
        print(f"{i:>5}  {d.name:<{width}}  {d.unit:<4}  {d.meaning}")
    print(f"total: {len(table)} DOFs")


def _enable_compilation_cache(jax) -> str | None:
    """JAX's persistent compilation cache for the CLI: a second run of the same shape
    loads its program instead of compiling it. Directory: ``JAXGEAR_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/jaxgear/xla`` (``~/.cache/jaxgear/xla``); ``JAXGEAR_CACHE=0``
    turns it off. Returns the directory in use, or None."""
    if os.environ.get("JAXGEAR_CACHE", "1") == "0":
        return None
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    path = os.environ.get("JAXGEAR_CACHE_DIR") or os.path.join(root, "jaxgear", "xla")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None  # an unwritable cache is no reason to fail: compile every time
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    from jaxgear import _xla

    _xla.use_recommended_xla_flags()  # before JAX's first computation
    import jax

    from jaxgear import JaxgearError

    _enable_compilation_cache(jax)

    try:
        with jax.enable_x64(True):
            commands = {
                "simulate": _simulate,
                "params": _params,
                "dofs": _dofs,
                "diagnose": _diagnose,
            }
            handler = getattr(args, "handler", None) or commands[args.command]
            handler(args)
    except JaxgearError as e:
        print(f"jaxgear: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
