"""Hertzian contact: smooth vs hard switch, finite gradients, static load distribution."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

import jaxgear as jg
from jaxgear._model.compiled import build_model
from jaxgear._model.rig import Operating, Rig
from jaxgear._physics.contact import ball_angles, contact_loads
from jaxgear._sim.simulate import draw_slips


def _force(g, dx, dy, sharpness=None):
    phi, c, s = ball_angles(g, 0.0, jnp.zeros(g.n_balls))
    return jg.bearing_force(g, dx, dy, c, s, jnp.zeros(g.n_balls), sharpness)


def test_smooth_force_converges_to_hard_switch():
    g = jg.bearing("skf6205")
    hard = np.array(_force(g, 1e-6, -2e-6))
    errors = []
    for s in (1e7, 1e8, 1e9, 1e10, 1e11):
        smooth = np.array(_force(g, 1e-6, -2e-6, s))
        errors.append(np.linalg.norm(smooth - hard) / np.linalg.norm(hard))
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 1e-4


@pytest.mark.parametrize("d", [-1e-6, -1e-12, 0.0, 1e-12, 1e-6])
def test_gradients_finite_around_onset(d):
    g = jg.bearing("skf6205")
    for sharpness in (1e9, 1e12):
        total = lambda x, s=sharpness: jnp.sum(contact_loads(g, x, s))
        grad = jax.grad(total)(jnp.full(g.n_balls, d))
        assert np.all(np.isfinite(np.asarray(grad)))
    # and through the whole bearing force, with respect to displacement and kb
    gx = jax.grad(lambda x: _force(g, x, -1e-6, 1e9)[1])(jnp.asarray(d))
    gk = jax.grad(lambda kb: _force(dataclasses.replace(g, kb=kb), d, d, 1e9)[0])(g.kb)
    assert np.isfinite(float(gx)) and np.isfinite(float(gk))


def _single_bearing_rig(clearance, load, cage_angle0=-np.pi / 2):
    """One bearing, its pedestal held rigidly, a radial load on the shaft."""
    g = dataclasses.replace(jg.bearing("skf6205"), clearance=clearance)
    block = jg.pedestal_block(
        g,
        shaft_mass=1.0,
        ped_mass=1.0,
        ped_k=1e16,
        ped_zeta=0.0,
        res_mass=0.1,
        res_hz=5000.0,
        res_zeta=0.05,
        bear_c=0.0,
        slip_fraction=0.0,
        load_y=-load,
    )
    return Rig(
        name="single",
        blocks={"b": block},
        masses={},
        links={},
        operating=Operating(shaft_hz=10.0, gravity=0.0, cage_angle0=cage_angle0),
        sensor="b.res_y",
    )


@pytest.mark.parametrize("cage", [-np.pi / 2, 0.0])
@pytest.mark.parametrize("clearance", [0.0, -3e-6, 5e-6])
def test_static_equilibrium_matches_hard_switch_solution(clearance, cage):
    load = 1000.0
    rig = _single_bearing_rig(clearance, load, cage)
    q, ok = jg.static_equilibrium(rig, draw_slips(rig, jax.random.key(0)))
    assert bool(ok)
    dx, dy = float(q[0] - q[2]), float(q[1] - q[3])
    g = rig.blocks["b"].geometry
    phi = 2 * np.pi * np.arange(g.n_balls) / g.n_balls + cage
    kb = float(g.kb)

    def ref_loads(u):  # hard switch, written independently of the library
        d = u[0] * np.cos(phi) + u[1] * np.sin(phi) - clearance
        return kb * np.maximum(d, 0) ** 1.5

    def residual(u):  # micrometres in, newtons out: force balance on the shaft
        qj = ref_loads(u * 1e-6)
        return [np.sum(qj * np.cos(phi)), np.sum(qj * np.sin(phi)) + load]

    sol = scipy.optimize.root(residual, [0.0, -10.0], method="hybr", tol=1e-12)
    assert sol.success
    ref = sol.x * 1e-6
    assert np.hypot(dx, dy) == pytest.approx(np.hypot(*ref), rel=1e-2)
    d_lib = dx * np.cos(phi) + dy * np.sin(phi) - clearance
    loads_lib = np.asarray(contact_loads(g, d_lib, rig.blocks["b"].sharpness))
    loads_ref = ref_loads(ref)
    assert loads_lib.max() == pytest.approx(loads_ref.max(), rel=1e-2)
    np.testing.assert_allclose(loads_lib, loads_ref, atol=1e-2 * loads_ref.max())


def test_stribeck_load_distribution():
    # zero clearance, a ball at the bottom: Z Q_max / W = 9 / sum(cos^2.5) = 4.385 for
    # 9 balls, close to Stribeck's 4.37 (MODEL.md V7)
    rig = _single_bearing_rig(0.0, 1000.0)
    q, _ = jg.static_equilibrium(rig, draw_slips(rig, jax.random.key(0)))
    g = rig.blocks["b"].geometry
    phi = 2 * np.pi * np.arange(g.n_balls) / g.n_balls
    loads = np.asarray(contact_loads(g, (q[1] - q[3]) * np.sin(phi - np.pi / 2), 1e9))
    assert g.n_balls * loads.max() / 1000.0 == pytest.approx(4.37, rel=0.02)


def test_bearing_force_balances_load_at_equilibrium():
    rig = _single_bearing_rig(0.0, 500.0)
    slips = draw_slips(rig, jax.random.key(0))
    q, _ = jg.static_equilibrium(rig, slips)
    f = build_model(rig, slips).nonlinear_forces(0.0, q, jnp.zeros_like(q))
    assert float(-f[1]) == pytest.approx(-500.0, rel=1e-6)  # force on the shaft node
