"""Where the forward time goes: the vector field's parts, the step, the loop options.

All on the UNSW paper case (0.5 mm ball notch on ``out_a``), float64, with jaxgear's
XLA loop setting (`jaxgear.use_recommended_xla_flags`, called before JAX starts), and
only public names (`jaxgear.build_model`, `jaxgear.Model`, ...).

- ``vector_field``: CPU microseconds per evaluation of each part of `Model`'s field,
  measured as ``--evals`` evaluations inside one compiled ``lax.fori_loop`` (so Python
  and dispatch are out), with an empty loop of the same shape as the floor. Parts:
  the linear products ``f_static - K q - C v - G^T g``; the stacked bearing contacts
  without faults (``contact_forces(..., faults=False)`` of the model with its meshes
  removed); the same with the fault slots (their difference is the fault loss); the
  mesh (all contacts without faults minus the bearings alone); every contact force;
  the whole ``Model.accel``; the healthy rig's ``Model.accel`` (no fault). Beside
  each, the HLO of one evaluation compiled alone (``jax.jit(...).lower(...).compile()
  .as_text()``): instructions, fusions and kernels (top-level operations that are
  neither parameters, constants nor tuple plumbing) -- "kernels per evaluation".
- ``step``: CPU microseconds per RK4 step of ``jax.jit(jaxgear.trajectory)`` (the whole
  run: equilibrium, integration, filter, decimation), and of the same RK4 in diffrax
  written here from public pieces, with the loop options the issue asks about:
  ``ConstantStepSize`` against ``StepTo``, ``SaveAt(steps=True, fn=sensor)`` against
  saving the state (the sensor computed afterwards), and a plain ``lax.scan`` of the
  same RK4 with ``unroll`` 1 and 2 (no diffrax). Every variant's sensor series is
  compared with the first's (max |difference| / peak).
- ``batch``: one ``Model.accel`` per trajectory under ``jax.vmap`` (batch 1, 8, 64),
  and ``batch_parts``: the parts alone, per trajectory, at the same batches.
- ``numpy``: one evaluation of the NumPy reference's field.

Times are CPU time of this process (``time.process_time``), median of ``--repeats``;
wall time beside. On a shared machine CPU time is the better estimate.

    python benchmarks/perf_profile.py [--evals 20000] [--steps 50000] [--repeats 5]
"""

from __future__ import annotations

import jaxgear as jg

jg.use_recommended_xla_flags()  # before JAX's first computation

import argparse
import dataclasses
import re
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
from perf_common import FS, emit, log, machine, paper_rig

from jaxgear.testing import reference_equilibrium, reference_model  # the NumPy oracle

#: top-level HLO operations that launch no kernel
_PLUMBING = {"parameter", "constant", "tuple", "get-tuple-element", "bitcast"}


def hlo_counts(text: str) -> dict:
    """Instruction, fusion and kernel counts of a compiled HLO module's text.

    ``kernels``: operations of the ENTRY computation that do work (fusions, dots,
    gathers, custom calls, loops, ...), i.e. what XLA:CPU runs one after another."""
    entry, ops = False, []
    for line in text.splitlines():
        if line.startswith("ENTRY"):
            entry = True
            continue
        if entry:
            if line.startswith("}"):
                break
            m = re.search(r"=\s*(?:\([^=]*?\)|\S+)\s+([a-z][\w-]*)\(", line)
            if m:
                ops.append(m.group(1))
    return {
        "hlo_instructions": len(re.findall(r"^\s*(?:ROOT\s+)?%?\S+ = ", text, re.M)),
        "fusions": sum(op == "fusion" for op in ops),
        "kernels": sum(op not in _PLUMBING for op in ops),
        "entry_ops": dict(sorted({op: ops.count(op) for op in set(ops)}.items())),
    }


def _timed(compiled, *args, repeats: int):
    walls, cpus, out = [], [], None
    out = jax.block_until_ready(compiled(*args))  # warm-up (first-call allocations)
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = jax.block_until_ready(compiled(*args))
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return out, statistics.median(walls), statistics.median(cpus)


