"""The performance suite of issue 8: one command, one JSON document.

Runs each benchmark in its own process (so that memory peaks and precision settings
belong to one program), in this order: ``perf_profile.py`` (where forward time goes),
``perf_forward.py`` (throughput, batches), ``perf_reference.py`` (jaxgear against the
NumPy/SciPy reference at matched accuracy), ``perf_numba.py`` (jaxgear against a
hand-written numba RK4 of the same model, issue 12; skipped with a note if numba is
not installed: ``pip install ".[bench]"``), ``perf_gradient.py`` (loss, value and
gradient, memory; 0.25 s and 1 s), ``perf_precision.py`` (float32 against float64).
Then it checks the issue's targets and writes everything to ``--out``.

    python benchmarks/suite.py [--out docs/bench_perf_cpu.json] [--gpu] [--quick]

``--gpu`` adds batches 256 and 1024 to the forward benchmark. ``--quick`` runs every
benchmark on tiny sizes (a smoke test of the suite, not a measurement; about 12 min,
mostly compiling). The full run took 35 min on 2 CPU cores shared with other jobs.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import pathlib
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent

TARGETS = {
    "single_vs_scipy_speedup_min": 50.0,
    "batch64_per_trajectory_fraction_max": 1 / 8,
    "grad_over_forward_max": 4.0,
    "grad_memory_1s_mb_max": 2048.0,
    "compile_forward_s_max": 60.0,
    "compile_gradient_s_max": 120.0,
    "float32_psd_db_max": 0.5,
    "jaxgear_over_numba_cpu_per_step_max": 1.0,  # issue 12
}


def run(script: str, *args: str) -> dict:
    """Run one benchmark script; its stdout is one JSON document."""
    cmd = [sys.executable, str(HERE / script), *args]
    print("==>", " ".join(cmd[1:]), file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=HERE, stdout=subprocess.PIPE, text=True, check=True)
    doc = json.loads(proc.stdout)
    doc["suite_wall_s"] = round(time.perf_counter() - t0, 1)
    return doc


def run_numba(*args: str) -> dict:
    """``perf_numba.py``, or why it did not run (numba missing, or its agreement check
    with the reference failed: then nothing was timed and the target is not met)."""
    if importlib.util.find_spec("numba") is None:
        return {"skipped": 'numba is not installed (pip install ".[bench]")'}
    try:
        return run("perf_numba.py", *args)
    except subprocess.CalledProcessError as e:
        return {"error": f"perf_numba.py exited with status {e.returncode} (see its stderr)"}


def plan(quick: bool, gpu: bool) -> dict:
    """Arguments of every benchmark (full or smoke-test sizes)."""
    if quick:
        return {
            "profile": ["--evals", "1000", "--batches", "1,2"],
            "forward": ["--duration", "0.03", "--batch-duration", "0.03", "--batches", "1,2"]
            + ["--repeats", "1", "--repeats-long", "1"],
            "reference": ["--duration", "0.01", "--methods", "DOP853", "--rtols", "1e-6,1e-8"]
            + ["--repeats", "1"],
            "gradient": {0.03: {"forward": 1, "reverse": 1}},
            "precision": ["--duration", "0.05"],
            "numba": ["--quick"],
        }
    forward = ["--duration", "1.0", "--batch-duration", "0.1", "--batches", "1,8,64"]
    return {
        "profile": ["--evals", "5000"],
        "forward": forward + ["--repeats", "3", "--repeats-long", "2"] + (["--gpu"] if gpu else []),
        "reference": ["--duration", "0.05", "--repeats", "3"],
        # repeats per mode; the 1 s cases once each (several minutes per run)
        "gradient": {
            0.25: {"forward": 3, "reverse": 2, "forward_mode": 2, "reverse_all_steps": 1},
            1.0: {"forward": 1, "reverse": 1, "forward_mode": 1},
        },
        "precision": ["--duration", "1.0"],
        # UNSW paper case, 0.05 s at the default step (27k steps), median of 3
        "numba": ["--duration", "0.05", "--repeats", "3"],
    }


def _target(wall, cpu, target: str, ok, how: str) -> dict:
    """A target row: the value from wall time and from CPU time, and whether each meets
    it (CPU time is the better estimate of an unloaded machine's wall time)."""
    return {
        "value": round(wall, 4),
        "value_cpu": None if cpu is None else round(cpu, 4),
        "target": target,
        "met": bool(ok(wall)),
        "met_cpu": None if cpu is None else bool(ok(cpu)),
        "how": how,
    }


def numba_target(doc: dict) -> dict:
    """Issue 12's anchor: jaxgear's per-step CPU time against the numba RK4's."""
    out = {}
    nb = doc.get("numba", {})
    if "timing" in nb:
        hi = TARGETS["jaxgear_over_numba_cpu_per_step_max"]
        t = nb["timing"]
        out["jaxgear_over_numba_per_step"] = _target(
            t["ratio_wall"],
            t["ratio_cpu"],
            f"<= {hi}",
            lambda v: v <= hi,
            f"jaxgear per-step CPU time <= {hi}x numba: jit(trajectory) / the numba RK4 "
            f"of the same field, UNSW paper case, {t['steps']} steps of {t['dt']:.4g} s, "
            "same process and run",
        )
    elif nb:
        out["jaxgear_over_numba_per_step"] = {
            "value": None,
            "target": "<= 1.0",
            "met": False if "error" in nb else None,
            "how": nb.get("error") or nb.get("skipped"),
        }
    return out


def check_targets(doc: dict) -> dict:
    """Each target of issue 8 with the measured value and whether it is met."""
    fwd = doc["forward"]["results"]
    single_long, single_short = fwd[0], fwd[1]
    out = {}
    ref = doc["reference"].get("best_reference")
    if ref:
        lo = TARGETS["single_vs_scipy_speedup_min"]
        out["single_vs_scipy_speedup"] = _target(
            ref["wall_s_per_integrated_s"] / single_long["wall_s_per_integrated_s"],
            ref["cpu_s_per_integrated_s"] / single_long["cpu_s_per_integrated_s"],
            f">= {lo}",
            lambda v: v >= lo,
            f"{ref['method']} rtol {ref['rtol']} (matched accuracy), time per integrated "
            f"second / jaxgear's single {single_long['duration_s']} s run's",
        )
    b64 = next((r for r in fwd if r["program"] == "vmap" and r["batch"] == 64), None)
    if b64:
        hi = TARGETS["batch64_per_trajectory_fraction_max"]
        out["batch64_per_trajectory_fraction"] = _target(
            b64["per_trajectory_s"] / single_short["per_trajectory_s"],
            b64["cpu_s_per_integrated_s"] / single_short["cpu_s_per_integrated_s"],
            "<= 0.125",
            lambda v: v <= hi,
            f"per-trajectory time at batch 64 / single trajectory, {b64['duration_s']} s records",
        )
    grads = doc["gradient"]
    for dur, modes in grads.items():
        base = modes["forward"]
        for mode in ("reverse", "forward_mode", "reverse_all_steps"):
            if mode in modes:
                m = modes[mode]
                out[f"grad_over_forward_{mode}_{dur}s"] = _target(
                    m["run_s_median"] / base["run_s_median"],
                    m["cpu_s_median"] / base["cpu_s_median"],
                    "<= 4",
                    lambda v: v <= TARGETS["grad_over_forward_max"],
                    m["adjoint"],
                )
    long = grads.get("1.0", {})
    if "reverse" in long:
        mem = long["reverse"]["peak_rss_mb"]
        out["grad_memory_1s_mb"] = _target(
            mem,
            None,
            "< 2048",
            lambda v: v < TARGETS["grad_memory_1s_mb_max"],
            "peak RSS of the process (compilation included), reverse mode, 1 s",
        )
    out["compile_forward_s"] = _target(
        max(r["compile_s"] for r in fwd),
        max(r["compile_cpu_s"] for r in fwd),
        "< 60",
        lambda v: v < TARGETS["compile_forward_s_max"],
        "largest wall time to compile a forward program (single and vmapped)",
    )
    out["compile_gradient_s"] = _target(
        max(m["reverse"]["compile_s"] for m in grads.values() if "reverse" in m),
        max(m["reverse"]["compile_cpu_s"] for m in grads.values() if "reverse" in m),
        "< 120",
        lambda v: v < TARGETS["compile_gradient_s_max"],
        "largest wall time to compile a value_and_grad program (reverse mode)",
    )
    out.update(numba_target(doc))
    p = doc["precision"]
    out["float32_within_0.5_db"] = {
        "value": {"psd_max_db": p["psd"]["max_abs_diff_db"], "lines_db": p["lines"]["abs_diff_db"]},
        "target": "<= 0.5 dB",
        "met": p["float32_within_tolerance"],
        "how": "UNSW float32 vs float64, Welch 2048 over 1-20 kHz and SES fault lines",
    }
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", help="default docs/bench_perf_cpu.json (--quick: a temp file)")
    ap.add_argument("--gpu", action="store_true", help="add batches 256 and 1024")
    ap.add_argument("--quick", action="store_true", help="tiny sizes: a smoke test")
    a = ap.parse_args()
    p = plan(a.quick, a.gpu)
    if a.out is None:
        a.out = (
            str(pathlib.Path(tempfile.gettempdir()) / "jaxgear_perf_quick.json")
            if a.quick
            else str(HERE.parent / "docs" / "bench_perf_cpu.json")
        )
    t0 = time.perf_counter()
    doc = {"suite": "jaxgear performance (issue 8)", "quick": a.quick}
    doc["profile"] = run("perf_profile.py", *p["profile"])
    doc["forward"] = run("perf_forward.py", *p["forward"])
    doc["reference"] = run("perf_reference.py", *p["reference"])
    doc["numba"] = run_numba(*p["numba"])
    doc["gradient"] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for dur, modes in p["gradient"].items():
            target = str(pathlib.Path(tmp) / f"target_{dur}.npy")  # made by the forward run
            doc["gradient"][str(dur)] = {
                mode: run(
                    "perf_gradient.py",
                    *("--mode", mode, "--duration", str(dur), "--repeats", str(reps)),
                    *("--target", target),
                )
                for mode, reps in modes.items()
            }
    doc["precision"] = run("perf_precision.py", *p["precision"])
    doc["targets"] = check_targets(doc)
    doc["suite_wall_s"] = round(time.perf_counter() - t0, 1)
    text = json.dumps(doc, indent=1)
    pathlib.Path(a.out).write_text(text + "\n")
    print(json.dumps(doc["targets"], indent=1))
    print(f"wrote {a.out} ({doc['suite_wall_s']} s)", file=sys.stderr)


if __name__ == "__main__":
    main()
