"""Would a background that does not pass through the bearing let the shipped CWRU rig
match the healthy record 97? A closed-form feasibility study (issue 14), no model change.

The structural stage of the shipped rig (`benchmarks/data/cwru_structural.toml`, the
shipped rig until stop 31, which had no background: the study that led to it) renders
all of a sensor's power as
the bearing's random force passed through the rig's structure. Much of a real rig's
healthy vibration comes from elsewhere (motor, coupling, dynamometer, electrical
pick-up) and reaches the accelerometer by other paths. This script asks, in the PSD
domain only, how far such a background would take the 97 DE misfit::

    S_model(f) = L * S_rig(f) + sum_j P_j * b_j^2 / (a_j^2 + b_j^2),
    a_j = w_j^2 - w^2,  b_j = 2 zeta_j w_j w

``S_rig`` is the shipped rig's simulated DE PSD (mean over slip seeds 0..K-1; the
excitation level scaled by ``L``, fitted), each background term a band-pass resonance
of peak ``P_j`` at ``f_j`` with damping ratio ``zeta_j`` (the shape of
`jaxgear.mode_frf`'s |H|^2), driven by independent white noise (terms add in power).
Terms are added one at a time where the smoothed shortfall ``measured - model`` [dB]
is largest, then every parameter is refitted by bounded least squares on the log-PSD
residuals (`scipy.optimize.least_squares`): the peak-picking start of `fit_modes`.
Bounds [A]: f_j in 0.4-26 kHz, zeta_j in 0.005-0.5, P_j and L free in log.

Reported per number of terms: the misfit on the fitted seeds and on fresh seeds
(1000..1000+K-1: the same model, a new simulation), the terms at a bound, the fitted
level L [dB] and the share of the band's measured power the background carries. No
rig is written; a model that carries a background is a change this study only scopes.

    python benchmarks/background_feasibility.py --data ../shared/data \
        --json docs/background_feasibility.json
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
import time

import numpy as np
import scipy.optimize
import scipy.signal

BAND = (500.0, 20000.0)
NPERSEG = 1024
F_BOUNDS = (400.0, 26000.0)
ZETA_BOUNDS = (0.005, 0.5)


def _psd(x, fs):
    f, p = scipy.signal.welch(np.asarray(x, dtype=float), fs, window="hann", nperseg=NPERSEG,
                              noverlap=NPERSEG // 2, axis=-1)  # fmt: skip
    return f, p.reshape(-1, p.shape[-1]).mean(axis=0)


def background_shape(f, fj, zeta):
    """One background term's shape: a band-pass resonance's |H|^2, 1 at ``fj``."""
    w, wj = 2 * np.pi * f, 2 * np.pi * fj
    a, b = wj**2 - w**2, 2 * zeta * wj * w
    return b**2 / (a**2 + b**2)


def _model_db(theta, f, s_rig, k):
    lin = 10 ** (theta[0] / 10) * s_rig
    for j in range(k):
        fj, zj, pj = theta[1 + 3 * j : 4 + 3 * j]
        lin = lin + 10 ** (pj / 10) * background_shape(f, fj, zj)
    return 10 * np.log10(np.maximum(lin, 1e-300))


def _background_share(theta, f, s_meas, k):
    bg = sum(10 ** (theta[3 + 3 * j] / 10) * background_shape(f, *theta[1 + 3 * j : 3 + 3 * j])
             for j in range(k))  # fmt: skip
    return float(np.sum(np.minimum(bg, s_meas)) / np.sum(s_meas)) if k else 0.0


def fit_background(f, s_rig, s_meas_db, max_terms: int):
    """Greedy terms plus a joint bounded refit after each (module notes). Returns the
    parameter vector after each number of terms 0..max_terms."""
    lo_f = [F_BOUNDS[0], ZETA_BOUNDS[0], -400.0]
    hi_f = [F_BOUNDS[1], ZETA_BOUNDS[1], 400.0]
    theta = np.array([0.0])
    out = []

    def solve(th, k):
        lo = np.array([-60.0] + lo_f * k)
        hi = np.array([60.0] + hi_f * k)
        res = scipy.optimize.least_squares(
            lambda t: _model_db(t, f, s_rig, k) - s_meas_db, np.clip(th, lo, hi), bounds=(lo, hi),
            x_scale=np.array([10.0] + [1000.0, 0.05, 10.0] * k), max_nfev=400 * (1 + 3 * k),
        )  # fmt: skip
        return res.x

    theta = solve(theta, 0)
    out.append(theta.copy())
    for k in range(1, max_terms + 1):
        gap = s_meas_db - _model_db(theta, f, s_rig, k - 1)
        smooth = np.convolve(gap, np.ones(5) / 5, mode="same")
        i = int(np.argmax(smooth))
        # the term that closes the gap at its peak: P = S_meas - model (linear)
        need = 10 ** (s_meas_db[i] / 10) - 10 ** (_model_db(theta, f, s_rig, k - 1)[i] / 10)
        start = [float(f[i]), 0.05, 10 * math.log10(max(need, 1e-300))]
        theta = solve(np.concatenate([theta, start]), k)
        out.append(theta.copy())
    return out


def study_args(doc: str, max_terms: int) -> argparse.Namespace:
    """The options both background studies take."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--data", default="../shared/data")
    ap.add_argument("--seeds", type=int, default=4, help="slip seeds per PSD (fit and fresh)")
    ap.add_argument("--duration", type=float, default=0.5, help="s simulated per seed")
    ap.add_argument("--dt", type=float, default=6e-6)
    ap.add_argument("--max-terms", type=int, default=max_terms)
    ap.add_argument("--json", default=None)
    return ap.parse_args()


