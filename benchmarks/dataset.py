"""Dataset throughput: samples per second of the chunk pipeline (host-side leaves, one
vmapped call, noise, gather) and of the Zarr write, for chunk (batch) sizes 1, 8, 64.
Compilation is timed apart (ahead of time). Prints JSON: one line per batch, then all.

    python benchmarks/dataset.py [--rig unsw] [--duration 1.0] [--batches 1,8,64]
                                 [--repeats 2,2,1] [--more] [--store /tmp/bench.zarr]

The spec sweeps the sensor bearing's fault over none/outer/inner/ball (the outer race
at the load zone, computed in the program), a uniform +-10 % speed and adds noise:
a healthy and a faulty sample cost the same. ``--more`` adds batches 128 and 256.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import time

import jax

import jaxgear as jg

# the pipeline's stages, timed one by one: no public API exposes them (allowlisted in
# tests/test_layering.py)
from jaxgear.dataset._program import _Program
from jaxgear.dataset._store import _create_store

SPEC = """
[dataset]
rig = "{rig}"
n_samples = {n}
chunk = {n}
duration = {duration}
fs = {fs}
seed = 0

[set]
noise_std = 0.01

[grid]
"fault.kind" = ["none", "outer", "inner", "ball"]

[random]
speed = {{ dist = "uniform", low = {lo}, high = {hi} }}
"""
SPEED = {"unsw": 10.0, "cwru": 29.95, "mfpt": 25.0}  # Hz, the rigs' nominal speeds


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rig", default="unsw")
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--fs", type=float, default=48000.0)
    ap.add_argument("--batches", default="1,8,64")
    ap.add_argument("--more", action="store_true", help="also batches 128 and 256")
    ap.add_argument("--repeats", default="3", help="runs per batch: one number or one per batch")
    ap.add_argument("--store", default="/tmp/jaxgear_bench_dataset.zarr")
    ap.add_argument("--note", default="")
    a = ap.parse_args()
    batches = [int(b) for b in a.batches.split(",")] + ([128, 256] if a.more else [])
    reps = [int(r) for r in a.repeats.split(",")]
    reps = reps * len(batches) if len(reps) == 1 else reps + [reps[-1]] * len(batches)
    out = {
        "rig": a.rig,
        "duration_s": a.duration,
        "fs": a.fs,
        "devices": [str(d) for d in jax.devices()],
        "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
        "measures": "run_s: one chunk of `batch` samples through the dataset pipeline "
        "(host leaves, vmapped solve, noise, gather); compile_s: ahead of time, apart; "
        "write_s: the chunk's Zarr writes (signals, ok, angles, done)",
        "results": [],
    }
    for b, repeats in zip(batches, reps):
        s = SPEED[a.rig]
        text = SPEC.format(rig=a.rig, n=b, duration=a.duration, fs=a.fs, lo=0.9 * s, hi=1.1 * s)
        spec = jg.parse_dataset_spec(text)
        prog = _Program(spec, b)
        out.setdefault("steps", spec.layout.plan.n_steps)
        out.setdefault("dt", spec.layout.dt)
        load = os.getloadavg()[0]
        compile_s = prog.compile()
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            signals, ok, angles = prog.compute(0)
            times.append(time.perf_counter() - t0)
        assert ok.all()
        shutil.rmtree(a.store, ignore_errors=True)
        _create_store(a.store, spec, b)
        import zarr

        g = zarr.open_group(a.store, mode="r+")
        t0 = time.perf_counter()
        g["signals"][0:b] = signals
        g["ok"][0:b] = ok
        g["fault_angle"][0:b] = angles
        g["done"][0] = True
        write_s = time.perf_counter() - t0
        shutil.rmtree(a.store, ignore_errors=True)
        run_s = statistics.median(times)
        out["results"].append(
            {
                "batch": b,
                "repeats": repeats,
                "compile_s": round(compile_s, 2),
                "run_s_median": round(run_s, 3),
                "run_s_all": [round(t, 3) for t in times],
                "samples_per_s": round(b / run_s, 4),
                "per_sample_s": round(run_s / b, 3),
                "write_s": round(write_s, 3),
                "load_average_1min_at_start": round(load, 2),
            }
        )
        print(json.dumps(out["results"][-1]), flush=True)
    if a.note:
        out["note"] = a.note
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
