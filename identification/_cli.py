"""``jaxgear fit``: fit a rig's damping and stiffness to a measured recording."""

from __future__ import annotations

import argparse
import json
import math
import os

from ._fit import DEFAULT_METHOD, DEFAULT_SEEDS, METHODS

DEFAULT_LR = 0.05  # --lr: Adam's learning rate (log units)
DEFAULT_POST_DURATION = 1.0  # --post-duration [s]


def add_parser(sub) -> None:
    from jaxgear.cli import add_rig_options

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
    p.add_argument(
        "measured",
        nargs="+",
        help=(
            "recording(s) (.mat CWRU/MFPT, .npz, .npy, .csv, .wav); several: one fit to all, "
            "sharing the parameters (the first is the one --out writes)"
        ),
    )
    add_rig_options(
        p,
        fault="none",
        rig_help="built-in rig (default: the rig of the record's format, cwru or mfpt, else unsw)",
    )
    p.add_argument(
        "--channel",
        help="CWRU channel DE/FE/BA or .npz array (default DE/accel; not for .npy/.csv/.wav); "
        "several, e.g. DE,FE: "
        "each recording's channels fitted together, each at the sensor of the rig's "
        "block of that name (de.res_y, fe.res_y), from one simulation",
    )
    p.add_argument("--fs", type=float, help="sample rate [Hz] (files without one)")
    p.add_argument(
        "--fault-of",
        action="append",
        default=[],
        metavar="FILE=KIND[@HOUR][:WIDTH]",
        help=(
            "a recording's known fault on the sensor's bearing: KIND a fault kind (outer, "
            "inner, ball, extended_outer, extended_inner), "
            "HOUR an outer-race fault's clock position as in --fault-clock (default: a "
            "catalogued CWRU record's own, 3, 6 or 12; else the centre of the load zone), "
            "WIDTH the slot width [m] (default the rig's, 0.1778e-3 for races); FILE as "
            "given or its base name; repeatable"
        ),
    )
    p.add_argument(
        "--fit-fault-width",
        action="store_true",
        help="also fit the slot width of the --fault-of records (one width, shared)",
    )
    p.add_argument(
        "--params",
        help="comma-separated parameter paths to fit (default: 'jaxgear params --fittable')",
    )
    p.add_argument("--band", help="LO,HI [Hz] of the log-PSD distance (default fs/100,0.45fs)")
    p.add_argument(
        "--nperseg", default="1024", help="Welch segment length(s), e.g. 512,2048 (1024)"
    )
    p.add_argument(
        "--method",
        default=DEFAULT_METHOD,
        choices=list(METHODS),
        help=f"optimiser ({DEFAULT_METHOD}: Levenberg-Marquardt, forward-mode Jacobian)",
    )
    p.add_argument(
        "--steps", type=int, default=None, help="most iterations (30; lbfgs and adam: 100)"
    )
    p.add_argument(
        "--restarts",
        type=int,
        default=0,
        help="refit from N further perturbed starts; 'identified' needs them to agree (0)",
    )
    p.add_argument(
        "--lr",
        type=float,
        default=None,
        help=f"Adam learning rate, log units ({DEFAULT_LR}; --method adam only)",
    )
    p.add_argument("--duration", type=float, default=0.1, help="simulated s per seed (0.1)")
    p.add_argument(
        "--seeds",
        type=int,
        default=DEFAULT_SEEDS,
        help=f"slip seeds averaged per step ({DEFAULT_SEEDS}: with 4 the fit's optimum is "
        "biased by about 3 std; README, issue 14)",
    )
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
    p.add_argument(
        "--modes",
        type=int,
        default=0,
        help="add up to N structural modes to the sensor path, started at the peaks of the "
        "measured PSD the model lacks, and fit them too (0: the seed's one resonance)",
    )
    p.add_argument(
        "--post-modes",
        type=int,
        default=0,
        help="after the fit, refit N sensor modes on each channel's block as a linear "
        "post-filter of one simulation (identification.fit_modes), at the fitted "
        "excitation level; the written rig carries them and the report flags modes at "
        "a bound (0: none)",
    )
    p.add_argument(
        "--post-background",
        type=int,
        default=None,
        help="with --post-modes: fit N background terms (jaxgear.BackgroundTerm: "
        "band-limited noise the sensor reads without the bearing) on each channel's block "
        "jointly with the modes (default: as many as the block has, so a rig's background "
        "is refitted, not dropped; 0 removes it)",
    )
    p.add_argument(
        "--post-duration",
        type=float,
        default=None,
        help=f"simulated s for --post-modes, per recording ({DEFAULT_POST_DURATION})",
    )
    p.add_argument("--checkpoint", help="save the fit's state here (.npz) every 5 steps")
    p.add_argument("--resume", action="store_true", help="continue from --checkpoint")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", required=True, help="fitted parameters (TOML, for simulate --config)")
    p.add_argument("--report", help="write a JSON report (losses, values, std, status)")
    p.add_argument(
        "--plot",
        help="write measured vs fitted PSD and the loss history (.png; 'none' or left "
        "out: no figure)",
    )
    p.set_defaults(handler=_run)