def record_97(data):
    """Record 97's DE channel and the structural stage of the shipped rig at its speed."""
    import jaxgear as jg

    rec = jg.load_recording(pathlib.Path(data) / "cwru" / "normal_0_97.mat", channel="DE")
    structural = pathlib.Path(__file__).parent / "data" / "cwru_structural.toml"
    rig = jg.load_config(structural.read_text())
    return rec, jg.set_path(rig, "operating.shaft_hz", float(rec.shaft_hz))


def main() -> None:
    a = study_args(__doc__, 12)
    import jaxgear as jg

    t0 = time.perf_counter()
    rec, rig = record_97(a.data)
    f, s_meas = _psd(rec.accel, rec.fs)
    m = (f >= BAND[0]) & (f <= BAND[1])

    def rig_psd(seed0):
        sims = [jg.simulate(rig, duration=a.duration, fs=rec.fs, dt=a.dt, seed=seed0 + s).accel
                for s in range(a.seeds)]  # fmt: skip
        return _psd(np.stack(sims), rec.fs)[1]

    s_fit, s_fresh = rig_psd(0), rig_psd(1000)
    sim_s = time.perf_counter() - t0
    print(f"simulated {2 * a.seeds} x {a.duration:g} s in {sim_s:.0f} s", file=sys.stderr)
    fm, meas_db = f[m], 10 * np.log10(s_meas[m])
    rows = []
    for k, theta in enumerate(fit_background(fm, s_fit[m], meas_db, a.max_terms)):
        rms = float(np.sqrt(np.mean((_model_db(theta, fm, s_fit[m], k) - meas_db) ** 2)))
        fresh = float(np.sqrt(np.mean((_model_db(theta, fm, s_fresh[m], k) - meas_db) ** 2)))
        terms = [{"freq_hz": round(float(theta[1 + 3 * j]), 1),
                  "zeta": round(float(theta[2 + 3 * j]), 4),
                  "peak_db": round(float(theta[3 + 3 * j]), 2)} for j in range(k)]  # fmt: skip
        at_bound = sum(
            1 for t in terms
            if min(abs(t["freq_hz"] - b) for b in F_BOUNDS) < 1.0
            or min(abs(t["zeta"] - b) for b in ZETA_BOUNDS) < 1e-4
        )  # fmt: skip
        row = {"terms": k, "rms_db_fit_seeds": round(rms, 3), "rms_db_fresh_seeds": round(fresh, 3),
               "level_db": round(float(theta[0]), 2), "at_bound": at_bound,
               "background_power_share": round(_background_share(theta, fm, s_meas[m], k), 3),
               "background": terms}  # fmt: skip
        rows.append(row)
        print(f"{k:2d} terms: {rms:.2f} dB (fresh seeds {fresh:.2f}), level {theta[0]:+.1f} dB, "
              f"{at_bound} at a bound, background {row['background_power_share']:.0%} of the "
              "band's power", file=sys.stderr)  # fmt: skip
    out = {
        "benchmark": "background_feasibility",
        "record": "normal_0_97 DE",
        "band_hz": list(BAND),
        "nperseg": NPERSEG,
        "resolution_hz": rec.fs / NPERSEG,
        "rig": "benchmarks/data/cwru_structural.toml (cwru fitted=True until stop 31), at "
        "the record's speed",
        "seeds": a.seeds,
        "duration_s": a.duration,
        "dt": a.dt,
        "bounds": {"freq_hz": F_BOUNDS, "zeta": ZETA_BOUNDS},
        "simulate_s": round(sim_s, 1),
        "rows": rows,
    }
    text = json.dumps(out, indent=1)
    if a.json:
        pathlib.Path(a.json).write_text(text + "\n")
    print(json.dumps({r["terms"]: r["rms_db_fresh_seeds"] for r in rows}))


if __name__ == "__main__":
    main()
