"""``jaxgear fit``: fit a rig's damping and stiffness to a measured recording."""

from __future__ import annotations

import json
import os

G = 9.80665  # CWRU and MFPT records are in g


def add_parser(sub) -> None:
    p = sub.add_parser(
        "fit",
        help="fit damping and stiffness to a measured recording's spectrum",
        description=(
            "Fit the rig's stiffness and damping so that the simulated sensor PSD matches "
            "MEASURED's (log-PSD distance in dB over --band). A random broadband bearing "
            "force ([A]: flat spectrum) excites the model, its level fitted too, unless "
            "--no-excitation. CWRU/MFPT records in g are converted to m/s^2."
        ),
    )
    p.add_argument("measured", help="recording (.mat CWRU/MFPT, .npz, .npy, .csv, .wav)")
    p.add_argument("--rig", help="built-in rig (default: cwru for CWRU files, mfpt, else unsw)")
    p.add_argument("--config", help="starting parameters (TOML, as 'jaxgear params' prints)")
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE")
    p.add_argument("--channel", help="CWRU channel DE/FE/BA or .npz array (default DE/accel)")
    p.add_argument("--fs", type=float, help="sample rate [Hz] (files without one)")
    p.add_argument("--shaft-hz", type=float, help="shaft speed [Hz] (default: the file's)")
    p.add_argument(
        "--fault",
        default="none",
        choices=["none", "outer", "inner", "ball"],
        help="fault on the sensor's bearing during the record (default none)",
    )
    p.add_argument("--fault-width-mm", type=float, default=None, help="fault width [mm]")
    p.add_argument("--bearing", help="catalogue bearing for the sensor's block")
    p.add_argument(
        "--params",
        help="comma-separated parameter paths to fit (default: 'jaxgear params --fittable')",
    )
    p.add_argument("--band", help="LO,HI [Hz] of the log-PSD distance (default fs/100,0.45fs)")
    p.add_argument(
        "--nperseg", default="1024", help="Welch segment length(s), e.g. 512,2048 (1024)"
    )
    p.add_argument("--method", default="adam", choices=["adam", "lm"], help="optimiser (adam)")
    p.add_argument("--steps", type=int, default=100, help="most steps (100)")
    p.add_argument("--lr", type=float, default=0.05, help="Adam learning rate, log units (0.05)")
    p.add_argument("--duration", type=float, default=0.1, help="simulated s per seed (0.1)")
    p.add_argument("--seeds", type=int, default=4, help="slip seeds averaged per step (4)")
    p.add_argument("--seed", type=int, default=0, help="seed of the slip draws (0)")
    p.add_argument("--free-gain", action="store_true", help="fit the PSD shape, not its level")
    p.add_argument(
        "--prior-std",
        type=float,
        default=1.0,
        help="std of the prior on log parameters about the start (1.0; inf: none)",
    )
    p.add_argument("--noise", type=float, default=0.0, help="model noise std [m/s^2] (0)")
    p.add_argument(
        "--no-excitation", action="store_true", help="no random bearing force (seed model only)"
    )
    p.add_argument("--checkpoint", help="save the fit's state here (.npz) every 5 steps")
    p.add_argument("--resume", action="store_true", help="continue from --checkpoint")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", required=True, help="fitted parameters (TOML, for simulate --config)")
    p.add_argument("--report", help="write a JSON report (losses, values, std, status)")
    p.add_argument("--plot", help="write measured vs fitted PSD and the loss history (.png)")
    p.set_defaults(handler=_run)


def _pair(text: str, what: str) -> tuple[float, float]:
    from jaxgear import ParameterError

    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise ParameterError(f"{what} expects LO,HI in Hz, got {text!r}") from None
    return lo, hi