def _load_channel(path: str, channel: str | None, fs: float | None):
    """One recording's channel. A CWRU fan-end record loads its FE channel by default
    (its own bearing's), but the fit reads the rig's sensor, the drive end's: without
    ``--channel``, its DE channel."""
    import jaxgear as jg

    rec = jg.load_recording(path, channel=channel, fs=fs)
    if channel is None and rec.meta.get("format") == "cwru" and rec.meta["channel"] == "FE":
        rec = jg.load_recording(path, channel="DE", fs=fs)
    return rec


def _pair(text: str, what: str) -> tuple[float, float]:
    from jaxgear import ParameterError

    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise ParameterError(f"{what} expects LO,HI in Hz, got {text!r}") from None
    return lo, hi


def _parse_faults(a) -> dict:
    """--fault-of FILE=KIND[@HOUR][:WIDTH] -> {index of the measured file: (kind, width or
    None, clock hour or None)}."""
    from jaxgear import KIND_TABLE, ParameterError

    out = {}
    for text in a.fault_of:
        file, eq, spec = text.rpartition("=")
        if not eq or not file or not spec:
            raise ParameterError(f"--fault-of expects FILE=KIND[@HOUR][:WIDTH], got {text!r}")
        hits = [i for i, m in enumerate(a.measured) if file in (m, os.path.basename(m))]
        if len(hits) != 1:
            why = "matches none" if not hits else "matches several"
            raise ParameterError(
                f"--fault-of {text!r}: {file!r} {why} of the recordings ({', '.join(a.measured)})"
            )
        kind, colon, width = spec.partition(":")
        kind, at, hour = kind.partition("@")
        kinds = [k for k in KIND_TABLE if k != "none"]  # the fault-kind table
        if kind not in kinds:
            raise ParameterError(f"--fault-of {text!r}: KIND must be one of {', '.join(kinds)}")
        clock = None
        if at:
            if KIND_TABLE[kind].race != "outer":
                raise ParameterError(
                    f"--fault-of {text!r}: @HOUR places an outer-race fault, not {kind}"
                )
            try:
                clock = float(hour)
            except ValueError:
                clock = math.nan
            if not (math.isfinite(clock) and 0 <= clock <= 12):
                raise ParameterError(f"--fault-of {text!r}: HOUR must be a clock hour in [0, 12]")
        w = None
        if colon:
            try:
                w = float(width)
            except ValueError:
                w = math.nan
            if not (math.isfinite(w) and w > 0):
                raise ParameterError(f"--fault-of {text!r}: WIDTH must be a positive number [m]")
        if hits[0] in out:
            raise ParameterError(f"--fault-of: {file!r} given twice")
        out[hits[0]] = (kind, w, clock)
    if a.fit_fault_width and not out:
        raise ParameterError("--fit-fault-width needs a --fault-of record")
    return out


