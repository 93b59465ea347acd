"""Diagnostics routes and family logic on synthetic spectra and signals of known content:
which family a comb of lines belongs to when it lies near two families' lines."""

import numpy as np

import jaxgear as jg
from jaxgear.diagnostics._evidence import explained_combs, family_scores, measure

SHAFT = 29.93


def _ses(lines_db, seed=0, df=0.1, top=1500.0):
    """A synthetic SES: a Rayleigh floor (median about 1) and lines {Hz: dB above it}."""
    rng = np.random.default_rng(seed)
    f = np.arange(0.0, top, df)
    s = rng.rayleigh(1.0 / np.sqrt(2 * np.log(2)), f.size)
    for hz, db in lines_db.items():
        s[int(round(hz / df))] = 10 ** (db / 20)
    return f, s


def _ff():
    ff = jg.fault_frequencies(jg.bearing("skf6205"), SHAFT).as_dict()
    return {k: float(v) for k, v in ff.items()}


def test_an_alternating_outer_series_is_not_an_inner_one():
    # CWRU 197-like: an outer-race comb at BPFO with its strongest lines at 1.5, 3 and
    # 4.5 BPFO (0.7 % from BPFI and its multiples) and shaft sidebands beside 1.5 BPFO
    ff = _ff()
    bpfo = ff["bpfo"] * 1.0006
    f, s = _ses({bpfo: 14, 2 * bpfo: 11, 1.5 * bpfo: 23, 3 * bpfo: 15, 4.5 * bpfo: 19,
                 1.5 * bpfo - SHAFT: 12, 1.5 * bpfo + SHAFT: 13})  # fmt: skip
    lines = measure(f, s, ff, SHAFT)
    assert explained_combs(lines, ff, f[1]) == {"inner": "outer"}
    assert all(v.get("explained_by") == "outer" for v in lines.values()
               if v.get("family") == "inner")  # fmt: skip
    scores = family_scores(lines)
    assert max(scores, key=scores.get) == "outer" and scores["inner"] == 0.0, scores


def test_an_inner_series_below_kinematics_stays_inner():
    # CWRU 105-like: an inner-race comb 0.25 % below BPFI, nearer BPFI than 1.5 BPFO,
    # and weak lines near BPFO whose 1.5x falls within a line's tolerance of it
    ff = _ff()
    bpfi = ff["bpfi"] * 0.9975
    lines_db = {h * bpfi: db for h, db in ((1, 47), (2, 42), (3, 38))}
    lines_db |= {bpfi - SHAFT: 28, bpfi + SHAFT: 27}
    lines_db |= {ff["bpfo"] * 1.0023: 11, 2 * ff["bpfo"] * 1.0023: 12}
    f, s = _ses(lines_db, seed=1)
    lines = measure(f, s, ff, SHAFT)
    assert "inner" not in explained_combs(lines, ff, f[1])
    scores = family_scores(lines)
    assert max(scores, key=scores.get) == "inner" and scores["inner"] > 30, scores


def test_a_true_inner_series_is_never_explained_by_noise():
    # no outer comb at all (noise near BPFO): an inner series is the inner family's
    ff = _ff()
    f, s = _ses({h * ff["bpfi"]: 20 for h in (1, 2, 3)}, seed=2)
    lines = measure(f, s, ff, SHAFT)
    assert explained_combs(lines, ff, f[1]) == {}
    assert max(family_scores(lines), key=family_scores(lines).get) == "inner"
