"""Step-size convergence study for the default integration step and solver.

``--rig cwru`` (the original study): for each faulty CWRU case, simulate with steps
dt, dt/2, ... (same slip seed) and report, for each halving, the largest change of
the smoothed 0..fs/2 PSD [dB] and whether the strongest envelope line moved.

``--rig unsw`` (any rig with ``--truth``): for the healthy, outer-, inner-race and ball
fault cases on the sensor's bearing block, simulate with each step and compare with a
truth at a quarter of the finest step (same slip seed): the largest |PSD error| [dB]
of the Welch PSD (nperseg 1024) over 0.5-20 kHz, the error of every fault-line level
of the squared envelope spectrum (band around the sensor's bearing resonance, dB
above the local median), and the CPU time of the compiled run. It then names the
largest step that keeps every case within the criteria (PSD <= 0.1 dB, every line <=
0.5 dB) with a margin, and measures adaptive diffrax solvers (Tsit5, Dopri8 with a
PID controller, dense output onto the fine sample grid, the same anti-alias FIR and
decimation as jaxgear) against the same truth, with their vector-field evaluations
and CPU time. Prints JSON (``--out`` also writes it).

    python benchmarks/convergence.py [--rig cwru] [--duration 0.25] [--fs 48000]
    python benchmarks/convergence.py --rig unsw --duration 0.5 --out docs/convergence_unsw.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import jaxgear as jg

jg.use_recommended_xla_flags()

import diffrax  # noqa: E402
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxgear import make_plan, squared_envelope_spectrum, welch_psd  # noqa: E402

run = jax.jit(jg.trajectory, static_argnums=3)


def resonance_hz(block):
    """Natural frequency of a block's sprung mass on a rigid pedestal [Hz]."""
    return float(np.sqrt(block.res_k / block.res_mass) / (2 * np.pi))


def dof_index(rig):
    return {d.name: i for i, d in enumerate(jg.dof_table(rig))}


#: Acceptance criteria of the default step (issue 12, item 4).
PSD_TOL_DB = 0.1
LINE_TOL_DB = 0.5
#: The chosen step must meet the criteria with this factor to spare.
MARGIN = 2.0
PSD_BAND_HZ = (500.0, 20000.0)
NPERSEG = 1024


def smoothed_db(x, fs):
    f, p = welch_psd(x, fs, nperseg=2048)
    db = 10 * np.log10(np.asarray(p) + 1e-300)
    kernel = np.ones(5) / 5
    return f, np.convolve(db, kernel, mode="same")


def halving_study(a):
    """The original CWRU study: PSD change when the step is halved."""
    dts = [float(v) for v in a.dts.split(",")]
    base = jg.rig(a.rig)
    sensor_block = base.sensor.split(".")[0]
    out = {"rig": a.rig, "duration_s": a.duration, "fs": a.fs, "cases": {}}
    for kind in ("outer", "inner", "ball"):
        r = jg.with_fault(base, sensor_block, jg.fault(kind, jg.DEFAULT_FAULT_WIDTH[kind]))
        runs = []
        for dt in dts:
            plan, dt_used = make_plan(a.duration, a.fs, dt=dt, channels=(r.sensor,))
            acc, ok = run(r, jax.random.key(0), jnp.asarray(dt_used), plan)
            x = np.asarray(acc[:, 0])
            f, db = smoothed_db(x, a.fs)
            fe, ses = squared_envelope_spectrum(x, a.fs, (1.0, a.fs / 2))
            lo = np.searchsorted(fe, 20.0)
            peak = float(fe[lo + int(np.argmax(np.asarray(ses)[lo : np.searchsorted(fe, 500.0)]))])
            runs.append({"dt": dt_used, "ok": bool(ok), "db": db, "peak_hz": peak})
        rows = []
        for coarse, fine in zip(runs, runs[1:]):
            mask = fine["db"] > fine["db"].max() - 80  # ignore the numerical floor
            rows.append(
                {
                    "dt": coarse["dt"],
                    "dt_half": fine["dt"],
                    "max_psd_change_db": float(np.max(np.abs(coarse["db"] - fine["db"])[mask])),
                    "mean_psd_change_db": float(np.mean(np.abs(coarse["db"] - fine["db"])[mask])),
                    "envelope_peak_hz": [coarse["peak_hz"], fine["peak_hz"]],
                    "ok": coarse["ok"] and fine["ok"],
                }
            )
        out["cases"][kind] = rows
    return out