def _record_rig(a, rec, fault, several: bool):
    """The rig of one recording: its speed, and its known fault (--fault-of; with
    several recordings, those without one are healthy), an outer-race one where its
    clock hour puts it (`_fault_clock`)."""
    from jaxgear.cli import build_rig

    b = argparse.Namespace(**vars(a))
    b.shaft_hz = a.shaft_hz if a.shaft_hz is not None else (rec.shaft_hz or None)
    b.fault_block = _fault_block(a, rec)
    if fault is not None:
        b.fault, b.fault_width_mm = fault[0], None if fault[1] is None else fault[1] * 1e3
        b.fault_clock = fault[2]
    elif several:
        b.fault, b.fault_width_mm, b.fault_clock = "none", None, None
    b.fault_clock = _fault_clock(b, rec)
    return build_rig(b)[0]


def _fault_clock(b, rec) -> float | None:
    """The clock hour of a recording's outer-race fault: the one given (--fault-clock, or
    @HOUR of --fault-of), else a catalogued CWRU outer-race record's own (3, 6 or 12 o'clock,
    said on stderr), else None (the centre of the load zone)."""
    from jaxgear import KIND_TABLE
    from jaxgear.cli import say

    if b.fault == "none" or KIND_TABLE[b.fault].race != "outer" or b.fault_clock is not None:
        return b.fault_clock
    info = rec.meta.get("cwru") or {}
    if info.get("fault") == "outer" and info.get("position") is not None:
        name = rec.meta.get("file") or f"record {info['record']}"
        say(f"jaxgear: note: {name}: its outer-race fault sits at {info['position']} "
            f"o'clock (the CWRU catalogue; override with @HOUR or --fault-clock)")  # fmt: skip
        return float(info["position"])
    return None


def _fault_block(a, rec) -> str | None:
    """The block a recording's known fault sits in: the fan-end bearing for a CWRU
    fan-end record (the loader's ``meta["fan_end"]``, by name or catalogue; `build_rig`
    keeps the sensor's block on a rig without one); else None (the sensor's block)."""
    return "fe" if rec.meta.get("fan_end") else None


