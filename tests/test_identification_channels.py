"""Fits to several channels of one record (issue 14 item 3): the CWRU drive-end and
fan-end accelerometers, each read at its own block's sensor, from one simulation.

Oracle: known parameters. The "measured" two-channel record is simulated from the true
rig (other slip and noise seeds); the fit starts from each parameter perturbed by a
random factor in [0.5, 2]. The fan-end sensor resonance (fe.res_k) is identified
only if the fit reads the fan-end channel at its own sensor. CI-sized (short
simulations, 2 parameters besides the excitation level).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from fit_support import BAND, DT, FS, NPERSEG, TOL, _perturbed

import identification as idf
import jaxgear as jg
from identification import with_excitation

DUR, SEEDS = 0.05, 2
PATHS = ["blocks.de.res_k", "blocks.fe.res_k", "operating.force_psd"]


@pytest.fixture(scope="module")
def two_channels():
    """The true rig, its DE and FE targets, the space and a perturbed start."""
    rig = with_excitation(jg.rig("cwru"), 20000.0, 1e-4)
    sig = jg.simulate(
        rig,
        duration=0.5,
        fs=FS,
        dt=DT,
        seed=11,
        noise_std=1e-3,
        noise_seed=5,
        channels=("fe.res_y",),
    )
    t_de, t_fe = (
        idf.make_target(
            np.asarray(sig.channels[c]), FS, band=BAND, nperseg=NPERSEG, noise_std=1e-3, channel=c
        )
        for c in ("de.res_y", "fe.res_y")
    )
    true, start = _perturbed(rig, PATHS, seed=4)
    return rig, t_de, t_fe, idf.param_space(rig, PATHS), true, start


def _fit(rig, targets, space, start):
    return idf.fit(
        rig, targets, space=space, start=start, duration=DUR, seeds=SEEDS, dt=DT, progress=False
    )


def test_two_channel_fit_recovers_both_sensor_resonances(two_channels):
    rig, t_de, t_fe, space, true, start = two_channels
    both = _fit(rig, [(t_de, t_fe)], space, start)
    assert both.converged, both.message
    i_fe = both.paths.index("blocks.fe.res_k")
    for i, p in enumerate(both.paths):  # every parameter within the tolerance
        tol = TOL[idf._space.kind_of(p)] if p.startswith("blocks") else TOL["other"]
        assert abs(both.fitted[i] / true[i] - 1) < tol, (p, both.fitted[i] / true[i])
    assert both.status[i_fe] == "identified", both.status_reason[i_fe]
    # per-channel losses are reported, and they add up to the record's
    rl = both.record_losses
    assert rl["channels"] == [["de.res_y", "fe.res_y"]]
    assert sum(rl["channel_final"][0]) == pytest.approx(rl["final"][0], rel=1e-9)
    rep = json.loads(json.dumps(both.report()))
    assert set(rep["records"][0]["channels"]) == {"de.res_y", "fe.res_y"}
    print("two channels:", both.message, dict(zip(both.paths, both.rel_std)))


def test_channel_errors_are_named(two_channels):
    rig, t_de, t_fe, space, _, start = two_channels
    x = np.random.default_rng(0).normal(size=48000)
    bad = idf.make_target(x, FS, band=BAND, nperseg=NPERSEG, channel="nowhere.res_y")
    with pytest.raises(jg.ParameterError, match="not a DOF"):
        _fit(rig, [(t_de, bad)], space, start)
    with pytest.raises(jg.ParameterError, match="same channel"):
        _fit(rig, [(t_de, t_de)], space, start)
    with pytest.raises(jg.ParameterError, match="tuple of them"):
        _fit(rig, [()], space, start)
    slow = idf.make_target(x[::2], FS / 2, band=(500.0, 10000.0), nperseg=256, channel="fe.res_y")
    with pytest.raises(jg.ParameterError, match="one sample rate"):
        _fit(rig, [(t_de, slow)], space, start)