# --- the truth-based study (UNSW) ----------------------------------------------------


def fault_cases(base, block):
    """Healthy and the three localized faults (default sizes) on ``block``; the outer-race
    slot at the centre of the load zone, where its impacts are strongest."""
    w = jg.DEFAULT_FAULT_WIDTH
    zone = jg.load_zone_angle(base, block)
    return {
        "healthy": jg.fault("none"),
        "outer": jg.fault("outer", w["outer"], angle=zone),
        "inner": jg.fault("inner", w["inner"]),
        "ball": jg.fault("ball", w["ball"]),
    }


def case_lines(freqs, case):
    """SES lines [Hz] judged for a case: the shaft line (FTF for the ball fault) and the
    first three harmonics of the fault's family (ball: 2xBSF and its FTF sidebands)."""
    s, ftf, bpfo, bpfi, bsf = (freqs[k] for k in ("shaft", "ftf", "bpfo", "bpfi", "bsf"))
    if case == "healthy":
        return {"shaft": s, "2xshaft": 2 * s, "bpfo": bpfo, "bpfi": bpfi}
    if case == "outer":
        return {"shaft": s, "bpfo": bpfo, "2xbpfo": 2 * bpfo, "3xbpfo": 3 * bpfo}
    if case == "inner":
        return {
            "shaft": s,
            "bpfi": bpfi,
            "2xbpfi": 2 * bpfi,
            "3xbpfi": 3 * bpfi,
            "bpfi-shaft": bpfi - s,
            "bpfi+shaft": bpfi + s,
        }
    return {
        "ftf": ftf,
        "bsf": bsf,
        "2xbsf": 2 * bsf,
        "4xbsf": 4 * bsf,
        "6xbsf": 6 * bsf,
        "2xbsf-ftf": 2 * bsf - ftf,
        "2xbsf+ftf": 2 * bsf + ftf,
    }


class Analysis:
    """PSD and SES line levels of a record, and their errors against a truth."""

    def __init__(self, fs, ses_band, lines, all_lines):
        self.fs, self.ses_band, self.lines, self.all_lines = fs, ses_band, lines, all_lines

    def __call__(self, x):
        f, p = welch_psd(x, self.fs, nperseg=NPERSEG)
        sel = (f >= PSD_BAND_HZ[0]) & (f <= PSD_BAND_HZ[1])
        db = 10 * np.log10(np.asarray(p)[sel] + 1e-300)
        fe, ses = squared_envelope_spectrum(x, self.fs, self.ses_band)
        ses = np.asarray(ses)
        lv = {k: jg.line_db(fe, ses, v)[0] for k, v in self.lines.items()}
        lv_all = {k: jg.line_db(fe, ses, v)[0] for k, v in self.all_lines.items()}
        return {"db": db, "lines": lv, "all_lines": lv_all}

    @staticmethod
    def errors(res, truth):
        err = np.abs(res["db"] - truth["db"])
        deep = truth["db"] < truth["db"].max() - 80.0  # bins far below the peak
        line = {k: abs(v - truth["lines"][k]) for k, v in res["lines"].items()}
        line_all = {k: abs(v - truth["all_lines"][k]) for k, v in res["all_lines"].items()}
        return {
            "psd_max_err_db": float(err.max()),
            "psd_max_err_db_within_80db": float(err[~deep].max()),
            "psd_mean_err_db": float(err.mean()),
            "line_err_db": {k: round(v, 4) for k, v in line.items()},
            "worst_line_err_db": float(max(line.values())),
            "worst_any_line_err_db": float(max(line_all.values())),
        }


_COMPILED = {}


def compiled(tag, fn, *args):
    """``jax.jit(fn)`` compiled ahead of time for these argument shapes (cached), and the
    CPU seconds the compile took (0 on a cache hit)."""
    spec = jax.tree.map(lambda x: (np.shape(x), str(jnp.result_type(x))), args)
    key = (tag, str(jax.tree.structure(args)), str(spec))
    if key in _COMPILED:
        return _COMPILED[key], 0.0
    t = time.process_time()
    c = jax.jit(fn).lower(*args).compile()
    _COMPILED[key] = c
    return c, time.process_time() - t


#: Timed runs per measurement (the median CPU time is reported); set by --repeat.
REPEAT = [1]


def timed(c, *args):
    cpus = []
    for _ in range(REPEAT[0]):
        t = time.process_time()
        out = jax.block_until_ready(c(*args))
        cpus.append(time.process_time() - t)
    return out, float(np.median(cpus))