def loop_cost(fn, model, q0, n: int, repeats: int, batch: int | None = None) -> dict:
    """CPU us per call of fn(model, t, q, v) -> array inside one compiled fori_loop."""
    params, static = eqx.partition(model, eqx.is_array)

    def loop(params, q0):
        m = eqx.combine(params, static)

        def body(i, carry):
            q, v = carry
            out = fn(m, i.astype(q.dtype) * 1e-7, q, v)
            return q + 1e-30 * jnp.sum(out), v  # a data dependence keeps every call

        return jax.lax.fori_loop(0, n, body, (q0, jnp.zeros_like(q0)))[0]

    args = (params, q0)
    if batch is not None:
        loop = jax.vmap(loop, in_axes=(None, 0))
        args = (params, jnp.broadcast_to(q0, (batch,) + q0.shape))
    t0 = time.perf_counter()
    compiled = jax.jit(loop).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    _, wall, cpu = _timed(compiled, *args, repeats=repeats)
    per = 1e6 / n / (batch or 1)
    out = {
        "us_per_eval": round(cpu * per, 4),
        "wall_us_per_eval": round(wall * per, 4),
        "compile_s": round(compile_s, 2),
    }
    # one evaluation compiled alone: its kernels, and XLA's flop and byte estimate
    one = jax.jit(lambda p, q: fn(eqx.combine(p, static), 0.0123, q, 0.1 * q))
    qs = q0
    if batch is not None:
        one = jax.jit(
            jax.vmap(lambda p, q: fn(eqx.combine(p, static), 0.0123, q, 0.1 * q), in_axes=(None, 0))
        )
        qs = args[1]
    c1 = one.lower(params, qs).compile()
    if batch is None:
        out |= hlo_counts(c1.as_text())
    try:
        cost = c1.cost_analysis()
        cost = cost[0] if isinstance(cost, list) else cost
        per_traj = 1.0 / (batch or 1)
        out["flops_per_eval"] = round(float(cost.get("flops", float("nan"))) * per_traj, 1)
        out["bytes_accessed_per_eval"] = round(
            float(cost.get("bytes accessed", float("nan"))) * per_traj, 1
        )
        out["gflop_per_cpu_s"] = round(out["flops_per_eval"] / out["us_per_eval"] / 1e3, 3)
    except Exception as e:  # noqa: BLE001 - cost analysis is best effort
        out["cost_analysis"] = f"unavailable: {e}"
    return out


def stepped(tau, y, args):
    """`jaxgear.vector_field` in step units (time = integer step count * dt)."""
    model, dt = args
    v, a = jg.vector_field(tau * dt, y, model)
    return dt * v, dt * a