def _run(a) -> None:
    import time

    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxgear as jg
    from jaxgear import ParameterError
    from jaxgear._params import get_path, to_toml
    from jaxgear._simulate import make_plan, run
    from jaxgear.cli import _build_rig, _say

    from . import fit, make_target, param_space
    from ._excite import calibrate_excitation, with_excitation
    from ._plot import plot_fit

    if not a.out.endswith(".toml"):
        raise ParameterError(f"--out must end in .toml, got {a.out!r}")
    if a.resume and not a.checkpoint:
        raise ParameterError("--resume needs --checkpoint FILE")
    rec = jg.load_recording(a.measured, channel=a.channel, fs=a.fs)
    scale = G if rec.meta.get("format") in ("cwru", "mfpt") else 1.0
    x = rec.signal * scale
    if a.rig is None:
        a.rig = {"cwru": "cwru", "mfpt": "mfpt"}.get(rec.meta.get("format"), "unsw")
    if a.shaft_hz is None and rec.shaft_hz:
        a.shaft_hz = float(rec.shaft_hz)
    rig, _ = _build_rig(a)
    band = _pair(a.band, "--band") if a.band else None
    try:
        nperseg = tuple(int(v) for v in a.nperseg.split(","))
    except ValueError:
        raise ParameterError(f"--nperseg expects integers, got {a.nperseg!r}") from None
    target = make_target(
        x, rec.fs, band=band, nperseg=nperseg, free_gain=a.free_gain, noise_std=a.noise
    )
    make_plan(a.duration, rec.fs, channels=(rig.sensor,))  # bad sizes fail before compiling
    paths = [p.strip() for p in a.params.split(",")] if a.params else None
    for p in paths or ():
        get_path(rig, p)  # an unknown name fails here, before any simulation
    if not a.no_excitation and rig.operating.force_band == 0:
        rig = with_excitation(rig, band=0.45 * rec.fs)
        _say("jaxgear: calibrating the broadband excitation level (one simulation)")
        rig = calibrate_excitation(rig, target, duration=a.duration, seed=a.seed)
    space = param_space(rig, paths)
    _say(
        f"jaxgear: fitting {space.size} parameters of rig {rig.name!r} to {a.measured} "
        f"({rec.signal.size / rec.fs:.2f} s at {rec.fs:g} Hz), band {target.band[0]:g}-"
        f"{target.band[1]:g} Hz, {a.method}, {a.seeds} seeds x {a.duration:g} s per step"
    )
    res = fit(
        rig,
        target,
        space=space,
        method=a.method,
        steps=a.steps,
        duration=a.duration,
        seeds=a.seeds,
        seed=a.seed,
        learning_rate=a.lr,
        prior_std=a.prior_std,
        checkpoint=a.checkpoint,
        resume=a.resume,
        progress=not a.quiet,
    )
    _say(
        f"jaxgear: {res.message}; loss {res.initial_loss:.4g} -> {res.final_loss:.4g} dB^2 "
        f"(rms {res.initial_loss**0.5:.2f} -> {res.final_loss**0.5:.2f} dB) in "
        f"{res.wall_s:.0f} s"
    )
    for i, p in enumerate(res.paths):
        _say(
            f"  {p:32s} {res.initial[i]:11.4g} -> {res.fitted[i]:11.4g} {res.units[i]:>6s}  "
            f"std {100 * res.rel_std[i]:.3g} %  {res.status[i]}"
        )
    tmp = a.out + ".partial"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(f"# fitted by jaxgear fit to {os.path.basename(a.measured)}: {res.message}\n")
        fh.write(to_toml(res.rig))
    os.replace(tmp, a.out)
    _say(f"jaxgear: wrote {a.out}")
    if a.report:
        rep = {
            "measured": a.measured,
            "fs": rec.fs,
            "band": list(target.band),
            "nperseg": list(target.nperseg),
            "jaxgear_version": jg.__version__,
            **res.report(),
        }
        with open(a.report, "w", encoding="utf-8") as fh:
            json.dump(rep, fh, indent=1)
        _say(f"jaxgear: wrote {a.report}")
    if a.plot:
        t0 = time.perf_counter()
        plan, dt = make_plan(a.duration, rec.fs, channels=(rig.sensor,))
        keys = jax.random.split(jax.random.key(a.seed + 12345), a.seeds)
        sims = []
        for r in (rig, res.rig):
            acc = [np.asarray(run(r, k, jnp.asarray(dt), plan)[0][:, 0]) for k in keys]
            sims.append(np.stack(acc))
        plot_fit(
            x,
            rec.fs,
            sims[0],
            sims[1],
            res.history,
            a.plot,
            band=target.band,
            nperseg=target.nperseg[0],
            title=f"{rig.name} fitted to {a.measured}",
        )
        _say(f"jaxgear: wrote {a.plot} ({time.perf_counter() - t0:.0f} s)")
