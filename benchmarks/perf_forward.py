"""Forward throughput of the 34-DOF UNSW model at the default step (float64).

One trajectory (``jax.jit(trajectory)``) of ``--duration`` seconds, then, at
``--batch-duration`` seconds, one trajectory again and ``jax.vmap`` of `jaxgear.trajectory`
over slip keys (batch 1, 8, 64), with jaxgear's XLA loop setting. CPU time is
``time.process_time`` of the process (all threads).
Compile time is measured apart (lower + compile, no run); run times are medians.

    python benchmarks/perf_forward.py [--duration 1.0] [--batch-duration 0.25]
                                      [--batches 1,8,64] [--gpu]

``--gpu`` adds batches 256 and 1024. Prints one JSON document.
"""

from __future__ import annotations

import argparse

import jaxgear as jg

jg.use_recommended_xla_flags()  # before JAX's first computation

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
from perf_common import (
    FS,
    compile_timed,
    emit,
    log,
    machine,
    paper_rig,
    run_timed,
    summary,
)

from jaxgear import make_plan, trajectory


def case(rig, duration: float, batch: int | None, repeats: int) -> dict:
    """Time one program: batch None is the plain jitted trajectory."""
    plan, dt = make_plan(duration, FS, channels=(rig.sensor,))
    dt = jnp.asarray(dt)
    if batch is None:
        fn = jax.jit(lambda r, k: trajectory(r, k, dt, plan)[0])
        args = (rig, jax.random.key(0))
    else:  # a vmap of trajectory over slip keys

        def member(r, key):
            return trajectory(r, key, dt, plan)[0]

        fn = jax.jit(jax.vmap(member, in_axes=(None, 0)))
        args = (rig, jax.random.split(jax.random.key(0), batch))
    compiled, compile_s, compile_cpu = compile_timed(fn, *args)
    _, times = run_timed(compiled, *args, repeats=repeats)
    n = 1 if batch is None else batch
    s = summary(times)
    run_s, cpu_s = s["run_s_median"], s["cpu_s_median"]
    integrated = plan.n_steps * float(dt)
    out = {
        "program": "single" if batch is None else "vmap",
        "batch": n,
        "duration_s": duration,
        "integrated_s": round(integrated, 6),
        "steps": plan.n_steps,
        "compile_s": round(compile_s, 2),
        "compile_cpu_s": round(compile_cpu, 2),
        **s,
        "per_trajectory_s": round(run_s / n, 4),
        "simulated_s_per_wall_s": round(duration * n / run_s, 5),
        "wall_s_per_integrated_s": round(run_s / n / integrated, 4),
        "cpu_s_per_integrated_s": round(cpu_s / n / integrated, 4),
        "us_per_step_per_trajectory": round(run_s / n / plan.n_steps * 1e6, 3),
        "cpu_us_per_step_per_trajectory": round(cpu_s / n / plan.n_steps * 1e6, 3),
    }
    log(out)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=1.0, help="single-trajectory record [s]")
    ap.add_argument("--batch-duration", type=float, default=0.25, help="record of batch runs [s]")
    ap.add_argument("--batches", default="1,8,64")
    ap.add_argument("--gpu", action="store_true", help="add batches 256 and 1024")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--repeats-long", type=int, default=2, help="for the 1 s run and batch >= 64")
    a = ap.parse_args()
    rig = paper_rig()
    batches = [int(b) for b in a.batches.split(",")] + ([256, 1024] if a.gpu else [])
    doc = {"benchmark": "forward", "rig": "unsw", "fault": "ball 0.5 mm on out_a"}
    doc["machine"] = machine()
    plan, dt = make_plan(a.duration, FS, channels=(rig.sensor,))
    doc["dt"] = dt
    doc["results"] = [case(rig, a.duration, None, a.repeats_long)]
    doc["results"].append(case(rig, a.batch_duration, None, a.repeats))
    for b in batches:
        doc["results"].append(
            case(rig, a.batch_duration, b, a.repeats if b < 64 else max(1, a.repeats_long - 1))
        )
    doc["machine_after"] = machine()["loadavg_1_5_15"]
    emit(doc)


if __name__ == "__main__":
    main()
