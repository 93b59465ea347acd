"""Step-size convergence study for the default integration step.

For each faulty CWRU case, simulate with steps dt, dt/2, ... (same slip seed) and
report, for each halving, the largest change of the smoothed 0..fs/2 PSD [dB] and
whether the strongest envelope line moved. Prints JSON.

    python benchmarks/convergence.py [--duration 0.25] [--fs 48000]
"""

from __future__ import annotations

import argparse
import json

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxgear as jg  # noqa: E402
from jaxgear._simulate import make_plan, run  # noqa: E402
from jaxgear._spectra import squared_envelope_spectrum, welch_psd  # noqa: E402


def smoothed_db(x, fs):
    f, p = welch_psd(x, fs, nperseg=2048)
    db = 10 * np.log10(np.asarray(p) + 1e-300)
    kernel = np.ones(5) / 5
    return f, np.convolve(db, kernel, mode="same")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=0.25)
    ap.add_argument("--fs", type=float, default=48000.0)
    ap.add_argument("--dts", default="4e-6,2e-6,1e-6,5e-7")
    ap.add_argument("--rig", default="cwru")
    a = ap.parse_args()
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
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