def _run(a) -> None:
    import jaxgear as jg
    from jaxgear import ParameterError, get_path, make_plan, set_path
    from jaxgear.cli import say

    from . import (
        add_modes,
        calibrate_excitation,
        fit,
        fit_modes,
        make_target,
        param_space,
        with_excitation,
    )

    _check_options(a)
    faults = _parse_faults(a)
    if len(a.measured) > 1 and a.checkpoint:
        raise ParameterError("--checkpoint fits one recording; drop it for several")
    band = _pair(a.band, "--band") if a.band else None
    try:
        nperseg = tuple(int(v) for v in a.nperseg.split(","))
    except ValueError:
        raise ParameterError(f"--nperseg expects integers, got {a.nperseg!r}") from None
    channels = [None] if a.channel is None else [c.strip() for c in a.channel.split(",")]
    if a.channel is not None and (not all(channels) or len(set(channels)) != len(channels)):
        raise ParameterError(f"--channel {a.channel!r}: name each channel once, e.g. DE,FE")
    recs, xs, rigs, targets = [], [], [], []  # targets: per recording, one per channel
    rig_name = a.rig
    for k, path in enumerate(a.measured):
        per_channel = [_load_channel(path, c, a.fs) for c in channels]
        rec = per_channel[0]
        x = rec.accel  # m/s^2, whatever the file's unit (CWRU and MFPT: g)
        if rig_name is None:
            rig_name = jg.rig_for_format(rec.meta.get("format"))
        a.rig = rig_name
        if len(a.measured) == 1 and a.shaft_hz is None and rec.shaft_hz:
            a.shaft_hz = float(rec.shaft_hz)
        rig = _record_rig(a, rec, faults.get(k), len(a.measured) > 1)
        b = band
        if b is not None and len(a.measured) > 1 and b[1] > rec.fs / 2:
            if b[0] >= 0.45 * rec.fs:
                raise ParameterError(
                    f"--band {b[0]:g},{b[1]:g} Hz: {os.path.basename(path)} (sampled at "
                    f"{rec.fs:g} Hz) holds none of it below 0.45 fs = {0.45 * rec.fs:g} Hz; "
                    "lower the band's start"
                )
            b = (b[0], 0.45 * rec.fs)  # a lower-rate record: its band ends below fs/2
            say(f"jaxgear: note: {os.path.basename(path)}: band {b[0]:g}-{b[1]:g} Hz "
                f"(0.45 fs at {rec.fs:g} Hz)")  # fmt: skip
        record_targets = []
        for c, r_c in zip(channels, per_channel):
            record_targets.append(
                make_target(
                    r_c.accel,
                    r_c.fs,
                    band=b,
                    nperseg=nperseg,
                    free_gain=a.free_gain,
                    noise_std=a.noise,
                    channel=_channel_dof(rig, c, len(channels)),
                )
            )
        # bad sizes fail before compiling or simulating
        plan, _ = make_plan(a.duration, rec.fs, channels=(rig.sensor,))
        need = max(record_targets[0].nperseg)
        if plan.n_out < need:
            raise ParameterError(
                f"--duration {a.duration:g} s gives {plan.n_out} samples at {rec.fs:g} Hz, "
                f"fewer than the Welch segment (--nperseg {need}): use --duration >= "
                f"{need / rec.fs:.3g} or a smaller --nperseg"
            )
        if a.post_modes:  # fewer samples and the modes would fit the model's scatter
            post_plan, _ = make_plan(a.post_duration, rec.fs, channels=(rig.sensor,))
            if post_plan.n_out < 8 * need:
                raise ParameterError(
                    f"--post-duration {a.post_duration:g} s gives {post_plan.n_out} samples "
                    f"at {rec.fs:g} Hz, fewer than 8 Welch segment lengths ({8 * need}): "
                    f"use --post-duration >= {8 * need / rec.fs:.3g}"
                )
        recs.append(rec)
        xs.append(x)
        rigs.append(rig)
        targets.append(tuple(record_targets))
    paths = None
    if a.params is not None:
        paths = [p.strip() for p in a.params.split(",")]
        if not any(paths):
            raise ParameterError("--params is empty: name parameters or drop the option")
        if not all(paths):
            raise ParameterError(f"--params {a.params!r} has an empty name")
    for p in paths or ():
        get_path(rigs[0], p.partition("@")[0])  # an unknown name fails here, before any work
    for rig in rigs:  # a fault wider than the ball, say: before the calibration runs
        jg.validate_rig(rig)
    calibrated = [not a.no_excitation and r.operating.force_band == 0 for r in rigs]
    if paths is not None:  # a path the space refuses (not a number, @k on one record,
        # a shared name whose value differs between records): before any simulation;
        # the level the calibration will set stands in for the 0 the rig holds now
        if len(rigs) > 1 and "operating.force_psd" in paths and any(calibrated):
            raise ParameterError(
                "operating.force_psd: each record's excitation level is calibrated on its "
                "own, so it differs between records: fit operating.force_psd@0, @1, ..."
            )
        probe = [set_path(r, "operating.force_psd", 1.0) if c else r
                 for r, c in zip(rigs, calibrated)]  # fmt: skip
        param_space(probe if len(rigs) > 1 else probe[0], paths)
    for k, (rig, rec, target) in enumerate(zip(rigs, recs, targets)):
        if not a.no_excitation and rig.operating.force_band == 0:
            rig = with_excitation(rig, band=0.45 * rec.fs)
            say("jaxgear: calibrating the broadband excitation level (one simulation)")
            rigs[k] = calibrate_excitation(rig, target[0], duration=a.duration, seed=a.seed)
    if a.modes:
        for t in targets[0]:  # each channel's block gets its own modes
            block = (t.channel or rigs[0].sensor).split(".")[0]
            say(f"jaxgear: picking up to {a.modes} sensor mode(s) of block {block!r} "
                "from the measured PSD")  # fmt: skip
            picked = add_modes(rigs[0], t, a.modes, duration=a.duration, seed=a.seed)
            modes = picked.blocks[block].modes
            rigs = [jg.with_modes(r, block, modes) for r in rigs]  # one structure, shared
            say(f"jaxgear: {block} sensor modes at " + (", ".join(
                f"{float(m.freq_hz):.0f} Hz (zeta {float(m.zeta):.3f})" for m in modes.values()
            ) or "none: no peak stands out"))  # fmt: skip
        if not a.no_excitation:  # the modes add power: the excitation level again
            rigs = [calibrate_excitation(r, t[0], duration=a.duration, seed=a.seed)
                    for r, t in zip(rigs, targets)]  # fmt: skip
    several = len(rigs) > 1
    one_or_all = rigs if several else rigs[0]  # one record's paths carry no @k
    if a.fit_fault_width:  # the width of the bearing the known faults sit in
        sensor = rigs[0].sensor.split(".")[0]
        held = {_fault_block(a, recs[k]) for k in faults}
        held = {b if b in rigs[0].blocks else sensor for b in held} or {sensor}
        if len(held) > 1:
            raise ParameterError(
                f"--fit-fault-width: the known faults sit in different bearings "
                f"({', '.join(sorted(held))}); fit their records separately"
            )
        (block,) = held
        if paths is None:
            paths = list(param_space(one_or_all).paths)
        paths.append(f"blocks.{block}.fault.width")
    space = param_space(one_or_all, paths)
    t0 = targets[0][0]
    def where(k):  # the faulted bearing, where it is not the sensor's
        at = _fault_block(a, recs[k])
        sensor = rigs[k].sensor.split(".")[0]
        return f" in block {at}" if at in rigs[k].blocks and at != sensor else ""

    what = ", ".join(
        f"{os.path.basename(m)}" + (f" ({faults[k][0]} fault{where(k)})" if k in faults else "")
        for k, m in enumerate(a.measured)
    )
    secs = ", ".join(f"{r.signal.size / r.fs:.2f} s at {r.fs:g} Hz" for r in recs)
    read = ", ".join(sorted({r.meta.get("channel") or "-" for r in recs}))
    named = a.channel if a.channel else f"{read}, the rig's sensor {rigs[0].sensor}"
    say(
        f"jaxgear: fitting {space.size} parameters of rig {rigs[0].name!r} to {what} "
        f"({secs}, channel {named}), "
        f"band {t0.band[0]:g}-{t0.band[1]:g} Hz, {a.method}, "
        f"{a.seeds} seeds x {a.duration:g} s per step"
        + (f", {a.restarts} restart(s)" if a.restarts else "")
    )
    res = fit(
        rigs if several else rigs[0],
        targets if several or len(channels) > 1 else targets[0][0],
        space=space,
        method=a.method,
        steps=a.steps,
        duration=a.duration,
        seeds=a.seeds,
        seed=a.seed,
        learning_rate=a.lr,
        prior_std=a.prior_std,
        restarts=a.restarts,
        checkpoint=a.checkpoint,
        resume=a.resume,
        progress=not a.quiet,
    )
    say(
        f"jaxgear: {res.message}; loss {res.initial_loss:.4g} -> {res.final_loss:.4g} dB^2 "
        f"(rms {res.initial_loss**0.5:.2f} -> {res.final_loss**0.5:.2f} dB) in "
        f"{res.wall_s:.0f} s"
    )
    if len(channels) > 1:
        rl = res.record_losses
        for m, names, c0, c1 in zip(
            a.measured, rl["channels"], rl["channel_initial"], rl["channel_final"]
        ):
            for c, l0, l1 in zip(names, c0, c1):
                say(f"  {os.path.basename(m)} {c}: rms {l0**0.5:.2f} -> {l1**0.5:.2f} dB")
    elif several:
        for m, l0, l1 in zip(a.measured, res.record_losses["initial"], res.record_losses["final"]):
            say(f"  {os.path.basename(m)}: rms {l0**0.5:.2f} -> {l1**0.5:.2f} dB")
    for i, p in enumerate(res.paths):
        spread = f"  spread {100 * res.spread[i]:.3g} %" if res.restarts else ""
        say(
            f"  {p:32s} {res.initial[i]:11.4g} -> {res.fitted[i]:11.4g} {res.units[i]:>6s}  "
            + (f"std {100 * res.rel_std[i]:.3g} %" if math.isfinite(res.rel_std[i]) else "")
            + f"{spread}  {res.status[i]}"
        )
    for i, p in enumerate(res.paths):
        if res.status_reason[i].startswith("downgraded"):
            say(f"jaxgear: {p}: {res.status_reason[i]}")
    if not res.converged:
        say(
            f"jaxgear: warning: the fit did not converge ({res.reason}); every parameter "
            "is 'not converged' and no uncertainty is reported: raise --steps or change "
            "the start"
        )
    out_rig, post = res.rig, None
    if a.post_modes:
        say(
            f"jaxgear: refitting {a.post_modes} sensor mode(s) per channel as a post-filter "
            f"({a.post_duration:g} s simulated per recording)"
        )
        blocks = {
            (t.channel or res.rig.sensor).split(".")[0] for rec in targets for t in rec
        } & set(res.rig.blocks)
        n_bg = {
            b: len(res.rig.blocks[b].background) if a.post_background is None else a.post_background
            for b in blocks
        }
        if any(n_bg.values()):
            say(
                "jaxgear: with background terms per block: "
                + ", ".join(f"{b} {n}" for b, n in sorted(n_bg.items()))
            )
        mf = fit_modes(
            res.rigs if several else res.rig,
            targets,
            a.post_modes,
            n_background=n_bg,
            duration=a.post_duration,
            seed=a.seed,
            fit_level=False,
        )
        out_rig, post = mf.rig, mf.report()
        first = mf.history[0]["rms_db"]
        for c, v in mf.rms_db.items():
            say(f"  post-filter {c}: rms {first[c]:.2f} -> {v:.2f} dB (closed form)")
        n_pairs = sum(len(p) for p in post["cancelling_pairs"].values())
        say(
            f"jaxgear: post-filter: {mf.message.rstrip('.')}; {post['modes_at_bounds']} of "
            f"{sum(len(m) for m in post['modes'].values())} modes at a bound and "
            f"{n_pairs} cancelling pair(s) (not identified)"
            + (
                f"; {post['background_at_bounds']} of "
                f"{sum(len(t) for t in post['background'].values())} background terms at a bound"
                if post["background"]
                else ""
            )
        )
    written: list = []  # (temporary, final): renamed only when everything succeeded
    try:
        _write_outputs(a, recs, xs, rigs, targets, res, written, faults, out_rig, post)
    except BaseException:
        for tmp, _ in written:
            if os.path.exists(tmp):
                os.remove(tmp)
        raise
    for tmp, final in written:
        os.replace(tmp, final)
        say(f"jaxgear: wrote {final}")


