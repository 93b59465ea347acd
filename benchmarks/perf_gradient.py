"""Cost and memory of the identification loss and its gradient (UNSW, float64).

The loss is the identification-style log-PSD distance: the mean over 1-20 kHz of the
squared difference between 10 log10 of the simulated sensor's Welch PSD (1024 points)
and a fixed target PSD (the same rig with the four parameters changed by
exp(0.1, -0.2, 0.1, 0.1)), as a function of the log-factors theta of four stiffness and
damping parameters of the sensor's block: res_k, res_c, ped_ky, ped_cy.

One program per process (``--mode``), so that peak memory belongs to it:

- ``forward``: the loss alone;
- ``reverse``: ``jax.value_and_grad`` with the library's default adjoint,
  ``diffrax.RecursiveCheckpointAdjoint()`` (its checkpoint count is reported);
- ``reverse_all_steps``: the same with a checkpoint at every step (what-if);
- ``forward_mode``: value and gradient by forward mode, ``trajectory(...,
  adjoint=diffrax.ForwardMode())`` and ``jax.jvp`` vmapped over the 4 directions;
- ``forward_mode_1``: one ``jax.jvp`` direction (the cost of one tangent, what-if).

Every mode runs with jaxgear's XLA loop setting (``JAXGEAR_XLA_FLAGS=0`` turns it off,
to see whether a mode's loop profits from it).

    python benchmarks/perf_gradient.py --mode reverse [--duration 0.25] [--repeats 2]

Prints one JSON document (times, compile time, memory).
"""

from __future__ import annotations

import argparse
import math
import pathlib

import jaxgear as jg

jg.use_recommended_xla_flags()  # before JAX's first computation

import jax

jax.config.update("jax_enable_x64", True)

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
from perf_common import (
    BAND,
    FS,
    NPERSEG,
    SENSOR_BLOCK,
    compile_timed,
    emit,
    log,
    machine,
    memory_mb,
    paper_rig,
    reset_peak_rss,
    run_timed,
    summary,
)

from jaxgear import make_plan, trajectory, welch_psd

FIELDS = ("res_k", "res_c", "ped_ky", "ped_cy")
THETA_TARGET = (0.1, -0.2, 0.1, 0.1)


def default_checkpoints(max_steps: int) -> int:
    """equinox's checkpoint count when ``RecursiveCheckpointAdjoint(checkpoints=None)``
    (equinox.internal.checkpointed_while_loop: O(sqrt(2 max_steps)))."""
    return math.floor(-1.5 + math.sqrt(2 * max_steps + 0.25)) + 1


