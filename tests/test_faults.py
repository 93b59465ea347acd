"""Localized fault geometry (seed eqs 7-11) and one conformance test over every kind."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear._physics.faults import ROUGHNESS_KNOTS, contact_loss, profile


def test_paper_ball_fault_depths_and_widths():
    # MODEL.md s1 [D]: 0.5 mm slot on the Koyo 1205 gives C_dr + C_di = 10.78 um,
    # C_dr - C_do = 7.42 um (paper: 10.7 and 7.4 um), dphi_do = 0.0219, dphi_di = 0.0319 rad
    g = jg.bearing("koyo1205")
    f = jg.fault("ball", 0.5e-3)
    d_in, d_out = jg.fault_depths(f, g)
    assert float(d_in[0]) == pytest.approx(10.78e-6, abs=0.01e-6)
    assert float(d_out[0]) == pytest.approx(7.42e-6, abs=0.01e-6)
    assert 0.5e-3 / float(g.r_outer) == pytest.approx(0.0219, abs=1e-4)
    assert 0.5e-3 / float(g.r_inner) == pytest.approx(0.0319, abs=1e-4)


def test_depth_is_capped_by_slot_depth():
    g = jg.bearing("koyo1205")
    d_in, d_out = jg.fault_depths(jg.fault("ball", 0.5e-3, depth=5e-6), g)
    assert float(d_in[0]) == pytest.approx(5e-6) and float(d_out[0]) == pytest.approx(5e-6)


def test_profile_shape():
    u = jnp.linspace(-0.02, 0.02, 401)
    w = np.asarray(profile(u, 0.01, 0.5))
    assert w.max() == pytest.approx(1.0) and w.min() == 0.0
    assert np.all(w[np.abs(np.asarray(u)) >= 0.01] == 0.0)
    assert np.all(w[np.abs(np.asarray(u)) <= 0.005] == pytest.approx(1.0))
    assert np.max(np.abs(np.diff(w))) < 0.05  # gradual, not a jump


def _loss_over_time(kind, width, t, g, shaft_hz=10.0, **kw):
    """Loss of contact of every ball at times t, no slip: shape (time, balls)."""
    return _loss_fault_over_time(jg.fault(kind, width, **kw), t, g, shaft_hz)


@pytest.mark.parametrize("kind", ["outer", "inner", "ball"])
def test_fault_conformance(kind):
    """Every fault model: severity 0 is healthy; the loss is bounded by the depth,
    appears where kinematics says, and recurs at its characteristic rate."""
    g = jg.bearing("koyo1205")
    t = np.arange(0, 0.5, 2e-5)  # 0.5 s at 10 Hz
    assert np.all(_loss_over_time(kind, 0.0, t[:200], g) == 0.0)
    loss = _loss_over_time(kind, 0.5e-3, t, g)
    d_in, d_out = (float(v[0]) for v in jg.fault_depths(jg.fault(kind, 0.5e-3), g))
    assert loss.max() <= max(d_in, d_out) * (1 + 1e-12)
    assert loss.max() > 0.99 * {"outer": d_out, "inner": d_in, "ball": d_in}[kind]
    if kind == "ball":
        assert np.all(loss[:, 1:] == 0.0)  # only the spalled ball (index 0)
    # count contact events and compare with the characteristic frequency
    events = np.sum(np.diff((loss.max(axis=1) > 0).astype(int)) == 1)
    f = jg.fault_frequencies(g, 10.0).as_dict()
    rate = {"outer": f["bpfo"], "inner": f["bpfi"], "ball": f["2xbsf"]}[kind]
    assert abs(events - rate * 0.5) <= 1.5


def test_ball_fault_alternates_inner_and_outer_depths():
    g = jg.bearing("koyo1205")
    t = np.arange(0, 0.1, 1e-5)
    loss = _loss_over_time("ball", 0.5e-3, t, g)[:, 0]
    on = loss > 0
    starts = np.flatnonzero(np.diff(on.astype(int)) == 1) + 1
    ends = np.flatnonzero(np.diff(on.astype(int)) == -1) + 1
    peaks = [loss[s:e].max() for s, e in zip(starts, ends[ends > starts[0]])]
    d_in, d_out = (float(v[0]) for v in jg.fault_depths(jg.fault("ball", 0.5e-3), g))
    # consecutive events alternate between the outer-race and inner-race depth
    assert len(peaks) >= 4
    for a, b in zip(peaks, peaks[1:]):
        assert {round(a / d_in, 2), round(b / d_in, 2)} == {1.0, round(d_out / d_in, 2)}
    eq = _loss_over_time("ball", 0.5e-3, t, g, equal_depths=True)[:, 0]
    assert eq.max() == pytest.approx(d_out)


def test_bad_fault_input():
    with pytest.raises(jg.ParameterError, match="unknown fault kind"):
        jg.fault("cage", 1e-4)
    with pytest.raises(jg.ParameterError, match="fault width"):
        jg.fault("outer", -1e-4)
    r = jg.with_fault(jg.rig("cwru"), "de", jg.fault("ball", 1e-4, ball=20))
    with pytest.raises(jg.ParameterError, match="ball must be in"):
        jg.simulate(r, duration=0.01)


def test_several_faults_on_one_bearing_add_up():
    g = jg.bearing("skf6205")
    t = np.arange(0, 0.2, 5e-5)
    outer, inner = jg.fault("outer", 0.3e-3), jg.fault("inner", 0.3e-3, angle=1.0)
    both = jg.combine_faults(outer, inner, jg.fault("extended_outer", 5e-3, angle=1.5, seed=2))
    assert both.kind.shape == (3,) and both.roughness.shape == (3, ROUGHNESS_KNOTS)

    def loss(f):
        return _loss_fault_over_time(f, t, g)

    ext = jg.fault("extended_outer", 5e-3, angle=1.5, seed=2)
    np.testing.assert_allclose(loss(both), loss(outer) + loss(inner) + loss(ext), atol=1e-15)


def test_extended_fault_is_a_rough_arc_drawn_from_a_seed():
    g = jg.bearing("koyo1205")
    arc = 2 * np.pi * float(g.r_inner) / 8
    t = np.arange(0, 0.3, 2e-5)
    a = _loss_fault_over_time(jg.fault("extended_inner", arc, seed=1), t, g)
    b = _loss_fault_over_time(jg.fault("extended_inner", arc, seed=1), t, g)
    c = _loss_fault_over_time(jg.fault("extended_inner", arc, seed=2), t, g)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert 0 < a.max() <= 5e-6
    # each ball spends about one eighth of its time over the arc
    assert (a[:, 0] > 0).mean() == pytest.approx(1 / 8, abs=0.02)
    # rough: the depth along the arc varies (not a flat-bottomed slot)
    inside = a[:, 0][a[:, 0] > 0]
    assert inside.std() > 0.1 * inside.mean()


def _loss_fault_over_time(f, t, g, shaft_hz=10.0):
    """Loss of contact of every ball under fault ``f`` at times t, no slip."""
    import jax

    from jaxgear._physics.kinematics import cage_ratio, spin_ratio

    ws = 2 * np.pi * shaft_hz

    def at(ti):
        phi = 2 * jnp.pi * jnp.arange(g.n_balls, dtype=float) / g.n_balls + cage_ratio(g) * ws * ti
        return contact_loss(f, g, phi, ws * ti, spin_ratio(g) * ws * ti)

    return np.asarray(jax.jit(jax.vmap(at))(jnp.asarray(t)))
