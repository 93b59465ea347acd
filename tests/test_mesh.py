"""Gear mesh stiffness (potential-energy method) and its periodic spline."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgear._physics.mesh import build_table, mesh_stiffness
from jaxgear._physics.mesh_stiffness import contact_ratio, mesh_table, pair_stiffness

Z, M, A, B = 32, 3e-3, math.radians(20.0), 20e-3
LOADS = (300.0, 1000.0, 3000.0)


def test_contact_ratio_closed_form():
    # standard 32/32 pair: eps = (2 sqrt(ra^2 - rb^2) - 2 r sin a) / (pi m cos a)
    r, rb, ra = M * Z / 2, M * Z / 2 * math.cos(A), M * Z / 2 + M
    expected = (2 * math.sqrt(ra**2 - rb**2) - 2 * r * math.sin(A)) / (math.pi * M * math.cos(A))
    assert contact_ratio(Z, Z, M, A) == pytest.approx(expected, rel=1e-12)
    assert 1.6 < expected < 1.8


def test_single_and_double_contact_zones():
    theta, k, eps = mesh_table(Z, Z, M, A, B, LOADS)
    row = k[1]
    double = row > 0.5 * (row.min() + row.max())
    # the double-contact zone lasts (eps - 1) of the mesh period (grid of 64)
    assert double.mean() == pytest.approx(eps - 1.0, abs=2.0 / len(row))
    # two pairs are about twice as stiff as one
    assert 1.5 < row.max() / row.min() < 2.1


def test_mean_stiffness_is_of_published_order():
    # ISO 6336-1: mean mesh stiffness c_gamma of solid steel spur gears ~ 20 N/(mm um);
    # potential-energy results for such gears lie at 12-25 N/(mm um)
    _, k, _ = mesh_table(Z, Z, M, A, B, LOADS)
    per_width = k.mean(axis=1) / B / 1e9  # N/(mm um)
    assert np.all((12.0 < per_width) & (per_width < 25.0)), per_width
    assert np.all(np.diff(k.mean(axis=1)) > 0)  # Hertzian stiffening with load


def test_pair_stiffness_symmetric_for_equal_gears():
    eps = contact_ratio(Z, Z, M, A)
    pb = math.pi * M * math.cos(A)
    s = np.linspace(0, eps * pb, 9)
    k = np.array([pair_stiffness(si, 1000.0, Z, Z, M, A, B) for si in s])
    np.testing.assert_allclose(k, k[::-1], rtol=1e-9)
    assert k[4] == k.max()  # stiffest at mid-path


def test_spline_interpolates_and_is_periodic():
    table = build_table(Z, Z, M, A, B, LOADS)
    theta, k, _ = mesh_table(Z, Z, M, A, B, LOADS)
    got = jax.vmap(lambda t: mesh_stiffness(table, t, 1000.0))(jnp.asarray(theta))
    np.testing.assert_allclose(np.asarray(got), k[1], rtol=1e-10)
    period = 2 * math.pi / Z
    f = lambda t: mesh_stiffness(table, t, 1000.0)
    assert float(f(period - 1e-9)) == pytest.approx(float(f(1e-9)), rel=1e-6)
    assert float(f(period * 7 + 0.3 * period)) == pytest.approx(float(f(0.3 * period)), rel=1e-9)
    g = jax.grad(f)
    assert float(g(period - 1e-7)) == pytest.approx(float(g(1e-7)), rel=1e-3, abs=1e3)


def test_root_crack_weakens_only_the_cracked_tooth_mesh_cycle():
    import jaxgear as jg
    from jaxgear._physics.mesh import mesh_force

    mesh = jg.rig("unsw").meshes["mesh"]
    cracked = eqx_replace(mesh, crack_ratio=0.5, fault_tooth=3.0)
    period = 2 * math.pi / Z
    angles = jnp.linspace(0.0, 2 * math.pi, 32 * 64, endpoint=False)
    f0 = jax.vmap(lambda a: mesh_force(mesh, a, 3e-6, 0.0, 1000.0))(angles)
    f1 = jax.vmap(lambda a: mesh_force(cracked, a, 3e-6, 0.0, 1000.0))(angles)
    lower = np.asarray(f1) < np.asarray(f0) * (1 - 1e-9)
    eps = contact_ratio(Z, Z, M, A)
    # weaker for the tooth's contact cycle (eps mesh periods), once per revolution
    assert lower.mean() == pytest.approx(eps / Z, abs=2.0 / angles.size * 8)
    starts = np.flatnonzero(np.diff(lower.astype(int)) == 1)
    assert len(starts) == 1
    assert float(angles[starts[0] + 1]) == pytest.approx(3 * period, abs=period / 32)
    assert np.min(np.asarray(f1) / np.asarray(f0)) > 0.45  # at most half the pair lost


def eqx_replace(module, **kw):
    import dataclasses

    return dataclasses.replace(module, **kw)