def rk4_run(r, plan, dt_used, seed=0):
    fn = lambda rig, key, dt: jg.trajectory(rig, key, dt, plan)  # noqa: E731
    args = (r, jax.random.key(seed), jnp.asarray(dt_used))
    c, t_compile = compiled(("rk4", plan), fn, *args)
    (acc, ok), cpu = timed(c, *args)
    return np.asarray(acc[:, 0]), bool(ok), cpu, t_compile


def state_scales(r, seed=0, span=0.02, dt=1e-6):
    """Per-DOF scales of the vibration (peak-to-peak displacement about equilibrium,
    peak velocity) from a short RK4 run: the adaptive solvers' error is measured in
    these units, so every DOF is held to the same relative accuracy."""
    model = jg.build_model(r, jg.draw_slips(r, jax.random.key(seed)))
    q0, _ = jg.equilibrium(model)
    n = int(round(span / dt))

    def go(model, q0):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(jg.vector_field),
            jg.RK4(),
            0.0,
            n * dt,
            dt,
            (q0, jnp.zeros_like(q0)),
            args=model,
            stepsize_controller=diffrax.ConstantStepSize(),
            saveat=diffrax.SaveAt(steps=True),
            max_steps=n,
        )
        q, v = sol.ys
        half = n // 2  # after the start-up transient
        return jnp.ptp(q[half:], axis=0), jnp.max(jnp.abs(v[half:]), axis=0)

    sq, sv = jax.jit(go)(model, q0)
    sq, sv = np.asarray(sq), np.asarray(sv)
    # floor: a DOF that barely moves is judged at 1e-3 of the largest of its kind
    return np.maximum(sq, 1e-3 * sq.max()), np.maximum(sv, 1e-3 * sv.max())


def adaptive_solve(r, seed, tol, sq, sv, *, solver, plan, pid, dt0):
    """Sensor acceleration on the sample grid of ``plan`` (dense output), low-passed and
    decimated as jaxgear does; returns (accel, ok, steps, accepted, rejected).

    The state is the displacement about equilibrium and the velocity, each divided by
    its DOF's vibration scale, so rtol = atol = ``tol`` asks the same relative accuracy
    of every DOF."""
    sel = np.array([dof_index(r)[plan.channels[0]]])
    model = jg.build_model(r, jg.draw_slips(r, seed))
    q0, eq_ok = jg.equilibrium(model)
    dt = plan.dt
    ts = (plan.n_settle - plan.n_pad + jnp.arange(plan.n_sub * plan.n_out + 2 * plan.n_pad)) * dt

    def field(t, y, args):
        z, w = y
        q, v = q0 + z * sq, w * sv
        return v / sq, model.accel(t, q, v) / sv

    def save(t, y, args):
        z, w = y
        return model.accel_of(t, q0 + z * sq, w * sv, sel)[0]

    pcoeff, icoeff = pid
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        solver,
        0.0,
        ts[-1],
        dt0,
        (jnp.zeros_like(q0), jnp.zeros_like(q0)),
        stepsize_controller=diffrax.PIDController(
            rtol=tol, atol=tol, pcoeff=pcoeff, icoeff=icoeff, factormax=5.0
        ),
        saveat=diffrax.SaveAt(ts=ts, fn=save),
        max_steps=20_000_000,
        throw=False,
        adjoint=diffrax.DirectAdjoint(),
    )
    out = jg.decimate(sol.ys, plan.n_sub)
    ok = eq_ok & (sol.result == diffrax.RESULTS.successful) & jnp.all(jnp.isfinite(out))
    st = sol.stats
    return out, ok, st["num_steps"], st["num_accepted_steps"], st["num_rejected_steps"]