def _write_outputs(a, recs, xs, rigs, targets, res, written, faults, out_rig, post) -> None:
    """The fitted rig ``out_rig`` (``res.rig``, or with ``--post-modes`` its refitted
    modes), the report (with ``post``, the post-filter's report) and the plot."""
    import time

    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxgear as jg
    from jaxgear.cli import say

    from ._plot import plot_fit

    rec, x, rig, target = recs[0], xs[0], rigs[0], targets[0][0]
    names = ", ".join(os.path.basename(m) for m in a.measured)
    tmp = _tmp_name(a.out)
    written.append((tmp, a.out))
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(f"# fitted by jaxgear fit to {names}: {res.message}\n")
        if len(recs) > 1:
            fh.write(f"# the rig of the first record, {os.path.basename(a.measured[0])}\n")
        if post is not None:
            fh.write(f"# sensor modes refitted as a post-filter (--post-modes {a.post_modes})\n")
            if post["background"]:
                fh.write("# with background terms fitted jointly (--post-background)\n")
        fh.write(jg.to_toml(out_rig))
    if a.report:
        rep = {
            "measured": a.measured[0] if len(a.measured) == 1 else list(a.measured),
            "fs": rec.fs,
            "band": list(target.band),
            "nperseg": list(target.nperseg),
            "jaxgear_version": jg.__version__,
            **res.report(),
            "post_modes": post,
        }
        if len(recs) > 1:
            for k, entry in enumerate(rep["records"]):
                entry.update(
                    measured=a.measured[k],
                    fs=recs[k].fs,
                    band=list(targets[k][0].band),
                    fault=_fault_entry(rigs[k]),
                )
        else:
            rep["fault"] = _fault_entry(rig)
        tmp = _tmp_name(a.report)
        written.append((tmp, a.report))
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(rep, fh, indent=1, allow_nan=False)
    if a.plot:  # the first recording's first channel, where the fit read it
        t0 = time.perf_counter()
        dof = target.channel or rig.sensor
        plan, dt = jg.make_plan(a.duration, rec.fs, channels=(dof,))
        keys = jax.random.split(jax.random.key(a.seed + 12345), a.seeds)
        run = eqx.filter_jit(jg.trajectory)
        sims = []
        for r in (rig, out_rig):
            acc = [np.asarray(run(r, k, jnp.asarray(dt), plan)[0][:, 0]) for k in keys]
            sims.append(np.stack(acc))
        tmp = _tmp_name(a.plot)
        written.append((tmp, a.plot))
        plot_fit(
            x,
            rec.fs,
            sims[0],
            sims[1],
            res.history,
            tmp,
            band=target.band,
            nperseg=target.nperseg[0],
            title=f"{rig.name} fitted to {os.path.basename(a.measured[0])} ({dof})",
        )
        say(f"jaxgear: plotted ({time.perf_counter() - t0:.0f} s)")


