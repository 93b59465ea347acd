"""jaxgear against the NumPy/SciPy reference at matched accuracy (UNSW, paper's case).

Accuracy is matched on a short record (``--duration``, default 0.05 s after the usual
0.02 s of settling; the reference is slow). The truth is jaxgear at a quarter of the
default step. For jaxgear at the default step and for each ``solve_ivp`` method and
tolerance, the error is the max |difference| of the Welch PSD (1024 points, 1-20 kHz)
from the truth, in dB. A method's matched tolerance is the loosest one whose error,
and that of every tighter one tried, is no larger than jaxgear's at the default
step. Both programs produce the same samples (the reference samples its dense output
on jaxgear's grid and applies the same anti-alias filter), so they are compared
sample for sample.

Cost is reported per integrated second (settling included, same span for both).
The reference's cost grows linearly with the span (its step size is set by the
15 kHz resonance and the impacts, which recur all along the record), so the ratio
at 1 s is this one; the suite divides it by jaxgear's own 1 s run.

    python benchmarks/perf_reference.py [--duration 0.05]
"""

from __future__ import annotations

import argparse
import statistics

import jaxgear as jg

jg.use_recommended_xla_flags()  # before JAX's first computation

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np
from perf_common import (
    FS,
    compile_timed,
    emit,
    log,
    machine,
    paper_rig,
    psd_difference,
    run_timed,
    summary,
)

from jaxgear import DEFAULT_DT, make_plan, trajectory
from jaxgear.testing import reference_solve  # the NumPy oracle

RTOLS = {
    "DOP853": (1e-5, 1e-6, 3e-7, 1e-7, 1e-8, 1e-9),
    "RK45": (1e-5, 1e-6, 1e-7),
    "LSODA": (1e-6,),
}


def jaxgear_run(rig, duration, dt, repeats):
    plan, dt_used = make_plan(duration, FS, dt=dt, channels=(rig.sensor,))
    fn = jax.jit(lambda r, k: trajectory(r, k, jnp.asarray(dt_used), plan)[0][:, 0])
    compiled, compile_s, _ = compile_timed(fn, rig, jax.random.key(0))
    out, times = run_timed(compiled, rig, jax.random.key(0), repeats=repeats)
    return np.asarray(out), {
        "dt": dt_used,
        "steps": plan.n_steps,
        "integrated_s": plan.n_steps * dt_used,
        "compile_s": round(compile_s, 2),
        **summary(times),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=0.05)
    ap.add_argument("--methods", default="DOP853,RK45,LSODA")
    ap.add_argument("--rtols", help="comma list of tolerances for every method (default: RTOLS)")
    ap.add_argument("--repeats", type=int, default=3, help="timing runs of the matched cases")
    ap.add_argument("--extra-dts", default="", help="more jaxgear steps, as factors of the default")
    a = ap.parse_args()
    rig = paper_rig()
    doc = {"benchmark": "reference", "rig": "unsw", "duration_s": a.duration}
    doc["machine"] = machine()
    truth, info = jaxgear_run(rig, a.duration, DEFAULT_DT / 4, 1)
    doc["truth"] = {"what": "jaxgear RK4 at dt/4", **info}
    doc["jaxgear"] = []
    for factor in [1.0] + [float(f) for f in a.extra_dts.split(",") if f]:
        x, info = jaxgear_run(rig, a.duration, DEFAULT_DT * factor, a.repeats)
        info["error"] = psd_difference(x, truth)
        info["wall_s_per_integrated_s"] = round(info["run_s_median"] / info["integrated_s"], 3)
        info["cpu_s_per_integrated_s"] = round(info["cpu_s_median"] / info["integrated_s"], 3)
        log("jaxgear", info)
        doc["jaxgear"].append(info)
    default = next(r for r in doc["jaxgear"] if abs(r["dt"] / DEFAULT_DT - 1) < 0.1)
    tol_db = default["error"]["max_db"]
    doc["scipy"], doc["matched"] = [], {}
    for method in a.methods.split(","):
        rows = []
        rtols = [float(r) for r in a.rtols.split(",")] if a.rtols else RTOLS[method]
        for rtol in rtols:
            r = reference_solve(rig, a.duration, FS, method=method, rtol=rtol)
            row = {
                "method": method,
                "rtol": rtol,
                "atol": r.atol,
                "nfev": r.nfev,
                "wall_s": round(r.wall_s, 3),
                "integrated_s": r.simulated_s,
                "cpu_s": round(r.cpu_s, 3),
                "wall_s_per_integrated_s": round(r.wall_s / r.simulated_s, 2),
                "cpu_s_per_integrated_s": round(r.cpu_s / r.simulated_s, 2),
                "error": psd_difference(r.accel, truth),
            }
            log("scipy", row)
            rows.append(row)
        doc["scipy"] += rows
        # the loosest tolerance that, with every tighter one, is as accurate as jaxgear
        # at its default step
        ok = [
            r
            for r in rows
            if all(o["error"]["max_db"] <= tol_db for o in rows if o["rtol"] <= r["rtol"])
        ]
        best = max(ok, key=lambda r: r["rtol"]) if ok else None
        doc["matched"][method] = (
            None
            if best is None
            else {
                "rtol": best["rtol"],
                "error": best["error"],
                "wall_s_all": [best["wall_s"]],
                "cpu_s_all": [best["cpu_s"]],
                "integrated_s": best["integrated_s"],
                "wall_s_per_integrated_s": best["wall_s_per_integrated_s"],
                "cpu_s_per_integrated_s": best["cpu_s_per_integrated_s"],
            }
        )
        log("matched", method, doc["matched"][method])
    # time the fastest matched method again (a median of --repeats runs)
    matched = {m: v for m, v in doc["matched"].items() if v is not None}
    if matched:
        fastest = min(matched, key=lambda m: matched[m]["wall_s_per_integrated_s"])
        m = matched[fastest]
        for _ in range(a.repeats - 1):
            again = reference_solve(rig, a.duration, FS, method=fastest, rtol=m["rtol"])
            m["wall_s_all"].append(round(again.wall_s, 3))
            m["cpu_s_all"].append(round(again.cpu_s, 3))
        for kind in ("wall", "cpu"):
            m[f"{kind}_s_per_integrated_s"] = round(
                statistics.median(m[f"{kind}_s_all"]) / m["integrated_s"], 2
            )
    doc["jaxgear_default"] = default
    doc["best_reference"], doc["ratio_short_record"] = None, None
    if matched:
        fastest = min(matched, key=lambda m: matched[m]["wall_s_per_integrated_s"])
        doc["best_reference"] = {"method": fastest, **matched[fastest]}
        doc["ratio_short_record"] = {
            kind: round(
                matched[fastest][f"{kind}_s_per_integrated_s"]
                / default[f"{kind}_s_per_integrated_s"],
                2,
            )
            for kind in ("wall", "cpu")
        }
    doc["accuracy_criterion"] = (
        "loosest rtol (with all tighter ones) whose max |PSD difference| (1-20 kHz, Welch "
        "1024) from jaxgear at dt/4 "
        f"<= jaxgear's at the default step ({tol_db:.3g} dB)"
    )
    doc["machine_after"] = machine()["loadavg_1_5_15"]
    emit(doc)


if __name__ == "__main__":
    main()
