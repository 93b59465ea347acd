"""Sensor modes and a background at the sensor, fitted jointly to record 97 DE in closed
form: can the pair reach issue 14's 2.5 dB with its parameters inside their bounds?

`background_feasibility.py` found a background alone stops at 2.81 dB, and the
post-filter modes alone (`fit_cwru_rig.py --post-modes 16,16`) reach 2.51 dB with 11 of
32 modes at a bound: where the pedestal that drives the modes is 24 dB below the
sensor (0.5-1 kHz), only the strongest, narrowest modes the bounds allow fill the
record. A background term needs no drive. This study fits both at once, in the PSD
domain (no model change), from one simulation of the shipped rig's structural stage
(`benchmarks/data/cwru_structural.toml`) without its DE modes::

    S(f) = L (S_rr + 2 Re(H C) + |H|^2 S_pp) + sum_j P_j b_j^2 / (a_j^2 + b_j^2)

with ``r`` the sensor DOF ``de.res_y``, ``p`` the pedestal ``de.ped_y``, ``C`` their
cross-spectrum ``E[R* P]`` and ``H`` the summed `jaxgear.mode_frf` of the modes (the
closed form of `identification.fit_modes`, its bounds [A]: f in the band's low edge to
1.3x its top, zeta 0.002-0.3, |gain| <= 1 / (2 zeta)); each background term a band-pass
resonance of white noise (`background_feasibility.py`; f 0.4-26 kHz, zeta 0.005-0.5).
Terms are added one at a time at the largest smoothed shortfall: a mode and a
background term are each tried there (a mode from the gain that closes the gap, both
signs) and the one that lowers the loss more is kept; then every parameter is refitted
by bounded least squares. Per step: which kind was added, the misfit on the fitted
seeds and on fresh seeds (the same parameters, a new simulation), and the parameters at
a bound.

    python benchmarks/background_modes_feasibility.py --data ../shared/data \
        --json docs/background_modes_feasibility.json
"""

from __future__ import annotations

import json
import math
import pathlib
import sys
import time

import numpy as np
import scipy.optimize
import scipy.signal
from background_feasibility import BAND, NPERSEG, record_97, study_args
from background_feasibility import F_BOUNDS as BG_F
from background_feasibility import ZETA_BOUNDS as BG_ZETA
from background_feasibility import background_shape as _bg

MODE_ZETA = (0.002, 0.3)
MODE_Q = 0.95  # |q| = |2 zeta gain| below 1: the base-driven oscillator's peak bound
TOL = 1e-3  # relative: a parameter this near a bound is at it


