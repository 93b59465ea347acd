"""Per-trajectory cost of a vmapped batch by what is batched: slip keys only (the rig
unbatched) or stacked rigs (every parameter batched, as a dataset chunk is).

    python benchmarks/batch_axis.py [--duration 0.03] [--batch 8]

Prints one JSON document: CPU microseconds per trajectory-step for batch 1 and the
batch, over keys and over rigs (UNSW paper case).
"""

import argparse
import json
import time

import jaxgear as jg

jg.use_recommended_xla_flags()

import equinox as eqx  # noqa: E402
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=0.03)
    ap.add_argument("--batch", type=int, default=8)
    a = ap.parse_args()
    rig = jg.with_fault(jg.rig("unsw"), "out_a", jg.fault("ball", 5e-4))
    plan, dt = jg.make_plan(a.duration, 48000.0, channels=(rig.sensor,))
    k0 = rig.blocks["out_a"].res_k
    out = {"benchmark": "batch_axis", "steps": plan.n_steps, "results": []}
    for b in sorted({1, a.batch}):
        keys = jax.random.split(jax.random.key(0), b)
        path = lambda r: r.blocks["out_a"].res_k  # noqa: E731
        rigs = jg.stack_rigs([eqx.tree_at(path, rig, k0 * (1 + 0.01 * i)) for i in range(b)])
        over_keys = jax.vmap(lambda k: jg.trajectory(rig, k, dt, plan)[0])
        over_rigs = jax.vmap(lambda r, k: jg.trajectory(r, k, dt, plan)[0])
        cases = {"keys": (jax.jit(over_keys), (keys,)), "rigs": (jax.jit(over_rigs), (rigs, keys))}
        for name, (f, args) in cases.items():
            c = f.lower(*args).compile()
            jax.block_until_ready(c(*args))
            cpus = []
            for _ in range(3):
                c0 = time.process_time()
                jax.block_until_ready(c(*args))
                cpus.append(time.process_time() - c0)
            us = sorted(cpus)[1] / b / plan.n_steps * 1e6
            row = {"batch": b, "over": name, "cpu_us_per_trajectory_step": round(us, 3)}
            out["results"].append(row)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
