"""Shared by the identification tests: CI sizes, the issue's tolerances, perturbed
starts and the recovery check (not a test module)."""

from __future__ import annotations

import numpy as np

import identification as idf
import jaxgear as jg
from jaxgear._params import get_path

FS = 48000.0
BAND = (500.0, 20000.0)
NPERSEG = 512
DUR, SEEDS = 0.1, 4  # simulated seconds per seed, seeds per step (CI-sized)
# CI-sized step, used for the "measured" signal and the fit alike: at 5.2 us the
# healthy-with-excitation PSD in the band is within 0.01 dB of the default step's
# (measured on 0.2 s, CWRU and UNSW), at a third of the cost.
DT = 6e-6
TOL = {"stiffness": 0.03, "damping": 0.10, "other": 0.10}  # the criteria


def _perturbed(rig, paths, seed):
    """Starting values: each true value times a random factor in [0.5, 2]."""
    rng = np.random.default_rng(seed)
    true = np.array([float(np.asarray(get_path(rig, p))) for p in paths])
    return true, true * np.exp(rng.uniform(np.log(0.5), np.log(2.0), len(paths)))


def recovery_case(rig, paths, *, fs, duration, seed, noise_seed, perturb_seed):
    """A synthetic recovery problem: the "measured" signal simulated from ``rig`` (the
    truth, sensor noise 1e-3), its target, the parameter space of ``paths``, the true
    values and a perturbed start. Returns (target, space, true, start)."""
    sig = jg.simulate(
        rig, duration=duration, fs=fs, dt=DT, seed=seed, noise_std=1e-3, noise_seed=noise_seed
    )
    target = idf.make_target(sig.accel, fs, band=BAND, nperseg=NPERSEG, noise_std=1e-3)
    space = idf.param_space(rig, paths)
    true, start = _perturbed(rig, paths, seed=perturb_seed)
    return target, space, true, start


def _check_recovery(res, true):
    """Every parameter the data constrain to the precision asked (reported std below half
    the tolerance: the tolerance is 2 sigma) is recovered within the tolerance; returns
    their paths."""
    ident = []
    for i, p in enumerate(res.paths):
        tol = TOL[idf._space.kind_of(p)]
        if res.rel_std[i] < tol / 2:
            ident.append(p)
            err = abs(res.fitted[i] / true[i] - 1)
            assert err < tol, (p, res.fitted[i] / true[i], res.rel_std[i])
    return set(ident)