def loop_variants(n: int, sel: int) -> dict:
    """name -> f(model, q0, dt) -> sensor acceleration after each of n steps."""

    def diffrax_run(controller: str, save: str):
        def f(model, q0, dt):
            y0 = (q0, jnp.zeros_like(q0))
            if controller == "ConstantStepSize":
                kw = {"stepsize_controller": diffrax.ConstantStepSize(), "dt0": 1.0}
            else:
                ts = jnp.arange(n + 1, dtype=q0.dtype)
                kw = {"stepsize_controller": diffrax.StepTo(ts=ts), "dt0": None}

            def sensor(tau, y, args):  # as trajectory saves it (Model.accel_of)
                return args[0].accel_of(tau * args[1], y[0], y[1], sel)

            saveat = (
                diffrax.SaveAt(steps=True, fn=sensor)
                if save == "fn"
                else diffrax.SaveAt(steps=True)
            )
            sol = diffrax.diffeqsolve(
                diffrax.ODETerm(stepped),
                jg.RK4(),
                t0=0.0,
                t1=float(n),
                y0=y0,
                args=(model, dt),
                saveat=saveat,
                max_steps=n,
                throw=False,
                **kw,
            )
            if save == "fn":
                return sol.ys
            qs, vs = sol.ys
            return jax.vmap(lambda t, q, v: model.accel_of(t * dt, q, v, sel))(sol.ts, qs, vs)

        return f

    def scan_run(unroll: int):
        def f(model, q0, dt):
            def body(y, i):
                t0 = i.astype(q0.dtype)
                k1 = stepped(t0, y, (model, dt))

                def ax(c, k):
                    return jax.tree.map(lambda yi, ki: yi + c * ki, y, k)

                k2 = stepped(t0 + 0.5, ax(0.5, k1), (model, dt))
                k3 = stepped(t0 + 0.5, ax(0.5, k2), (model, dt))
                k4 = stepped(t0 + 1.0, ax(1.0, k3), (model, dt))
                y1 = jax.tree.map(
                    lambda y, a, b, c, d: y + (a + 2.0 * (b + c) + d) / 6.0, y, k1, k2, k3, k4
                )
                return y1, model.accel_of((t0 + 1.0) * dt, y1[0], y1[1], sel)

            y0 = (q0, jnp.zeros_like(q0))
            return jax.lax.scan(body, y0, jnp.arange(n), unroll=unroll)[1]

        return f

    return {
        "diffrax ConstantStepSize, SaveAt(steps=True, fn=sensor) (jaxgear's)": diffrax_run(
            "ConstantStepSize", "fn"
        ),
        "diffrax StepTo, SaveAt(steps=True, fn=sensor)": diffrax_run("StepTo", "fn"),
        "diffrax ConstantStepSize, SaveAt(steps=True) state, sensor afterwards": diffrax_run(
            "ConstantStepSize", "state"
        ),
        "plain lax.scan RK4, unroll=1 (no diffrax)": scan_run(1),
        "plain lax.scan RK4, unroll=2 (no diffrax)": scan_run(2),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--evals", type=int, default=20000, help="evaluations per field timing")
    ap.add_argument("--steps", type=int, default=50000, help="RK4 steps per step timing")
    ap.add_argument("--batches", default="1,8,64")
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    rig = paper_rig()
    slips = jg.draw_slips(rig, jax.random.key(0))
    model = jg.build_model(rig, slips)
    healthy = jg.build_model(jg.rig("unsw"), slips)
    nb = model.n_blocks  # the bearings alone: no mesh rows in G
    bearings_only = dataclasses.replace(
        model, meshes=(), incidence=model.incidence[: 2 * nb]
    )
    q_eq, ok = jg.equilibrium(model)
    assert bool(ok), "equilibrium failed"
    q0 = q_eq + 1e-8 * jnp.sin(jnp.arange(q_eq.shape[0]))  # off equilibrium, as in a run
    g0 = model.contact_forces(0.0123, q0, 0.1 * q0)
    doc = {"benchmark": "profile", "rig": "unsw", "case": "ball 0.5 mm on out_a"}
    doc |= {"evals": a.evals, "steps": a.steps, "repeats": a.repeats, "machine": machine()}
    doc["xla_flags_active"] = jg.xla_flags_active()
    doc["model"] = {
        "dofs": int(model.n),
        "bearing_blocks": int(model.n_blocks),
        "ball_slots": int(model.bearings.cos_base.shape[1]),
        "fault_slots": len(model.bearings.fault_block),
        "contact_forces": int(g0.shape[0]),
    }

    parts = {
        "empty loop (floor)": (model, lambda m, t, q, v: q),
        "linear products f_static - K q - C v - G^T g": (
            model,
            lambda m, t, q, v: m.f_static + m.neg_k @ q + m.neg_c @ v - (g0 + t) @ m.incidence,
        ),
        "bearing contacts, no faults": (
            bearings_only,
            lambda m, t, q, v: m.contact_forces(t, q, v, faults=False),
        ),
        "bearing contacts with the fault slots": (
            bearings_only,
            lambda m, t, q, v: m.contact_forces(t, q, v),
        ),
        "every contact, no faults (bearings + mesh)": (
            model,
            lambda m, t, q, v: m.contact_forces(t, q, v, faults=False),
        ),
        "every contact force (Model.contact_forces)": (
            model,
            lambda m, t, q, v: m.contact_forces(t, q, v),
        ),
        "Model.accel (whole field)": (model, lambda m, t, q, v: m.accel(t, q, v)),
        "Model.accel, healthy rig": (healthy, lambda m, t, q, v: m.accel(t, q, v)),
    }
    doc["vector_field"] = {}
    for name, (m, fn) in parts.items():
        doc["vector_field"][name] = loop_cost(fn, m, q0, a.evals, a.repeats)
        log(name, doc["vector_field"][name])
    vf = doc["vector_field"]

    def us(k):
        return vf[k]["us_per_eval"]

    floor = us("empty loop (floor)")
    doc["derived_us_per_eval"] = {
        "linear products": round(us("linear products f_static - K q - C v - G^T g") - floor, 4),
        "bearing contacts, no faults": round(us("bearing contacts, no faults") - floor, 4),
        "fault loss": round(
            us("bearing contacts with the fault slots") - us("bearing contacts, no faults"), 4
        ),
        "mesh": round(
            us("every contact, no faults (bearings + mesh)") - us("bearing contacts, no faults"), 4
        ),
        "Model.accel": round(us("Model.accel (whole field)") - floor, 4),
        "how": "each part's loop minus the empty loop (or minus the part it adds to)",
    }
    log("derived", doc["derived_us_per_eval"])

    # --- one RK4 step: jaxgear.trajectory, then the loop variants on the same model ---
    names = [d.name for d in jg.dof_table(rig)]
    sensor = np.array([names.index(rig.sensor)])
    settle = 1e-3  # about `steps` steps in all (settling, record, filter padding)
    plan, dt = jg.make_plan(
        max(a.steps * jg.DEFAULT_DT - settle, 1e-3), FS, settle=settle, channels=(rig.sensor,)
    )
    traj = jax.jit(lambda r, k: jg.trajectory(r, k, jnp.asarray(dt), plan))
    t0 = time.perf_counter()
    compiled = traj.lower(rig, jax.random.key(0)).compile()
    compile_traj = time.perf_counter() - t0
    (acc, tok), wall, cpu = _timed(compiled, rig, jax.random.key(0), repeats=a.repeats)
    doc["step"] = {
        "trajectory": {
            "program": "jax.jit(jaxgear.trajectory) (equilibrium, RK4 loop, FIR, decimation)",
            "steps": plan.n_steps,
            "ok": bool(tok),
            "compile_s": round(compile_traj, 2),
            "us_per_step": round(cpu / plan.n_steps * 1e6, 4),
            "wall_us_per_step": round(wall / plan.n_steps * 1e6, 4),
        }
    }
    log("trajectory", doc["step"]["trajectory"])
    params, static = eqx.partition(model, eqx.is_array)
    dtj = jnp.asarray(dt)
    ref = None
    doc["step"]["variants"] = {}
    for name, f in loop_variants(a.steps, sensor).items():
        fn = jax.jit(lambda p, q, d, f=f: f(eqx.combine(p, static), q, d))
        t0 = time.perf_counter()
        compiled = fn.lower(params, q_eq, dtj).compile()
        c_s = time.perf_counter() - t0
        out, wall, cpu = _timed(compiled, params, q_eq, dtj, repeats=a.repeats)
        out = np.asarray(out)
        ref = out if ref is None else ref
        row = {
            "us_per_step": round(cpu / a.steps * 1e6, 4),
            "wall_us_per_step": round(wall / a.steps * 1e6, 4),
            "compile_s": round(c_s, 2),
            "max_diff_rel_peak": float(np.max(np.abs(out - ref)) / np.max(np.abs(ref))),
        }
        doc["step"]["variants"][name] = row
        log(name, row)
    var = doc["step"]["variants"]
    equal = {k: v for k, v in var.items() if v["max_diff_rel_peak"] <= 1e-10}
    best = min(equal, key=lambda k: var[k]["us_per_step"])
    doc["step"]["fastest_at_equal_results"] = best
    doc["step"]["evals_per_step"] = 4

    doc["batch"] = {}
    for b in [int(x) for x in a.batches.split(",")]:
        doc["batch"][str(b)] = loop_cost(
            parts["Model.accel (whole field)"][1],
            model,
            q0,
            max(a.evals // 4, 100),
            a.repeats,
            batch=b,
        )
        log("batch", b, doc["batch"][str(b)])

    # which part loses under vmap: each part per trajectory at the same batches
    doc["batch_parts"] = {}
    for name in (
        "linear products f_static - K q - C v - G^T g",
        "bearing contacts, no faults",
        "bearing contacts with the fault slots",
        "every contact force (Model.contact_forces)",
    ):
        m, fn = parts[name]
        doc["batch_parts"][name] = {
            str(b): loop_cost(fn, m, q0, max(a.evals // 4, 100), a.repeats, batch=b)["us_per_eval"]
            for b in [int(x) for x in a.batches.split(",")]
        }
        log("batch part", name, doc["batch_parts"][name])

    ref_model = reference_model(rig, slips)
    y = np.concatenate([reference_equilibrium(ref_model), np.zeros(ref_model.n)])
    ref_model.rhs(0.1, y)
    c0 = time.process_time()
    for i in range(2000):
        ref_model.rhs(1e-6 * i, y)
    doc["numpy"] = {"us_per_eval": round((time.process_time() - c0) / 2000 * 1e6, 2)}
    doc["machine_after"] = machine()["loadavg_1_5_15"]
    emit(doc)


if __name__ == "__main__":
    main()