def _fault_entry(rig) -> dict | None:
    """The report's ``fault``: the rig's known fault (kind, block, slot width [m], angle
    [rad]; for an outer race also its clock hour, `jaxgear.clock_hour`), or None for a
    healthy rig."""
    import numpy as np

    from jaxgear import KIND_TABLE, clock_hour

    names = {k.code: name for name, k in KIND_TABLE.items()}
    for block, b in rig.blocks.items():
        code = int(np.ravel(b.fault.kind)[0])
        if code:
            angle = float(np.ravel(b.fault.angle)[0])
            entry = {"kind": names[code], "block": block,
                     "width_m": float(np.ravel(b.fault.width)[0]), "angle_rad": angle}  # fmt: skip
            if KIND_TABLE[names[code]].race == "outer":
                entry["clock_hour"] = round(clock_hour(angle), 3) or 12.0  # 11.9999 -> 12
            return entry
    return None


def _channel_dof(rig, channel: str | None, n_channels: int) -> str | None:
    """The rig DOF a recording's channel is read at: the sensor of the block named
    like the channel (CWRU DE -> de.res_y, FE -> fe.res_y), also when it is the only
    one (``--channel FE`` alone was compared with the rig's sensor, the drive end's);
    no ``--channel``, or one that names no block (an ``.npz`` array): the rig's sensor
    (None). A CWRU channel no block reads (BA, the base plate) is refused."""
    from jaxgear import ParameterError

    block = None if channel is None else channel.lower()
    if n_channels == 1 and block not in rig.blocks and block != "ba":
        return None
    if block not in rig.blocks:
        raise ParameterError(
            f"--channel {channel}: rig {rig.name!r} has no block {block!r} to read it at "
            f"(its blocks: {', '.join(rig.blocks)})"
        )
    return f"{block}.res_y"