def build(duration: float, adjoint=None):
    """(loss, plan): the jittable loss(theta [4], target_db) -> (loss, log-PSD)."""
    rig = paper_rig()
    plan, dt = make_plan(duration, FS, channels=(rig.sensor,))
    dt = jnp.asarray(dt)
    nperseg = min(NPERSEG, plan.n_out)  # short smoke-test records
    freqs = np.fft.rfftfreq(nperseg, 1.0 / FS)
    band = (freqs >= BAND[0]) & (freqs <= BAND[1])

    def scaled(theta):
        block = rig.blocks[SENSOR_BLOCK]
        values = [getattr(block, f) * jnp.exp(theta[i]) for i, f in enumerate(FIELDS)]
        return eqx.tree_at(
            lambda r: [getattr(r.blocks[SENSOR_BLOCK], f) for f in FIELDS], rig, values
        )

    def loss(theta, target_db):
        acc, _ = trajectory(scaled(theta), jax.random.key(0), dt, plan, adjoint=adjoint)
        log_psd = 10.0 * jnp.log10(welch_psd(acc[:, 0], FS, nperseg=nperseg)[1][band])
        return jnp.mean((log_psd - target_db) ** 2), log_psd

    return loss, plan, int(band.sum())


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=0.25)
    ap.add_argument(
        "--mode",
        choices=("forward", "reverse", "reverse_all_steps", "forward_mode", "forward_mode_1"),
        default="reverse",
    )
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--target", help="cached target spectrum (.npy; made if absent)")
    a = ap.parse_args()
    mem = {"after_import": memory_mb()}
    probe_plan, _ = make_plan(a.duration, FS, channels=("out_a.res_y",))
    adjoint = {
        "forward": None,
        "reverse": None,
        "reverse_all_steps": diffrax.RecursiveCheckpointAdjoint(checkpoints=probe_plan.n_steps),
        "forward_mode": diffrax.ForwardMode(),
        "forward_mode_1": diffrax.ForwardMode(),
    }[a.mode]
    loss, plan, n_bins = build(a.duration, adjoint)
    theta = jnp.zeros(len(FIELDS))
    if a.mode == "forward":
        fn = jax.jit(loss)
    elif a.mode == "forward_mode":

        def value_and_grad(th, target_db):
            # one jvp per parameter direction, vmapped: the primal is computed once
            def f(x):
                return loss(x, target_db)[0]

            vals, tangents = jax.vmap(lambda e: jax.jvp(f, (th,), (e,)))(jnp.eye(th.shape[0]))
            return vals[0], tangents

        fn = jax.jit(value_and_grad)
    elif a.mode == "forward_mode_1":

        def value_and_grad(th, target_db):  # one direction: the cost of one tangent
            return jax.jvp(lambda x: loss(x, target_db)[0], (th,), (jnp.ones_like(th),))

        fn = jax.jit(value_and_grad)
    else:
        fn = jax.jit(jax.value_and_grad(lambda th, tg: loss(th, tg)[0]))
    mem["after_build"] = memory_mb()
    target_file = pathlib.Path(a.target or f"/tmp/jaxgear_perf_target_{a.duration}.npy")
    have_target = target_file.exists()
    target = jnp.asarray(np.load(target_file)) if have_target else jnp.zeros(n_bins)
    assert target.shape == (n_bins,), "stale target file"
    compiled, compile_s, compile_cpu = compile_timed(fn, theta, target)
    mem["after_compile"] = memory_mb()
    if not have_target:  # the target: the forward program at THETA_TARGET
        log("computing the target spectrum")
        fwd = compiled if a.mode == "forward" else jax.jit(build(a.duration)[0])
        target = fwd(jnp.asarray(THETA_TARGET), target)[1]
        np.save(target_file, np.asarray(target))
    peak_reset = reset_peak_rss()
    out, times = run_timed(compiled, theta, target, repeats=a.repeats)
    mem["after_run"] = memory_mb()
    value, grad = (out[0], None) if a.mode == "forward" else out
    doc = {
        "benchmark": "gradient",
        "mode": a.mode,
        "duration_s": a.duration,
        "steps": plan.n_steps,
        "parameters": [f"blocks.{SENSOR_BLOCK}.{f}" for f in FIELDS],
        "adjoint": {
            "forward": "none (no differentiation)",
            "reverse": "diffrax.RecursiveCheckpointAdjoint(checkpoints=None), "
            f"equinox default: {default_checkpoints(plan.n_steps)} checkpoints",
            "reverse_all_steps": f"diffrax.RecursiveCheckpointAdjoint(checkpoints={plan.n_steps})",
            "forward_mode": "diffrax.ForwardMode(), jax.jvp vmapped over 4 directions",
            "forward_mode_1": "diffrax.ForwardMode(), jax.jvp along one direction (what-if)",
        }[a.mode],
        "compile_s": round(compile_s, 2),
        "compile_cpu_s": round(compile_cpu, 2),
        **summary(times),
        "loss": float(value),
        "grad": None if grad is None else [float(g) for g in np.atleast_1d(np.asarray(grad))],
        "memory_mb": mem,
        # peak of the whole process (compilation included), and of the runs alone
        "peak_rss_mb": mem["after_run"]["maxrss_mb"],
        "run_peak_rss_mb": mem["after_run"]["hwm_mb"] if peak_reset else None,
        "machine": machine(),
    }
    log({k: doc[k] for k in ("mode", "duration_s", "compile_s", "run_s_median", "peak_rss_mb")})
    emit(doc)


if __name__ == "__main__":
    main()
