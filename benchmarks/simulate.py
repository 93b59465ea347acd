"""Forward-simulation speed: compile time, run time and simulated seconds per wall
second, for one trajectory and vmapped batches. Prints JSON (medians of --repeats).

    python benchmarks/simulate.py [--rig unsw] [--duration 1.0] [--batches 1,8,64]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import jaxgear as jg  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rig", default="unsw")
    ap.add_argument("--fault", default="ball")
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--fs", type=float, default=48000.0)
    ap.add_argument("--batches", default="1,8,64")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    base = jg.rig(a.rig)
    block = base.sensor.split(".")[0]
    rig = jg.with_fault(base, block, jg.fault(a.fault, jg.DEFAULT_FAULT_WIDTH.get(a.fault, 0.0)))
    plan, dt = jg.make_plan(a.duration, a.fs, channels=(rig.sensor,))
    dt = jnp.asarray(dt)
    out = {
        "rig": a.rig,
        "fault": a.fault,
        "duration_s": a.duration,
        "fs": a.fs,
        "dt": float(dt),
        "steps": plan.n_steps,
        "devices": [str(d) for d in jax.devices()],
        "results": [],
    }
    single = jax.jit(lambda r, k: jg.trajectory(r, k, dt, plan)[0])
    batched = jax.jit(
        jax.vmap(
            lambda w, k: jg.trajectory(
                eqx.tree_at(lambda r: r.blocks[block].fault.width, rig, jnp.atleast_1d(w)),
                k,
                dt,
                plan,
            )[0]
        )
    )
    for b in [int(x) for x in a.batches.split(",")]:
        keys = jax.random.split(jax.random.key(0), b)
        widths = jnp.linspace(0.1e-3, 0.5e-3, b)
        if b == 1:
            fn, args = single, (rig, keys[0])
        else:
            fn, args = batched, (widths, keys)
        t0 = time.perf_counter()
        compiled = fn.lower(*args).compile()
        compile_s = time.perf_counter() - t0
        times = []
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(compiled(*args))
            times.append(time.perf_counter() - t0)
        run_s = statistics.median(times)
        out["results"].append(
            {
                "batch": b,
                "compile_s": round(compile_s, 2),
                "run_s_median": round(run_s, 3),
                "run_s_all": [round(t, 3) for t in times],
                "per_trajectory_s": round(run_s / b, 3),
                "simulated_s_per_wall_s": round(a.duration * b / run_s, 4),
            }
        )
        print(json.dumps(out["results"][-1]), flush=True)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