def _welch(x, y, fs):
    kw = dict(fs=fs, nperseg=NPERSEG, noverlap=NPERSEG // 2, window="hann")
    f, sxx = scipy.signal.welch(x, **kw)
    _, syy = scipy.signal.welch(y, **kw)
    _, c = scipy.signal.csd(x, y, **kw)
    return f, sxx, syy, c


def _frf(f, fk, zeta, gain):  # jaxgear.mode_frf in NumPy: g i b / (a + i b)
    w, wk = 2 * np.pi * f, 2 * np.pi * fk
    a, b = wk**2 - w**2, 2 * zeta * wk * w
    return gain * 1j * b / (a + 1j * b)


class Model:
    """Parameters: [log10 L x 10 (dB)] + per mode [log f, log zeta, q] + per background
    term [f, zeta, peak dB]; ``kinds`` lists "m" and "b" in parameter order."""

    def __init__(self, f, spec, meas_db, f_hi):
        self.f, self.spec, self.meas_db, self.f_hi = f, spec, meas_db, f_hi

    def db(self, theta, kinds, spec=None):
        srr, spp, c = spec or self.spec
        h = np.zeros_like(c)
        bg = np.zeros_like(srr)
        k = 1
        for kind in kinds:
            a, b, q = theta[k : k + 3]
            if kind == "m":
                zeta = math.exp(b)
                h = h + _frf(self.f, math.exp(a), zeta, q / (2 * zeta))
            else:
                bg = bg + 10 ** (q / 10) * _bg(self.f, a, b)
            k += 3
        s = 10 ** (theta[0] / 10) * (srr + 2 * np.real(h * c) + np.abs(h) ** 2 * spp) + bg
        return 10 * np.log10(np.maximum(s, 1e-300))

    def bounds(self, kinds):
        lo, hi = [-60.0], [60.0]
        for kind in kinds:
            if kind == "m":
                lo += [math.log(BAND[0]), math.log(MODE_ZETA[0]), -MODE_Q]
                hi += [math.log(min(1.3 * BAND[1], self.f_hi)), math.log(MODE_ZETA[1]), MODE_Q]
            else:
                lo += [BG_F[0], BG_ZETA[0], -400.0]
                hi += [BG_F[1], BG_ZETA[1], 400.0]
        return np.asarray(lo), np.asarray(hi)

    def solve(self, theta, kinds):
        lo, hi = self.bounds(kinds)
        scale = [10.0] + [s for kind in kinds for s in ((0.05, 0.5, 0.2) if kind == "m"
                                                        else (500.0, 0.05, 5.0))]  # fmt: skip
        res = scipy.optimize.least_squares(
            lambda t: self.db(t, kinds) - self.meas_db,
            np.clip(theta, lo + 1e-9, hi - 1e-9),
            bounds=(lo, hi),
            x_scale=np.asarray(scale),
            max_nfev=60 * len(theta),
        )
        return res.x, float(np.sqrt(np.mean(res.fun**2)))

    def at_bound(self, theta, kinds) -> list[str]:
        lo, hi = self.bounds(kinds)
        out = []
        for j, kind in enumerate(kinds):
            s = slice(1 + 3 * j, 4 + 3 * j)
            span = hi[s] - lo[s]
            near = (np.abs(theta[s] - lo[s]) < TOL * span) | (np.abs(hi[s] - theta[s]) < TOL * span)
            if near.any():
                out.append(f"{kind}{j}")
        return out


def main() -> None:
    a = study_args(__doc__, 20)
    import jaxgear as jg

    t0 = time.perf_counter()
    rec, rig = record_97(a.data)
    rig = jg.with_modes(rig, "de", {})
    kw = dict(fs=rec.fs, nperseg=NPERSEG, noverlap=NPERSEG // 2, window="hann")
    f, s_meas = scipy.signal.welch(rec.accel, **kw)
    m = (f >= BAND[0]) & (f <= BAND[1])

    def spectra(seed0):
        parts = []
        for s in range(a.seeds):
            sig = jg.simulate(rig, duration=a.duration, fs=rec.fs, dt=a.dt, seed=seed0 + s,
                              channels=("de.ped_y",))  # fmt: skip
            parts.append(_welch(sig.channels["de.res_y"], sig.channels["de.ped_y"], rec.fs)[1:])
        srr, spp, c = (np.mean([p[i] for p in parts], axis=0)[m] for i in range(3))
        return srr, spp, c

    fit_spec, fresh_spec = spectra(0), spectra(1000)
    sim_s = time.perf_counter() - t0
    print(f"simulated {2 * a.seeds} x {a.duration:g} s in {sim_s:.0f} s", file=sys.stderr)
    meas_db = 10 * np.log10(s_meas[m])
    model = Model(f[m], fit_spec, meas_db, 0.49 * rec.fs)
    kinds: list[str] = []
    theta, rms = model.solve(np.array([0.0]), kinds)
    rows = []

    def record(added):
        fresh = model.db(theta, kinds, fresh_spec) - meas_db
        bound = model.at_bound(theta, kinds)
        rows.append({"terms": len(kinds), "added": added, "modes": kinds.count("m"),
                     "background": kinds.count("b"), "rms_db_fit_seeds": round(rms, 3),
                     "rms_db_fresh_seeds": round(float(np.sqrt(np.mean(fresh**2))), 3),
                     "level_db": round(float(theta[0]), 2), "at_bound": bound})  # fmt: skip
        print(f"{len(kinds):2d} terms ({kinds.count('m')} modes, {kinds.count('b')} background; "
              f"+{added}): {rms:.2f} dB, fresh {rows[-1]['rms_db_fresh_seeds']:.2f} dB, "
              f"{len(bound)} at a bound", file=sys.stderr)  # fmt: skip

    record("-")
    while len(kinds) < a.max_terms:
        gap = np.convolve(meas_db - model.db(theta, kinds), np.ones(5) / 5, mode="same")
        i = int(np.argmax(gap))
        fi = float(model.f[i])
        lin_gap = 10 ** (meas_db[i] / 10) - 10 ** (model.db(theta, kinds)[i] / 10)
        tries = []
        # a background term closing the gap there
        bg0 = np.concatenate([theta, [fi, 0.05, 10 * math.log10(max(lin_gap, 1e-300))]])
        tries.append(("b", *model.solve(bg0, [*kinds, "b"])))
        # a mode there, its gain closing the gap through the pedestal, either sign
        p_ped = 10 ** (theta[0] / 10) * float(fit_spec[1][i])
        q = float(np.clip(2 * 0.02 * math.sqrt(max(lin_gap, 0) / max(p_ped, 1e-300)), 0, MODE_Q))
        for sign in (1, -1):
            m0 = np.concatenate([theta, [math.log(fi), math.log(0.02), sign * q]])
            tries.append(("m", *model.solve(m0, [*kinds, "m"])))
        kind, th, r = min(tries, key=lambda t: t[2])
        if r >= rms - 1e-3:  # no term helps any more
            break
        kinds.append(kind)
        theta, rms = th, r
        record(kind)
    out = {
        "benchmark": "background_modes_feasibility",
        "record": "normal_0_97 DE",
        "band_hz": list(BAND),
        "nperseg": NPERSEG,
        "rig": "benchmarks/data/cwru_structural.toml (cwru fitted=True until stop 31) without "
        "its DE modes, at the record's speed",
        "seeds": a.seeds, "duration_s": a.duration, "dt": a.dt,
        "bounds": {"mode_zeta": MODE_ZETA, "mode_q": MODE_Q, "background_freq_hz": BG_F,
                   "background_zeta": BG_ZETA},
        "simulate_s": round(sim_s, 1),
        "wall_s": round(time.perf_counter() - t0, 1),
        "rows": rows,
        "final": {"kinds": kinds, "theta": [float(v) for v in theta]},
    }  # fmt: skip
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps({r["terms"]: (r["rms_db_fresh_seeds"], len(r["at_bound"])) for r in rows}))


if __name__ == "__main__":
    main()
