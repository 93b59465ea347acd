"""Where the forward time goes: the vector field's parts, the integrator, batching.

All on the UNSW paper case, float64, ``--evals`` evaluations inside one compiled
``lax.scan`` (so Python and dispatch are out of the measurement):

- ``vector_field``: cost of one evaluation of each part (linear M/K/C, the four
  bearings, the gear mesh, the whole field), with the number of HLO instructions and
  fusions XLA compiles it to (each fusion is one kernel launch on the CPU);
- ``step``: cost of one RK4 step as jaxgear runs it (diffrax loop with the custom
  RK4 solver) against the same four evaluations in a plain ``lax.scan``;
- ``batch``: cost of one evaluation of the whole field per trajectory under
  ``jax.vmap`` at several batch sizes;
- ``numpy``: one evaluation of the NumPy reference (``jaxgear._reference``).

Costs are CPU time of this process (best of 3), which other jobs on a shared machine
disturb far less than wall time; ``wall_us_per_eval`` is given beside it.

    python benchmarks/perf_profile.py [--evals 10000]
"""

from __future__ import annotations

import argparse
import re
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np
from perf_common import FS, compile_timed, emit, log, machine, paper_rig, run_timed

from jaxgear._contact import ball_angles, bearing_force
from jaxgear._faults import contact_loss
from jaxgear._kinematics import cage_ratio, spin_ratio
from jaxgear._reference import reference_equilibrium, reference_model
from jaxgear._rig import assemble, bearing_forces, dof_index, mesh_forces
from jaxgear._simulate import (
    DEFAULT_DT,
    draw_slips,
    make_plan,
    static_equilibrium,
    trajectory,
    vector_field,
)
from jaxgear._slip import slip_angles


def hlo_counts(compiled) -> dict:
    text = compiled.as_text()
    return {
        "hlo_instructions": len(re.findall(r"^\s*\S+ = ", text, re.M)),
        "fusions": len(re.findall(r"^\s*\S+ = \S+ fusion\(", text, re.M)),
    }


def scan_cost(fn, q0, n: int, batch: int | None = None) -> dict:
    """Median cost of one call of fn(t, q, v) -> accel inside a compiled scan [us]."""

    def loop(q0):
        def body(carry, i):
            q, v = carry
            a = fn(i * 1e-7, q, v)
            return (q + 1e-15 * a, v), None  # a data dependence keeps every call

        return jax.lax.scan(body, (q0, jnp.zeros_like(q0)), jnp.arange(n, dtype=float))[0][0]

    if batch is not None:
        loop = jax.vmap(loop)
        q0 = jnp.broadcast_to(q0, (batch,) + q0.shape)
    compiled, compile_s, _ = compile_timed(jax.jit(loop), q0)
    _, (walls, cpus) = run_timed(compiled, q0, repeats=3)
    per = 1e6 / n / (batch or 1)
    return {
        "us_per_eval": round(min(cpus) * per, 3),  # CPU time: robust to other jobs
        "wall_us_per_eval": round(min(walls) * per, 3),
        "compile_s": round(compile_s, 2),
    } | (hlo_counts(compiled) if batch is None else {})