def _tmp_name(path: str) -> str:
    """A temporary name beside path, with its extension (matplotlib reads the format
    from it)."""
    head, tail = os.path.split(path)
    return os.path.join(head, f".{tail}.partial{os.path.splitext(tail)[1]}")


def _writable(path: str, option: str) -> None:
    """Fail now (not after the fit) where ``path`` cannot be written."""
    from jaxgear import ParameterError

    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise ParameterError(f"{option} {path!r} is a directory")
    if not os.path.isdir(folder):
        raise ParameterError(f"{option} {path!r}: directory {folder!r} does not exist")
    probe = os.path.join(folder, f".{os.path.basename(path)}.probe-{os.getpid()}")
    try:
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError as e:
        raise ParameterError(f"{option} {path!r} cannot be written: {e.strerror}") from None
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise ParameterError(f"{option} {path!r} cannot be written: permission denied")


def _check_options(a) -> None:
    """Every option that needs no data, checked before any file is read or simulated."""
    from jaxgear import ParameterError
    from jaxgear.cli import PLAIN_ARRAYS, check_distinct_outputs

    if not a.out.endswith(".toml"):
        raise ParameterError(f"--out must end in .toml, got {a.out!r}")
    if a.resume and not a.checkpoint:
        raise ParameterError("--resume needs --checkpoint FILE")
    if a.resume and not os.path.isfile(a.checkpoint):  # a mistyped path lost the fit
        raise ParameterError(
            f"--resume: no checkpoint at {a.checkpoint} (none saved yet?): run without "
            "--resume to start the fit"
        )
    if a.steps is not None and a.steps < 1:
        raise ParameterError(f"--steps must be >= 1, got {a.steps}")
    if a.seeds < 1:
        raise ParameterError(f"--seeds must be >= 1, got {a.seeds}")
    if a.restarts < 0:
        raise ParameterError(f"--restarts must be >= 0, got {a.restarts}")
    if a.modes < 0:
        raise ParameterError(f"--modes must be >= 0, got {a.modes}")
    if a.post_modes < 0:
        raise ParameterError(f"--post-modes must be >= 0, got {a.post_modes}")
    if a.post_background is not None:
        if a.post_background < 0:
            raise ParameterError(f"--post-background must be >= 0, got {a.post_background}")
        if not a.post_modes:
            raise ParameterError(
                "--post-background is fitted with the post-filter modes: add --post-modes N"
            )
    if a.post_duration is not None:
        if not (math.isfinite(a.post_duration) and a.post_duration > 0):
            raise ParameterError(
                f"--post-duration must be a finite number > 0, got {a.post_duration:g}"
            )
        if not a.post_modes:
            raise ParameterError(
                "--post-duration applies to --post-modes only: add --post-modes N or drop it"
            )
    else:
        a.post_duration = DEFAULT_POST_DURATION
    if a.lr is not None:
        if not (math.isfinite(a.lr) and a.lr > 0):
            raise ParameterError(f"--lr must be a finite number > 0, got {a.lr:g}")
        if a.method != "adam":
            raise ParameterError(
                f"--lr applies to --method adam only (--method is {a.method}): drop --lr"
            )
    else:
        a.lr = DEFAULT_LR
    if a.channel is not None:
        plain = [m for m in a.measured if os.path.splitext(m)[1].lower() in PLAIN_ARRAYS]
        if plain:
            ext = os.path.splitext(plain[0])[1].lower()
            raise ParameterError(
                f"--channel names a CWRU channel or an .npz array; a {ext} file is read from "
                f"its first column ({plain[0]}): drop --channel"
            )
    given = a.fault != "none" or a.fault_width_mm is not None or a.fault_clock is not None
    if given and (a.fault_of or len(a.measured) > 1):  # each record's fault is --fault-of's
        raise ParameterError(
            "--fault, --fault-width-mm and --fault-clock are for one recording without "
            "--fault-of: give the fault as --fault-of FILE=KIND[@HOUR][:WIDTH]"
        )
    if a.fault_width_mm is not None and a.fault == "none":
        raise ParameterError("--fault-width-mm needs a fault: --fault is none")
    if not (a.prior_std > 0):  # inf: no prior; nan, 0 and negatives fail
        raise ParameterError(f"--prior-std must be > 0 (inf: no prior), got {a.prior_std:g}")
    if not (math.isfinite(a.duration) and a.duration > 0):
        raise ParameterError(f"--duration must be a finite number > 0, got {a.duration:g}")
    if not (math.isfinite(a.noise) and a.noise >= 0):
        raise ParameterError(f"--noise must be finite and >= 0, got {a.noise:g}")
    if a.checkpoint and a.method.startswith("optx"):
        raise ParameterError(f"--method {a.method} runs as one program: no --checkpoint")
    if a.report and not a.report.endswith(".json"):
        raise ParameterError(f"--report must end in .json, got {a.report!r}")
    if a.plot is not None and a.plot.lower() == "none":
        a.plot = None  # as simulate --plot none: no figure
    if a.plot:
        from ._plot import check_figure_format

        check_figure_format(a.plot, "--plot")
    outs = [("--out", a.out), ("--report", a.report), ("--plot", a.plot)]
    outs.append(("--checkpoint", a.checkpoint))
    check_distinct_outputs(outs, inputs=a.measured)
    for option, path in outs:
        if path:
            _writable(path, option)


