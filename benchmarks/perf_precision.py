"""float32 against float64: does single precision reproduce the spectrum and fault lines?

Runs the UNSW paper case (``--duration`` s, default step, same slip seed) with
``jaxgear.simulate(..., precision="float64")`` in one process and ``"float32"`` in
another (each call twice: the first compiles, the second is timed), with jaxgear's XLA
loop setting, then compares in float64:

- the Welch PSD (2048 points) over 1-20 kHz: max and median |difference| [dB];
- the squared-envelope-spectrum line levels (FTF, BPFO, BPFI, BSF, 2xBSF, dB above
  the local median, ``jaxgear.line_db``) in the band around the sensor's resonance,
  as ``benchmarks/fault_lines.py`` scores them;
- the run's success (``simulate`` raises otherwise), first-call (compile + run) and
  run times of both, and their ratio (CPU time).

Verdict: float32 passes if the max PSD difference and every line difference are
within 0.5 dB.

    python benchmarks/perf_precision.py [--duration 1.0] [--rig unsw]
"""

from __future__ import annotations

import argparse
import json
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np
from perf_common import BAND, FS, emit, log, psd_db

LINES = ("ftf", "bpfo", "bpfi", "bsf", "2xbsf")
TOLERANCE_DB = 0.5


def worker(bits: int, duration: float, rig_name: str, out: str) -> None:
    """Simulate in one precision with the public API and save the signal (runs in its
    own process): ``jaxgear.simulate(..., precision=...)`` twice, the first call
    compiling, the second timed (CPU and wall)."""
    import jaxgear as jg

    jg.use_recommended_xla_flags()  # before JAX's first computation
    from perf_common import paper_rig

    rig = paper_rig(rig_name)
    precision = f"float{bits}"
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        jg.simulate(rig, duration=duration, fs=FS, seed=0, precision=precision)
    except jg.SimulationError as e:  # recorded, not raised: the suite goes on
        np.savez(out, accel=np.zeros(0), meta=json.dumps({"ok": False, "error": str(e)}))
        return
    first_s, first_cpu = time.perf_counter() - t0, time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    sig = jg.simulate(rig, duration=duration, fs=FS, seed=0, precision=precision)
    run_s, cpu = time.perf_counter() - t0, time.process_time() - c0
    np.savez(
        out,
        accel=np.asarray(sig.accel),
        meta=json.dumps(
            {
                "api": f'jaxgear.simulate(rig, duration={duration}, precision="{precision}")',
                "ok": True,  # simulate raises SimulationError otherwise
                "finite": bool(np.all(np.isfinite(sig.accel))),
                "first_call_s": round(first_s, 2),
                "first_call_cpu_s": round(first_cpu, 2),
                "run_s_all": [round(run_s, 3)],
                "cpu_s": round(cpu, 3),
            }
        ),
    )


def line_levels(x, rig_name: str) -> dict:
    """SES line levels [dB] in the band around the sensor's resonance (float64)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxgear as jg

    base = jg.rig(rig_name)
    block = base.sensor.split(".")[0]
    b = base.blocks[block]
    fr = float(np.sqrt(b.res_k / b.res_mass) / (2 * np.pi))  # the sensor's resonance
    band = (0.8 * fr, min(1.2 * fr, 0.45 * FS))
    freqs = jg.fault_frequencies(base.blocks[block].geometry, base.operating.shaft_hz).as_dict()
    f, s = jg.squared_envelope_spectrum(np.asarray(x, dtype=float), FS, band)
    return {k: jg.line_db(f, np.asarray(s), freqs[k])[0] for k in LINES}, band


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--rig", default="unsw")
    ap.add_argument("--worker", type=int, choices=(32, 64), help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        worker(a.worker, a.duration, a.rig, a.out)
        return
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for bits in (64, 32):
            out = str(pathlib.Path(tmp) / f"f{bits}.npz")
            cmd = [sys.executable, __file__, "--worker", str(bits), "--out", out]
            cmd += ["--duration", str(a.duration), "--rig", a.rig]
            log("precision worker", bits)
            subprocess.run(cmd, check=True, cwd=pathlib.Path(__file__).parent)
            with np.load(out) as z:
                runs[bits] = (z["accel"].astype(float), json.loads(str(z["meta"])))
    failed = [b for b in (64, 32) if not runs[b][1]["ok"]]
    if failed:
        emit(
            {
                "benchmark": "precision",
                "rig": a.rig,
                "duration_s": a.duration,
                "float64": runs[64][1],
                "float32": runs[32][1],
                "psd": {"max_abs_diff_db": None},
                "lines": {"abs_diff_db": None},
                "float32_within_tolerance": False,
                "failed": [f"float{b}" for b in failed],
            }
        )
        return
    x64, x32 = runs[64][0], runs[32][0]
    nper = 2048
    _, p64 = psd_db(x64, FS, BAND, nper)
    _, p32 = psd_db(x32, FS, BAND, nper)
    d = np.abs(p32 - p64)
    l64, ses_band = line_levels(x64, a.rig)
    l32, _ = line_levels(x32, a.rig)
    line_diff = {k: round(abs(l32[k] - l64[k]), 3) for k in LINES}
    # a NaN level (a record too short for the line's median window) fails the check
    passes = bool(d.max() <= TOLERANCE_DB and all(v <= TOLERANCE_DB for v in line_diff.values()))
    line_diff = {k: None if np.isnan(v) else v for k, v in line_diff.items()}
    l32 = {k: None if np.isnan(v) else v for k, v in l32.items()}
    l64 = {k: None if np.isnan(v) else v for k, v in l64.items()}
    doc = {
        "benchmark": "precision",
        "rig": a.rig,
        "duration_s": a.duration,
        "float64": runs[64][1],
        "float32": runs[32][1],
        "psd": {
            "band_hz": BAND,
            "nperseg": nper,
            "max_abs_diff_db": round(float(d.max()), 4),
            "median_abs_diff_db": round(float(np.median(d)), 5),
            "freq_of_max_hz": float(psd_db(x64, FS, BAND, nper)[0][int(d.argmax())]),
        },
        "time_rel_rms_diff": float(np.sqrt(np.mean((x32 - x64) ** 2) / np.mean(x64**2))),
        "lines": {
            "ses_band_hz": ses_band,
            "float64_db": {k: v if v is None else round(v, 2) for k, v in l64.items()},
            "float32_db": {k: v if v is None else round(v, 2) for k, v in l32.items()},
            "abs_diff_db": line_diff,
        },
        "tolerance_db": TOLERANCE_DB,
        "float32_within_tolerance": passes,
        "time_ratio_float32_over_float64_cpu": round(
            runs[32][1]["cpu_s"] / runs[64][1]["cpu_s"], 3
        ),
        "time_ratio_float32_over_float64_wall": round(
            runs[32][1]["run_s_all"][0] / runs[64][1]["run_s_all"][0], 3
        ),
    }
    emit(doc)


if __name__ == "__main__":
    main()
