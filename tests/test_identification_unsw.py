"""Synthetic recovery on the 34-DOF UNSW gearbox (apart from `test_identification.py`
so that the two test processes can run them side by side: each is minutes of compile).

Oracle: known parameters; the "measured" signal is simulated from them with other
slip and noise seeds, and the fit starts from each parameter perturbed by a random
factor in [0.5, 2].
"""

from __future__ import annotations

from fit_support import DT, DUR, _check_recovery, recovery_case

import identification as idf
import jaxgear as jg
from identification import with_excitation


def test_lm_recovers_known_unsw_parameters():
    """The 34-DOF gearbox: the sensor block's resonator, a casing mode and the level."""
    fs = 50000.0
    rig = with_excitation(jg.rig("unsw"), 20000.0, 1e-2)
    paths = [
        "blocks.out_a.res_k",
        "blocks.out_a.res_c",
        "links.casing_1_ground.k",
        "operating.force_psd",
    ]
    target, space, true, start = recovery_case(
        rig, paths, fs=fs, duration=0.5, seed=202, noise_seed=3, perturb_seed=8
    )
    res = idf.fit(
        rig,
        target,
        space=space,
        start=start,
        method="lm",
        steps=6,
        duration=DUR,
        dt=DT,
        seeds=2,  # the gearbox costs twice the CWRU rig per step
        progress=False,
    )
    ident = _check_recovery(res, true)
    assert {"blocks.out_a.res_k", "operating.force_psd"} <= ident
    assert res.final_loss < 0.2 * res.initial_loss