SOLVERS = {"tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5, "dopri8": diffrax.Dopri8}


def evals_per_step(solver) -> int:
    tab = solver.tableau
    return len(tab.c) + 1 - int(tab.fsal)


def log(*msg):
    print(*msg, file=sys.stderr, flush=True)


def truth_study(a):
    base = jg.rig(a.rig)
    if base.operating.force_band > 0:
        raise SystemExit("the study assumes the random excitation off (force_band = 0)")
    block = base.sensor.split(".")[0]
    cases = fault_cases(base, block)
    if a.cases:
        cases = {k: v for k, v in cases.items() if k in a.cases.split(",")}
    freqs = {
        k: float(v)
        for k, v in jg.fault_frequencies(base.blocks[block].geometry, base.operating.shaft_hz)
        .as_dict()
        .items()
    }
    fr = float(resonance_hz(base.blocks[block]))
    ses_band = (0.8 * fr, min(1.2 * fr, 0.45 * a.fs))
    nsubs = sorted({int(v) for v in a.nsubs.split(",")})
    n_truth = 4 * max(nsubs)
    out = {
        "rig": a.rig,
        "sensor": base.sensor,
        "duration_s": a.duration,
        "fs": a.fs,
        "seed": 0,
        "solver": "jaxgear RK4, fixed step (jaxgear.trajectory)",
        "truth": f"RK4 at dt/4 of the finest step (n_sub = {n_truth})",
        "psd": f"Welch nperseg {NPERSEG}, Hann, 50 % overlap; max |dB error| over "
        f"{PSD_BAND_HZ[0]:g}-{PSD_BAND_HZ[1]:g} Hz",
        "ses_band_hz": ses_band,
        "fault_frequencies_hz": freqs,
        "criteria": {"psd_db": PSD_TOL_DB, "line_db": LINE_TOL_DB, "margin": MARGIN},
        "cpu": f"time.process_time of the compiled run, median of {REPEAT[0]} (compile excluded), "
        "XLA loop setting on (jaxgear.use_recommended_xla_flags)",
        "cases": {},
    }
    truths = {}
    for name, flt in cases.items():
        r = jg.with_fault(base, block, flt)
        ana = Analysis(a.fs, ses_band, case_lines(freqs, name), freqs)
        plan, dtu = make_plan(a.duration, a.fs, dt=1.0 / (a.fs * n_truth), channels=(r.sensor,))
        repeat, REPEAT[0] = REPEAT[0], 1  # the truth is not timed
        x, ok, cpu, tc = rk4_run(r, plan, dtu)
        REPEAT[0] = repeat
        truth = ana(x)
        truths[name] = (r, ana, truth)
        log(f"{name}: truth dt={dtu:.4g} ok={ok} cpu={cpu:.1f}s compile={tc:.1f}s")
        rows = []
        for k in nsubs:
            plan, dtu = make_plan(a.duration, a.fs, dt=1.0 / (a.fs * k), channels=(r.sensor,))
            x, ok, cpu, tc = rk4_run(r, plan, dtu)
            row = {"dt": dtu, "n_sub": k, "ok": ok, "cpu_s": round(cpu, 3)}
            row.update(Analysis.errors(ana(x), truth) if ok and np.all(np.isfinite(x)) else {})
            rows.append(row)
            log(
                f"  dt={dtu * 1e6:.3f}us ok={ok} cpu={cpu:.2f}s psd={row.get('psd_max_err_db')}"
                f" line={row.get('worst_line_err_db')}"
            )
        out["cases"][name] = {
            "truth": {
                "dt": 1.0 / (a.fs * n_truth),
                "ok": ok,
                "line_db": {k: round(v, 2) for k, v in truth["lines"].items()},
                "psd_range_db": [float(truth["db"].min()), float(truth["db"].max())],
            },
            "rk4": rows,
        }

    # the default step: the largest whose errors, and those of every finer step, are
    # within the criteria divided by the margin in every case
    summary = []
    for i, k in enumerate(nsubs):
        rows = [c["rk4"][i] for c in out["cases"].values()]
        good = all(row["ok"] and "psd_max_err_db" in row for row in rows)
        summary.append(
            {
                "dt": rows[0]["dt"],
                "n_sub": k,
                "ok": good,
                "worst_psd_err_db": max(row.get("psd_max_err_db", np.inf) for row in rows),
                "worst_line_err_db": max(row.get("worst_line_err_db", np.inf) for row in rows),
                "cpu_s_per_case": round(float(np.mean([row["cpu_s"] for row in rows])), 3),
            }
        )
    meets = [
        s["ok"]
        and s["worst_psd_err_db"] <= PSD_TOL_DB / MARGIN
        and s["worst_line_err_db"] <= LINE_TOL_DB / MARGIN
        for s in summary
    ]
    chosen = None
    for i in range(len(summary)):
        if all(meets[i:]):
            chosen = summary[i]
            break
    out["summary"] = summary
    out["recommended"] = chosen
    log("recommended", chosen)

    if a.adaptive:
        out["adaptive"] = adaptive_study(a, truths, nsubs, chosen)
        out["matched"] = matched_accuracy(out)
        log("matched", json.dumps(out["matched"], indent=1))
    return out


def matched_accuracy(out):
    """Per adaptive solver and grid, the loosest tolerance that meets the criteria with
    the margin in every case, against the recommended RK4 step: summed CPU and
    evaluations over the cases."""
    chosen = out["recommended"]
    res = {}
    if chosen is not None:
        i = [s["n_sub"] for s in out["summary"]].index(chosen["n_sub"])
        rows = [c["rk4"][i] for c in out["cases"].values()]
        n_out = round(out["duration_s"] * out["fs"])
        plan, _ = make_plan(out["duration_s"], out["fs"], dt=chosen["dt"], channels=("x",))
        res["rk4"] = {
            "dt": chosen["dt"],
            "cpu_s_total": round(sum(r["cpu_s"] for r in rows), 3),
            "evals_per_case": 5 * plan.n_steps,
            "worst_psd_err_db": chosen["worst_psd_err_db"],
            "worst_line_err_db": chosen["worst_line_err_db"],
            "n_out": n_out,
        }
    runs = out["adaptive"]["runs"]
    for key in sorted({(r["solver"], r["grid_n_sub"]) for r in runs}):
        best = None
        for tol in sorted({r["tol"] for r in runs}, reverse=True):
            sel = [r for r in runs if (r["solver"], r["grid_n_sub"]) == key and r["tol"] == tol]
            good = all(
                r["ok"]
                and r.get("psd_max_err_db", np.inf) <= PSD_TOL_DB / MARGIN
                and r.get("worst_line_err_db", np.inf) <= LINE_TOL_DB / MARGIN
                for r in sel
            )
            if good and len(sel) == len(out["cases"]):
                best = {
                    "tol": tol,
                    "cpu_s_total": round(sum(r["cpu_s"] for r in sel), 3),
                    "evals_per_case": int(np.mean([r["evals"] for r in sel])),
                    "worst_psd_err_db": max(r["psd_max_err_db"] for r in sel),
                    "worst_line_err_db": max(r["worst_line_err_db"] for r in sel),
                }
                break
        res[f"{key[0]}_grid{key[1]}"] = best
    return res


def adaptive_study(a, truths, nsubs, chosen):
    """Adaptive solvers at a sweep of tolerances against the same truths."""
    tols = [float(v) for v in a.tols.split(",")]
    grids = sorted({int(v) for v in a.grids.split(",")})
    pid = tuple(float(v) for v in a.pid.split(","))
    res = {
        "method": "diffrax solver + PIDController(rtol = atol = tol, pcoeff, icoeff) on the "
        "state scaled per DOF by its vibration (peak-to-peak displacement about "
        "equilibrium, peak velocity of a 20 ms RK4 run); SaveAt(ts) on the fine grid "
        "of n_sub points per sample, the sensor acceleration evaluated there, then "
        "jaxgear's FIR and decimation; evaluations = steps x stages + saved points",
        "pid": {"pcoeff": pid[0], "icoeff": pid[1]},
        "rk4_evals_per_step": 5,
        "runs": [],
    }
    for name, (r, ana, truth) in truths.items():
        sq, sv = state_scales(r)
        for sname in a.solvers.split(","):
            solver = SOLVERS[sname]()
            for k in grids:
                plan, _ = make_plan(a.duration, a.fs, dt=1.0 / (a.fs * k), channels=(r.sensor,))
                n_saved = plan.n_sub * plan.n_out + 2 * plan.n_pad

                def fn(r, tol, sq, sv, solver=solver, plan=plan):
                    return adaptive_solve(
                        r,
                        jax.random.key(0),
                        tol,
                        sq,
                        sv,
                        solver=solver,
                        plan=plan,
                        pid=pid,
                        dt0=plan.dt,
                    )

                for tol in tols:
                    args = (r, jnp.asarray(tol), sq, sv)
                    c, tc = compiled(("adaptive", sname, plan), fn, *args)
                    (x, ok, steps, acc, rej), cpu = timed(c, *args)
                    x = np.asarray(x)
                    evals = int(steps) * evals_per_step(solver) + n_saved
                    row = {
                        "case": name,
                        "solver": sname,
                        "grid_n_sub": k,
                        "tol": tol,
                        "ok": bool(ok),
                        "steps": int(steps),
                        "accepted": int(acc),
                        "rejected": int(rej),
                        "mean_step_s": float(plan.n_steps * plan.dt / max(int(acc), 1)),
                        "evals": evals,
                        "cpu_s": round(cpu, 3),
                        "compile_s": round(tc, 1),
                    }
                    if bool(ok):
                        row.update(Analysis.errors(ana(x), truth))
                    res["runs"].append(row)
                    log(
                        f"  {name} {sname} grid={k} tol={tol:g} ok={bool(ok)} steps={int(steps)}"
                        f" evals={evals} cpu={cpu:.2f}s psd={row.get('psd_max_err_db')}"
                        f" line={row.get('worst_line_err_db')}"
                    )
    return res


def batch_study(a):
    """CPU per trajectory of a vmapped batch (ball case, one slip seed per trajectory):
    RK4 at the recommended step against Dopri8 at its matched tolerance."""
    base = jg.rig(a.rig)
    block = base.sensor.split(".")[0]
    r = jg.with_fault(base, block, fault_cases(base, block)["ball"])
    keys = jax.random.split(jax.random.key(0), a.batch)
    k_rk4, k_ad = (int(v) for v in a.batch_nsubs.split(","))
    out = {"rig": a.rig, "case": "ball", "batch": a.batch, "duration_s": a.duration}
    plan, dtu = make_plan(a.duration, a.fs, dt=1.0 / (a.fs * k_rk4), channels=(r.sensor,))
    c = jax.jit(jax.vmap(lambda k: jg.trajectory(r, k, dtu, plan))).lower(keys).compile()
    _, cpu = timed(c, keys)
    out["rk4"] = {"dt": dtu, "cpu_s_per_trajectory": round(cpu / a.batch, 3)}
    sq, sv = state_scales(r)
    plan, _ = make_plan(a.duration, a.fs, dt=1.0 / (a.fs * k_ad), channels=(r.sensor,))
    tol = float(a.tols.split(",")[-1])
    solver = SOLVERS[a.solvers.split(",")[-1]]()

    def one(k):
        return adaptive_solve(
            r, k, tol, sq, sv, solver=solver, plan=plan, pid=(0.3, 0.4), dt0=plan.dt
        )

    c = jax.jit(jax.vmap(one)).lower(keys).compile()
    (_, ok, steps, _, _), cpu = timed(c, keys)
    out["adaptive"] = {
        "solver": a.solvers.split(",")[-1],
        "tol": tol,
        "grid_n_sub": k_ad,
        "ok": bool(np.all(ok)),
        "steps": np.asarray(steps).tolist(),
        "cpu_s_per_trajectory": round(cpu / a.batch, 3),
    }
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rig", default="cwru")
    ap.add_argument("--truth", action="store_true", help="truth-based study (default for unsw)")
    ap.add_argument("--duration", type=float, default=None, help="[s] (cwru 0.25, unsw 0.5)")
    ap.add_argument("--fs", type=float, default=48000.0)
    ap.add_argument("--dts", default="4e-6,2e-6,1e-6,5e-7", help="halving study steps [s]")
    ap.add_argument(
        "--nsubs",
        default="2,3,4,5,6,7,8,11,21",
        help="truth study: integration steps per output sample (dt = 1/(fs n_sub))",
    )
    ap.add_argument("--cases", default="", help="truth study: subset of healthy,outer,inner,ball")
    ap.add_argument("--adaptive", action="store_true", help="also measure adaptive solvers")
    ap.add_argument("--solvers", default="tsit5,dopri8")
    ap.add_argument("--tols", default="1e-5,1e-6,1e-7")
    ap.add_argument("--grids", default="4", help="adaptive: fine save grid, points per sample")
    ap.add_argument("--pid", default="0.3,0.4", help="adaptive: pcoeff,icoeff")
    ap.add_argument("--batch", type=int, default=0, help="vmapped batch check only")
    ap.add_argument("--batch-nsubs", default="6,4", help="batch check: RK4 n_sub, save grid")
    ap.add_argument("--repeat", type=int, default=1, help="timed runs (median CPU)")
    ap.add_argument("--out", default="")
    a = ap.parse_args()
    REPEAT[0] = max(1, a.repeat)
    truth = a.truth or a.rig == "unsw"
    if a.duration is None:
        a.duration = 0.5 if truth else 0.25
    if a.batch:
        out = batch_study(a)
    else:
        out = truth_study(a) if truth else halving_study(a)
    out["command"] = "python benchmarks/convergence.py " + " ".join(sys.argv[1:])
    text = json.dumps(out, indent=1)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
