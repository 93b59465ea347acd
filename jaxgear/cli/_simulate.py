"""``jaxgear simulate``: simulate a rig and write the sensor signal (.npz) and a figure."""

from __future__ import annotations

import json
import os
import time

from .._sim.limits import MAX_SAMPLES, MAX_STEPS, check_rates
from ._options import add_rig_options, build_rig, check_distinct_outputs, say


def add_parser(sub) -> None:
    s = sub.add_parser("simulate", help="simulate a rig and write the sensor signal")
    add_rig_options(s, fault="ball")
    s.add_argument("--seed", type=int, default=0, help="slip seed (0); noise uses seed+1")
    s.add_argument("--duration", type=float, default=1.0, help="recorded duration [s] (1.0)")
    s.add_argument("--fs", type=float, default=48000.0, help="output sample rate [Hz] (48000)")
    s.add_argument(
        "--dt",
        type=float,
        default=None,
        help="largest integration step [s] (default 3.5e-6, shrunk to divide 1/fs)",
    )
    s.add_argument("--noise", type=float, default=0.0, help="white noise std [m/s^2] (0)")
    s.add_argument(
        "--precision",
        default="float64",
        choices=["float64", "float32"],
        help="float precision of the solve (float64, validated; float32 is faster)",
    )
    s.add_argument(
        "--speed-profile",
        default=None,
        metavar="SPEC",
        help=SPEED_HELP,
    )
    s.add_argument("--out", default="jaxgear_signal.npz", help="output .npz (jaxgear_signal.npz)")
    s.add_argument(
        "--plot", default=None, help="figure path (default: --out with .png); 'none' for no figure"
    )
    s.set_defaults(handler=run)


SPEED_HELP = (
    "shaft speed over the record (replaces --shaft-hz; times s, speeds Hz): "
    "constant:HZ | ramp:F0:F1[:T[:START]] (T: the duration) | "
    "updown:F0:F1[:T_UP[:T_DOWN[:HOLD]]] | sine:MEAN:DEPTH:HZ[:PHASE] (MEAN (1 + DEPTH "
    "sin(2 pi HZ t + PHASE))) | table:FILE.csv (rows 'time_s, speed_hz', linear between, "
    "held outside). The .npz then carries the shaft angle and tacho pulses as always"
)

def run(a) -> None:
    import numpy as np

    import jaxgear as jg

    from .._model.rig import resonance_hz, validate_rig
    from .._params import to_dict
    from .._sim.simulate import make_plan
    from ..diagnostics._loaders import AtomicOutputs, check_number, check_output
    from ..diagnostics._plot import plot_signal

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
        check_distinct_outputs([("--out", a.out), ("--plot", plot)])
    rig, block = build_rig(a)
    if a.speed_profile is not None:
        if a.shaft_hz is not None:
            raise jg.ParameterError("give --shaft-hz or --speed-profile, not both")
        from .._model.rig import with_speed
        from .._physics.speed import parse_speed

        rig = with_speed(rig, *parse_speed(a.speed_profile, a.duration))
    kw = {} if a.dt is None else {"dt": a.dt}
    plan, dt_used = make_plan(a.duration, a.fs, channels=(rig.sensor,), **kw)  # bad sizes fail
    if plan.n_steps > MAX_STEPS:
        raise jg.ParameterError(
            f"--duration {a.duration:g} s (and the settling) at a step of {dt_used:.3g} s is "
            f"{plan.n_steps:.3g} integration steps (about {190 * plan.n_steps / 1e9:.3g} GB); "
            "one run is limited "
            f"to {MAX_STEPS:.0e}: shorten --duration, use a larger --dt, or build a dataset "
            "(jaxgear dataset) of shorter records"
        )
    validate_rig(rig)  # every parameter's range, before the announcement below
    check_rates(rig, a.fs, dt_used)
    say(
        f"jaxgear: simulating {a.duration:g} s of rig {(a.rig or rig.name)!r} "
        f"({a.fault} fault) at fs={a.fs:g} Hz; the first run of a shape compiles (~15 s)"
    )
    if not jg.xla_flags_active():
        say(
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
    say(f"jaxgear: done in {time.perf_counter() - t0:.1f} s (compile + run)")
    geometry = rig.blocks[block].geometry
    speed = float(rig.operating.shaft_hz * rig.blocks[block].speed_ratio)
    freqs = jg.fault_frequencies(geometry, speed)
    meta = {
        **sig.meta,
        "speed_profile": a.speed_profile or f"constant:{float(rig.operating.shaft_hz):g}",
        "jaxgear_version": jg.__version__,
        "fault": {"type": a.fault, "block": block, **to_dict(rig.blocks[block].fault)},
        "fault_frequencies_hz": freqs.as_dict(),  # at operating.shaft_hz
        # per revolution of the reference shaft (shaft_angle): right at any speed
        "fault_orders": jg.fault_frequencies(
            geometry, float(rig.blocks[block].speed_ratio)
        ).as_dict(),
        "params": to_dict(rig),
    }
    # under temporary names, renamed when both are written: a failure leaves neither
    with AtomicOutputs() as outputs:
        with open(outputs.temp(a.out), "wb") as fh:
            np.savez(
                fh,
                accel=sig.accel,
                fs=np.float64(sig.fs),
                meta=json.dumps(meta),
                shaft_angle=sig.shaft_angle,  # [rad] at each sample
                tacho_times=sig.tacho,  # once-per-rev pulse times [s]
                # a TTL-like tacho channel: 1 over the first half of each revolution
                tacho=(np.mod(sig.shaft_angle, 2 * np.pi) < np.pi).astype(np.float64),
            )
        if plot.lower() != "none":
            fr = float(resonance_hz(rig.blocks[block]))
            band = (max(0.6 * fr, 1.0), min(1.4 * fr, 0.45 * a.fs))
            plot_signal(
                sig.accel,
                sig.fs,
                freqs,
                band,
                outputs.temp(plot),
                title=f"{rig.name}: {a.fault} fault, shaft "
                + (f"{speed:.2f} Hz" if a.speed_profile is None else a.speed_profile),
                fmt=os.path.splitext(plot)[1].lower().lstrip("."),
            )
    say(f"jaxgear: wrote {a.out} ({sig.accel.size} samples)")
    if plot.lower() != "none":
        say(f"jaxgear: wrote {plot}")
