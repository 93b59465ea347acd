"""float32 against float64: does single precision reproduce the spectrum and fault lines?

Runs the UNSW paper case (``--duration`` s, default step, same slip seed) once in a
float64 process and once in a float32 process (``jax_enable_x64`` off; the library's
own default precision is untouched), then compares in float64:

- the Welch PSD (2048 points) over 1-20 kHz: max and median |difference| [dB];
- the squared-envelope-spectrum line levels (FTF, BPFO, BPFI, BSF, 2xBSF, dB above
  the local median, ``jaxgear.line_db``) in the band around the sensor's resonance,
  as ``benchmarks/fault_lines.py`` scores them;
- the run's success flags, and compile and run times of both.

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
    """Simulate in one precision and save the signal (runs in its own process)."""
    import jax

    jax.config.update("jax_enable_x64", bits == 64)
    import jax.numpy as jnp
    from perf_common import paper_rig

    from jaxgear._simulate import draw_slips, make_plan, static_equilibrium, trajectory

    rig = paper_rig(rig_name)
    plan, dt = make_plan(duration, FS, channels=(rig.sensor,))
    fn = jax.jit(lambda r, k: trajectory(r, k, jnp.asarray(dt), plan))
    t0 = time.perf_counter()
    compiled = fn.lower(rig, jax.random.key(0)).compile()
    compile_s = time.perf_counter() - t0
    # one run each; perf_forward.py times float64 properly
    t0, c0 = time.perf_counter(), time.process_time()
    acc, ok = jax.block_until_ready(compiled(rig, jax.random.key(0)))
    times = [time.perf_counter() - t0]
    cpu = time.process_time() - c0
    _, eq_ok = static_equilibrium(rig, draw_slips(rig, jax.random.key(0)))
    np.savez(
        out,
        accel=np.asarray(acc[:, 0]),
        meta=json.dumps(
            {
                "dtype": str(acc.dtype),
                "ok": bool(ok),
                "equilibrium_ok": bool(eq_ok),
                "finite": bool(np.all(np.isfinite(np.asarray(acc)))),
                "compile_s": round(compile_s, 2),
                "run_s_all": [round(t, 3) for t in times],
                "cpu_s": round(cpu, 3),
            }
        ),
    )


def line_levels(x, rig_name: str) -> dict:
    """SES line levels [dB] in the band around the sensor's resonance (float64)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxgear as jg
    from jaxgear._rig import resonance_hz

    base = jg.rig(rig_name)
    block = base.sensor.split(".")[0]
    fr = float(resonance_hz(base.blocks[block]))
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
    }
    emit(doc)


if __name__ == "__main__":
    main()