def vmapped_bearings(rig, slips, index):
    """Bearing forces with the blocks stacked and vmapped (needs identical ball counts).

    A sketch of a library change, built from the library's own contact, slip and fault
    functions; it must give the same forces as ``bearing_forces``.
    """
    names = list(rig.blocks)
    blocks = jax.tree.map(lambda *x: jnp.stack(x), *rig.blocks.values())
    slip = jax.tree.map(lambda *x: jnp.stack(x), *(slips[n] for n in names))
    idx = {
        p: jnp.array([index[f"{n}.{p}"] for n in names])
        for p in ("shaft_x", "shaft_y", "ped_x", "ped_y")
    }
    w0 = 2.0 * jnp.pi * rig.operating.shaft_hz
    cage0 = rig.operating.cage_angle0

    def one(b, sl, t, dx, dy):
        g = b.geometry
        ws = w0 * b.speed_ratio
        cage = cage_ratio(g) * ws * t + cage0
        phi, c, s = ball_angles(g, cage, slip_angles(sl, b.slip_fraction, cage))
        loss = contact_loss(b.fault, g, phi, ws * t, spin_ratio(g) * ws * t)
        return bearing_force(g, dx, dy, c, s, loss, b.sharpness)

    def forces(t, q, v):
        dx = q[idx["shaft_x"]] - q[idx["ped_x"]]
        dy = q[idx["shaft_y"]] - q[idx["ped_y"]]
        fx, fy = jax.vmap(one, in_axes=(0, 0, None, 0, 0))(blocks, slip, t, dx, dy)
        f = jnp.zeros_like(q).at[idx["ped_x"]].add(fx).at[idx["ped_y"]].add(fy)
        return f.at[idx["shaft_x"]].add(-fx).at[idx["shaft_y"]].add(-fy)

    return forces


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--evals", type=int, default=10000)
    ap.add_argument("--batches", default="1,8,64")
    a = ap.parse_args()
    rig = paper_rig()
    lin, index = assemble(rig), dof_index(rig)
    slips = draw_slips(rig, jax.random.key(0))
    q0, _ = static_equilibrium(rig, slips, lin)
    args = (rig, slips, lin, index)
    parts = {
        "linear": lambda t, q, v: lin.f_static - lin.k @ q - lin.c @ v,
        "bearings_all_4": lambda t, q, v: bearing_forces(rig, t, q, slips, index),
        "mesh": lambda t, q, v: mesh_forces(rig, t, q, v, index),
        "whole_field": lambda t, q, v: vector_field(t, (q, v), args)[1],
    }
    # what-if: the four identical bearings as one vmapped computation (library change)
    parts["bearings_vmapped_what_if"] = vmapped_bearings(rig, slips, index)
    q_test = q0 + 1e-7 * jnp.sin(jnp.arange(q0.shape[0]))
    agree = jnp.allclose(
        parts["bearings_vmapped_what_if"](0.0123, q_test, None),
        parts["bearings_all_4"](0.0123, q_test, None),
        rtol=1e-12,
        atol=1e-9,
    )
    doc = {"benchmark": "profile", "rig": "unsw", "evals": a.evals, "machine": machine()}
    doc["vmapped_bearings_agree"] = bool(agree)
    doc["vector_field"] = {}
    for name, fn in parts.items():
        doc["vector_field"][name] = scan_cost(fn, q0, a.evals)
        log(name, doc["vector_field"][name])

    # one RK4 step: diffrax (as jaxgear runs it) against a plain scan of 4 evaluations
    h = 2e-6

    def rk4_scan(q0):
        def body(y, i):
            t = i * h
            k1 = vector_field(t, y, args)

            def ax(c, k):
                return jax.tree.map(lambda yi, ki: yi + c * ki, y, k)

            k2 = vector_field(t + h / 2, ax(h / 2, k1), args)
            k3 = vector_field(t + h / 2, ax(h / 2, k2), args)
            k4 = vector_field(t + h, ax(h, k3), args)
            y1 = jax.tree.map(
                lambda y, p, q, r, s: y + h / 6 * (p + 2 * (q + r) + s), y, k1, k2, k3, k4
            )
            return y1, y1[1][index[rig.sensor]]

        return jax.lax.scan(body, (q0, jnp.zeros_like(q0)), jnp.arange(a.evals, dtype=float))[1]

    compiled, c_s, _ = compile_timed(jax.jit(rk4_scan), q0)
    _, (_, cpus) = run_timed(compiled, q0, repeats=3)
    scan_us = min(cpus) / a.evals * 1e6
    # a record of about `evals` steps (plus the filter's padding; settle=0 would make
    # trajectory slice its record from index -1, so a short settling time is kept)
    plan, dt = make_plan(a.evals * DEFAULT_DT, FS, settle=1e-3, channels=(rig.sensor,))
    traj = jax.jit(lambda r: trajectory(r, jax.random.key(0), jnp.asarray(dt), plan)[0])
    compiled, c_d, _ = compile_timed(traj, rig)
    _, (_, cpus) = run_timed(compiled, rig, repeats=3)
    doc["step"] = {
        "timing": "CPU time per step, best of 3",
        "diffrax_us_per_step": round(min(cpus) / plan.n_steps * 1e6, 3),
        "plain_scan_us_per_step": round(scan_us, 3),
        "steps_diffrax": plan.n_steps,
        "compile_s": {"diffrax": round(c_d, 2), "plain_scan": round(c_s, 2)},
    }
    log("step", doc["step"])
    doc["batch"] = {}
    for b in [int(x) for x in a.batches.split(",")]:
        doc["batch"][b] = scan_cost(parts["whole_field"], q0, a.evals // 4, batch=b)
        log("batch", b, doc["batch"][b])
    model = reference_model(rig, slips)
    y = np.concatenate([reference_equilibrium(model), np.zeros(model.n)])
    model.rhs(0.1, y)
    t0 = time.process_time()
    for i in range(2000):
        model.rhs(1e-6 * i, y)
    doc["numpy"] = {"us_per_eval": round((time.process_time() - t0) / 2000 * 1e6, 2)}
    doc["machine_after"] = machine()["loadavg_1_5_15"]
    emit(doc)


if __name__ == "__main__":
    main()
