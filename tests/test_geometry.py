"""Bearing geometry, validation, Hertz kb, and kinematics against published tables."""

import math

import numpy as np
import pytest
import scipy.optimize
import scipy.special

import jaxgear as jg
from jaxgear._physics.geometry import hertz_kb


@pytest.mark.parametrize(
    "ratio, expected",
    [("bpfo", 3.5848), ("bpfi", 5.4152), ("ftf", 0.39828), ("2xbsf", 4.7135)],
)
def test_cwru_multipliers(ratio, expected):
    # CWRU bearing table multipliers for the SKF 6205 (data README)
    f = jg.fault_frequencies(jg.bearing("skf6205"), 1.0).as_dict()
    assert f[ratio] == pytest.approx(expected, rel=2e-4)


def test_unsw_frequencies():
    # MODEL.md s1 [D]: BPFI 71.1, BPFO 48.9, FTF 4.08, BSF 26.1, 2xBSF 52.2 Hz at 10 Hz
    f = jg.fault_frequencies(jg.bearing("koyo1205"), 10.0).as_dict()
    for key, value in [
        ("bpfi", 71.1),
        ("bpfo", 48.9),
        ("ftf", 4.08),
        ("bsf", 26.1),
        ("2xbsf", 52.2),
    ]:
        assert f[key] == pytest.approx(value, abs=0.051), key


def test_mfpt_frequencies():
    # data README: BPFO 81.12, BPFI 118.88, BSF 63.86, FTF 10.14 Hz at 25 Hz
    f = jg.fault_frequencies(jg.bearing("mfpt"), 25.0).as_dict()
    for key, value in [("bpfo", 81.12), ("bpfi", 118.88), ("bsf", 63.86), ("ftf", 10.14)]:
        assert f[key] == pytest.approx(value, abs=0.02), key


def test_catalogue_has_required_bearings():
    assert {"koyo1205", "skf6205", "skf6203", "mfpt"} <= set(jg.catalogue())
    with pytest.raises(jg.ParameterError, match="unknown bearing"):
        jg.bearing("nope")


@pytest.mark.parametrize(
    "change, name",
    [
        (dict(d_ball=0.05), "d_ball"),  # D_b >= D_p
        (dict(d_ball=-1e-3), "d_ball"),
        (dict(d_pitch=float("nan")), "d_pitch"),
        (dict(kb=0.0), "kb"),
        (dict(n_balls=2), "n_balls"),
        (dict(n_balls=40), "do not fit"),
    ],
)
def test_geometry_validation_names_parameter(change, name):
    import dataclasses

    with pytest.raises(jg.ParameterError, match=name):
        dataclasses.replace(jg.bearing("skf6205"), **change)


def test_fault_wider_than_ball_is_rejected():
    r = jg.with_fault(jg.rig("cwru"), "de", jg.fault("outer", 9e-3))
    with pytest.raises(jg.ParameterError, match="narrower than the ball"):
        jg.simulate(r, duration=0.01)


def _exact_hertz_compliance(inv_rx, inv_ry, youngs=2.08e11, poisson=0.3):
    """delta / Q^(2/3) from the exact Hertz solution (elliptic integrals, scipy)."""
    e_eff = youngs / (1 - poisson**2)
    big, small = max(inv_rx, inv_ry), min(inv_rx, inv_ry)
    f_rho = (big - small) / (big + small)  # curvature difference

    def eq(kappa):  # Harris: F(rho) = [(k^2+1)E - 2K] / [(k^2-1)E],  m = 1 - 1/k^2
        m = 1 - 1 / kappa**2
        e, k = scipy.special.ellipe(m), scipy.special.ellipk(m)
        return ((kappa**2 + 1) * e - 2 * k) / ((kappa**2 - 1) * e) - f_rho

    kappa = scipy.optimize.brentq(eq, 1.0001, 100.0)
    m = 1 - 1 / kappa**2
    e, k = scipy.special.ellipe(m), scipy.special.ellipk(m)
    r = 1 / (inv_rx + inv_ry)
    return k * (9 / (2 * e * r) / (math.pi * kappa * e_eff) ** 2) ** (1 / 3)


@pytest.mark.parametrize("name", ["skf6205", "skf6203", "mfpt"])
def test_hertz_kb_matches_exact_elliptic_solution(name):
    g = jg.bearing(name)
    db, dp = float(g.d_ball), float(g.d_pitch)
    gamma = db / dp
    inner = _exact_hertz_compliance(
        2 / db + 2 * gamma / (db * (1 - gamma)), 2 / db - 1 / (0.52 * db)
    )
    outer = _exact_hertz_compliance(
        2 / db - 2 * gamma / (db * (1 + gamma)), 2 / db - 1 / (0.52 * db)
    )
    kb_exact = (inner + outer) ** -1.5
    assert hertz_kb(db, dp) == pytest.approx(kb_exact, rel=0.02)  # measured 1.1 %
    assert float(g.kb) == pytest.approx(kb_exact, rel=0.02)
    assert 3e9 < kb_exact < 3e10  # the order of published values for such bearings


def test_sizes_are_si():
    g = jg.bearing("koyo1205")
    assert float(g.d_ball) == pytest.approx(7.12e-3)
    assert float(g.clearance) == pytest.approx(-3e-6)
    assert g.n_balls == 12 and g.rows == 2
    np.testing.assert_allclose(float(g.r_outer), 22.81e-3, rtol=1e-3)
