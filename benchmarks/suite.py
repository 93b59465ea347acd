"""The performance suite of issues 8 and 12: one command, one JSON document.

Runs each benchmark in its own process (so that memory peaks and precision settings
belong to one program), in this order: ``perf_profile.py`` (kernels and CPU us per
evaluation of the field's parts, us per RK4 step, diffrax loop options),
``perf_forward.py`` (throughput, vmap batches over slip keys), ``perf_reference.py``
(jaxgear against the NumPy/SciPy reference at matched accuracy), ``perf_numba.py``
(jaxgear against a hand-written numba RK4 of the same model; skipped with a note if
numba is not installed: ``pip install ".[bench]"``), ``perf_gradient.py`` (loss, jvp
and reverse-mode gradient, memory; 0.25 s and 1 s), ``perf_precision.py`` (float32
against float64), ``perf_startup.py`` (``jaxgear simulate`` cold and warm persistent
cache; ``jaxgear dataset --workers 1`` and ``2``). Then it checks issue 12's targets
and writes everything to ``--out``. Every script uses jaxgear's XLA loop setting
(`jaxgear.use_recommended_xla_flags`) and public names only.

    python benchmarks/suite.py [--out docs/bench_perf_cpu.json] [--gpu] [--quick]

``--gpu`` adds batches 256 and 1024 to the forward benchmark. ``--quick`` runs every
benchmark on tiny sizes (a smoke test of the suite, not a measurement).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent

TARGETS = {  # issue 12 ("Targets"), with issue 8's memory bound kept
    "jaxgear_over_numba_cpu_per_step_max": 1.0,
    "batch_over_single_per_trajectory_max": 1.0,
    "dataset_2_workers_over_1_min": 1.8,
    "single_vs_scipy_speedup_min": 50.0,
    "compile_paper_case_s_max": 20.0,
    "warm_cli_start_s_max": 5.0,
    "readme_first_command_s_max": 10.0,
    "jvp_over_forward_max": 3.0,
    "reverse_over_forward_max": 4.0,
    "grad_memory_1s_mb_max": 2048.0,
    "float32_psd_db_max": 0.5,
}


def run(script: str, *args: str) -> dict:
    """Run one benchmark script; its stdout is one JSON document."""
    cmd = [sys.executable, str(HERE / script), *args]
    print("==>", " ".join(cmd[1:]), file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=HERE, stdout=subprocess.PIPE, text=True)
    if proc.returncode != 0:  # recorded; the suite goes on
        return {"error": f"{script} exited with status {proc.returncode} (see its stderr)"}
    doc = json.loads(proc.stdout)
    doc["suite_wall_s"] = round(time.perf_counter() - t0, 1)
    return doc


def run_numba(*args: str) -> dict:
    """``perf_numba.py``, or why it did not run (numba missing, or its agreement check
    with the reference failed: then nothing was timed and the target is not met)."""
    if importlib.util.find_spec("numba") is None:
        return {"skipped": 'numba is not installed (pip install ".[bench]")'}
    return run("perf_numba.py", *args)


def plan(quick: bool, gpu: bool) -> dict:
    """Arguments of every benchmark (full or smoke-test sizes)."""
    if quick:
        return {
            "profile": ["--evals", "1000", "--steps", "1000", "--batches", "1,2"]
            + ["--repeats", "1"],
            "forward": ["--duration", "0.03", "--batch-duration", "0.03", "--batches", "1,2"]
            + ["--repeats", "1", "--repeats-long", "1"],
            "reference": ["--duration", "0.01", "--methods", "DOP853", "--rtols", "1e-6,1e-8"]
            + ["--repeats", "1"],
            "gradient": {0.03: {"forward": 1, "reverse": 1, "forward_mode": 1}},
            "precision": ["--duration", "0.05"],
            "numba": ["--quick"],
            "startup": ["--parts", "cli"],
        }
    forward = ["--duration", "1.0", "--batch-duration", "0.1", "--batches", "1,8,64"]
    return {
        "profile": ["--evals", "20000", "--steps", "50000", "--repeats", "5"],
        "forward": forward + ["--repeats", "3", "--repeats-long", "3"] + (["--gpu"] if gpu else []),
        "reference": ["--duration", "0.05", "--repeats", "3", "--methods", "DOP853,RK45"],
        # repeats per mode
        "gradient": {
            0.25: {
                "forward": 3,
                "reverse": 3,
                "forward_mode": 3,
                "forward_mode_1": 2,
                "reverse_all_steps": 1,
            },
            1.0: {"forward": 2, "reverse": 1, "forward_mode": 1},
        },
        "precision": ["--duration", "1.0"],
        # UNSW paper case, 0.05 s at the default step (27k steps), median of 3
        "numba": ["--duration", "0.05", "--repeats", "3"],
        "startup": ["--parts", "cli,dataset", "--samples", "4,20"],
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
    """Each target of issue 12 with the measured value (wall; CPU) and whether it is met."""
    fwd = doc["forward"]["results"]
    single_long, single_short = fwd[0], fwd[1]
    out = {}
    out.update(numba_target(doc))
    hi = TARGETS["batch_over_single_per_trajectory_max"]
    for r in fwd[2:]:
        if r["program"] == "vmap" and r["batch"] > 1:
            out[f"batch{r['batch']}_over_single_per_trajectory"] = _target(
                r["us_per_step_per_trajectory"] / single_short["us_per_step_per_trajectory"],
                r["cpu_us_per_step_per_trajectory"]
                / single_short["cpu_us_per_step_per_trajectory"],
                f"<= {hi}",
                lambda v: v <= hi,
                f"per-trajectory cost of vmap(trajectory) over slip keys at batch {r['batch']} "
                f"/ jit(trajectory), {r['duration_s']} s records",
            )
    ds = doc.get("startup", {}).get("dataset")
    if ds and "throughput_2_over_1" in ds:
        lo = TARGETS["dataset_2_workers_over_1_min"]
        out["dataset_2_workers_over_1"] = _target(
            ds["throughput_2_over_1"],
            None,
            f">= {lo}",
            lambda v: v >= lo,
            "jaxgear dataset --workers 2 / --workers 1, samples per wall second "
            f"({ds['duration_s']} s samples, chunk {ds['chunk']}, extra samples over extra "
            "wall time, so start-up and compile cancel)",
        )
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
    hi = TARGETS["compile_paper_case_s_max"]
    out["compile_paper_case_s"] = _target(
        single_long["compile_s"],
        single_long["compile_cpu_s"],
        f"<= {hi}",
        lambda v: v <= hi,
        f"jit(trajectory).lower().compile(), UNSW paper case, {single_long['duration_s']} s",
    )
    cli = doc.get("startup", {}).get("cli")
    if cli:
        hi = TARGETS["warm_cli_start_s_max"]
        w = cli["warm_cache"]
        out["warm_cli_start_s"] = _target(
            w["to_marker_s"],
            w["to_marker_cpu_s"],
            f"< {hi}",
            lambda v: v < hi,
            "second `jaxgear simulate` (warm persistent cache): time to its 'simulating' "
            f"line; the whole second run took {w['wall_s']} s wall, {w['cpu_s']} s CPU "
            f"({w['done_line']})",
        )
        hi = TARGETS["readme_first_command_s_max"]
        for which in ("cold_cache", "warm_cache"):
            c = cli[which]
            out[f"readme_first_command_s_{which}"] = _target(
                c["wall_s"],
                c["cpu_s"],
                f"<= {hi}",
                lambda v: v <= hi,
                f"`jaxgear simulate` total ({which.replace('_', ' ')}), 1 s paper case, "
                "compile (or cache load) and figure included",
            )
    grads = doc["gradient"]
    for dur, modes in grads.items():
        base = modes["forward"]
        for mode, key in (("reverse", "reverse"), ("forward_mode", "jvp")):
            if mode in modes:
                hi = TARGETS[f"{key}_over_forward_max"]
                m = modes[mode]
                out[f"{key}_over_forward_{dur}s"] = _target(
                    m["run_s_median"] / base["run_s_median"],
                    m["cpu_s_median"] / base["cpu_s_median"],
                    f"<= {hi}",
                    lambda v, hi=hi: v <= hi,
                    m["adjoint"] + " / the loss alone",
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
    p = doc["precision"]
    out["float32_within_0.5_db"] = {
        "value": {"psd_max_db": p["psd"]["max_abs_diff_db"], "lines_db": p["lines"]["abs_diff_db"]},
        "target": "<= 0.5 dB",
        "met": p["float32_within_tolerance"],
        "how": "UNSW float32 vs float64 (jaxgear.simulate precision=), Welch 2048 over 1-20 "
        f"kHz and SES fault lines; float32 / float64 CPU time "
        f"{p.get('time_ratio_float32_over_float64_cpu')}",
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
    doc = {"suite": "jaxgear performance (issues 8, 12)", "quick": a.quick}
    doc["command"] = "python benchmarks/suite.py" + (" --quick" if a.quick else "")
    doc["loadavg_1_5_15_start"] = [round(x, 2) for x in os.getloadavg()]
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
    doc["startup"] = run("perf_startup.py", *p["startup"])
    doc["loadavg_1_5_15_end"] = [round(x, 2) for x in os.getloadavg()]
    try:
        doc["targets"] = check_targets(doc)
    except (KeyError, TypeError, IndexError, ZeroDivisionError) as e:  # a failed benchmark
        doc["targets"] = {"error": f"targets not checked: {type(e).__name__}: {e}"}
    doc["suite_wall_s"] = round(time.perf_counter() - t0, 1)
    text = json.dumps(doc, indent=1)
    pathlib.Path(a.out).write_text(text + "\n")
    print(json.dumps(doc["targets"], indent=1))
    print(f"wrote {a.out} ({doc['suite_wall_s']} s)", file=sys.stderr)


if __name__ == "__main__":
    main()
