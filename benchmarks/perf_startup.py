"""Start-up and parallel throughput, as a user meets them on the command line.

- ``cli``: the README's first command, ``jaxgear simulate`` (1 s of the UNSW paper case,
  figure included), run twice in a fresh temporary directory with a fresh
  ``JAXGEAR_CACHE_DIR``: the first run compiles (cold cache), the second loads its
  program from JAX's persistent compilation cache (warm). For each: wall time to the
  ``simulating`` line on stderr (start-up: imports, rig, checks) and the child's CPU
  time until then, the command's own
  "done in" (compile + run), total wall time, and the child's CPU time.
- ``dataset``: ``jaxgear dataset SPEC --workers N`` for N = 1 and 2 (a local Dask
  cluster of N processes), each at two sizes; the throughput is the extra samples over
  the extra wall time, so start-up and compilation (per worker) cancel.

    python benchmarks/perf_startup.py [--parts cli,dataset] [--samples 4,20]
                                      [--dataset-duration 0.25]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import resource
import shutil
import subprocess
import sys
import tempfile
import time

from perf_common import emit, log

SPEC = """
[dataset]
rig = "unsw"
n_samples = {n}
chunk = {chunk}
duration = {duration}
fs = 48000.0
seed = 0

[set]
noise_std = 0.01

[grid]
"fault.kind" = ["none", "outer", "inner", "ball"]
"""


def jaxgear_cmd() -> list[str]:
    exe = shutil.which("jaxgear")
    return [exe] if exe else [sys.executable, "-m", "jaxgear.cli"]


def _proc_cpu_s(pid: int) -> float | None:
    """CPU time (user + system) of a running process so far [s] (Linux /proc)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def timed_command(cmd: list[str], cwd: str, env: dict, marker: str | None = None) -> dict:
    """Run ``cmd``; wall time to the first stderr line containing ``marker``, total wall
    time, the child's CPU time (user + system, all threads and subprocesses)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    t_marker, cpu_marker, lines = None, None, []
    for line in proc.stderr:
        lines.append(line.rstrip())
        if marker and t_marker is None and marker in line:
            t_marker = time.perf_counter() - t0
            cpu_marker = _proc_cpu_s(proc.pid)
    rc = proc.wait()
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if rc != 0:
        log("\n".join(lines[-20:]))
        raise SystemExit(f"{' '.join(cmd)} exited with {rc}")
    done = next((ln for ln in lines if "done in" in ln), None)
    return {
        "to_marker_s": None if t_marker is None else round(t_marker, 2),
        "to_marker_cpu_s": None if cpu_marker is None else round(cpu_marker, 2),
        "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 2),
        "done_line": done,
        "loadavg_1min_after": round(os.getloadavg()[0], 2),
    }


def cli_part() -> dict:
    cmd = jaxgear_cmd() + ["simulate"]
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, JAXGEAR_CACHE_DIR=str(pathlib.Path(tmp) / "cache"))
        env.pop("JAXGEAR_CACHE", None)
        runs = {}
        for name in ("cold_cache", "warm_cache"):
            runs[name] = timed_command(cmd, tmp, env, marker="simulating")
            log("jaxgear simulate", name, runs[name])
    return {
        "command": "jaxgear simulate  (README's first command: 1 s of the UNSW paper case, "
        "npz and figure written), JAXGEAR_CACHE_DIR set to a fresh temporary directory",
        **runs,
    }


def dataset_part(sizes: list[int], duration: float, chunk: int) -> dict:
    out = {"duration_s": duration, "chunk": chunk, "sizes": sizes, "workers": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            rows = []
            for n in sizes:
                spec = pathlib.Path(tmp) / f"spec_{n}.toml"
                spec.write_text(SPEC.format(n=n, chunk=chunk, duration=duration))
                store = pathlib.Path(tmp) / f"store_{workers}_{n}.zarr"
                cmd = jaxgear_cmd() + ["dataset", str(spec), "--out", str(store)]
                cmd += ["--workers", str(workers), "--no-progress"]
                env = dict(os.environ, JAXGEAR_CACHE_DIR=str(pathlib.Path(tmp) / "cache"))
                row = {"samples": n, **timed_command(cmd, tmp, env)}
                shutil.rmtree(store, ignore_errors=True)
                log("jaxgear dataset --workers", workers, row)
                rows.append(row)
            d_n = rows[-1]["samples"] - rows[0]["samples"]
            d_wall = rows[-1]["wall_s"] - rows[0]["wall_s"]
            d_cpu = rows[-1]["cpu_s"] - rows[0]["cpu_s"]
            out["workers"][str(workers)] = {
                "runs": rows,
                "samples_per_wall_s": round(d_n / d_wall, 4) if d_wall > 0 else None,
                "cpu_s_per_sample": round(d_cpu / d_n, 3),
            }
    w1, w2 = out["workers"]["1"], out["workers"]["2"]
    if w1["samples_per_wall_s"] and w2["samples_per_wall_s"]:
        out["throughput_2_over_1"] = round(w2["samples_per_wall_s"] / w1["samples_per_wall_s"], 3)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", default="cli,dataset")
    ap.add_argument("--samples", default="4,20", help="the two dataset sizes")
    ap.add_argument("--dataset-duration", type=float, default=0.25)
    ap.add_argument("--chunk", type=int, default=2)
    a = ap.parse_args()
    parts = a.parts.split(",")
    doc = {
        "benchmark": "startup",
        "cpu_count": os.cpu_count(),
        "loadavg_1_5_15": [round(x, 2) for x in os.getloadavg()],
    }
    if "cli" in parts:
        doc["cli"] = cli_part()
    if "dataset" in parts:
        sizes = [int(s) for s in a.samples.split(",")]
        doc["dataset"] = dataset_part(sizes, a.dataset_duration, a.chunk)
    doc["loadavg_after"] = [round(x, 2) for x in os.getloadavg()]
    emit(doc)


if __name__ == "__main__":
    main()
