"""The 34-DOF UNSW rig: DOF table, eigenfrequencies of the linearised model (V6) and
energy conservation without damping, on its own free response."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jaxgear as jg
from jaxgear._model.compiled import build_model
from jaxgear._model.rig import assemble
from jaxgear._sim.simulate import draw_slips, static_equilibrium, vector_field
from jaxgear._sim.solver import RK4
from jaxgear.cli import main


def test_dof_table_totals_34(capsys):
    assert main(["dofs", "--rig", "unsw"]) == 0
    out = capsys.readouterr().out
    assert out.strip().splitlines()[-1] == "total: 34 DOFs"
    assert len(jg.dof_table(jg.rig("unsw"))) == 34


def _frozen_undamped():
    """Kinematics frozen (shaft speed ~ 0, mesh at its angle-0 stiffness), no damping."""
    rig = jg.rig("unsw")
    rig = eqx.tree_at(lambda r: r.operating.shaft_hz, rig, jnp.asarray(1e-9))
    zero = lambda leaves: [jnp.zeros_like(x) for x in leaves]
    get = lambda r: (
        [s.c for s in r.links.values()]
        + [b.ped_cx for b in r.blocks.values()]
        + [b.ped_cy for b in r.blocks.values()]
        + [b.res_c for b in r.blocks.values()]
        + [b.bear_c for b in r.blocks.values()]
        + [r.meshes["mesh"].damping]
    )
    return eqx.tree_at(get, rig, zero(get(rig)))


@pytest.fixture(scope="module")
def linear():
    rig = _frozen_undamped()
    slips, lin = draw_slips(rig, jax.random.key(0)), assemble(rig)
    q0, ok = static_equilibrium(rig, slips)
    assert bool(ok)
    model = build_model(rig, slips)

    def force(q):
        return model.forces(0.0, q, jnp.zeros_like(q))

    k_tot = -np.asarray(jax.jacfwd(force)(q0))
    assert np.allclose(k_tot, k_tot.T, rtol=1e-6, atol=1e-6 * np.abs(k_tot).max())
    w2, modes = scipy.linalg.eigh(0.5 * (k_tot + k_tot.T), np.diag(np.asarray(lin.mass)))
    args = (model, lin)
    return rig, args, q0, np.sqrt(np.maximum(w2, 0)) / (2 * np.pi), modes, force


def _integrate(args, y0, dt, n_steps, fn):
    ts = dt * jnp.arange(n_steps + 1, dtype=float)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field),
        RK4(),
        t0=0.0,
        t1=ts[-1],
        dt0=None,
        y0=y0,
        args=args[0],
        stepsize_controller=diffrax.StepTo(ts=ts),
        saveat=diffrax.SaveAt(steps=True, fn=fn),
        max_steps=n_steps,
    )
    return sol.ys


def test_free_response_frequencies_equal_eigenfrequencies(linear):
    rig, args, q0, freqs, modes, _ = linear
    mass = np.asarray(args[1].mass)
    picks = [int(np.argmin(np.abs(freqs - f))) for f in (700.0, 3000.0, 15000.0)]
    dt, n = 2e-6, 60000  # 0.12 s
    run = jax.jit(
        lambda y0, phi: _integrate(args, y0, dt, n, lambda t, y, a: jnp.dot(phi * mass, y[0] - q0))
    )
    for i in picks:
        phi = modes[:, i] / np.max(np.abs(modes[:, i]))
        y0 = (q0 + 1e-10 * jnp.asarray(phi), jnp.zeros_like(q0))
        eta = np.asarray(run(y0, jnp.asarray(phi)))
        t = dt * np.arange(1, n + 1)
        sgn = np.signbit(eta)
        k = np.flatnonzero(sgn[1:] != sgn[:-1])
        tc = t[k] - eta[k] * dt / (eta[k + 1] - eta[k])  # interpolated zero crossings
        measured = (len(tc) - 1) / (2 * (tc[-1] - tc[0]))
        assert measured == pytest.approx(freqs[i], rel=5e-3), (i, freqs[i])


def _energy_drift(linear, dt, n):
    rig, args, q0, freqs, modes, force = linear
    mass = args[1].mass
    x, w = np.polynomial.legendre.leggauss(24)
    s, w = jnp.asarray(0.5 * (x + 1)), jnp.asarray(0.5 * w)

    def energy(y):  # kinetic + potential, V(q) = -int_0^1 F(q0 + s d) . d ds
        q, v = y
        d = q - q0
        work = jax.vmap(lambda si: jnp.dot(force(q0 + si * d), d))(s)
        return 0.5 * jnp.sum(mass * v * v) - jnp.sum(w * work)

    rng = np.random.default_rng(0)
    low = np.flatnonzero((freqs > 200) & (freqs < 5000))
    dq = modes[:, low] @ rng.normal(size=low.size)
    dq = 2e-7 * dq / np.max(np.abs(dq))  # large enough to exercise the contacts' nonlinearity
    y0 = (q0 + jnp.asarray(dq), jnp.zeros_like(q0))
    e = np.asarray(_integrate(args, y0, dt, n, lambda t, y, a: energy(y)))
    e0 = float(energy(y0))
    return np.max(np.abs(e - e0)) / e0


def test_energy_is_conserved_without_damping(linear):
    coarse = _energy_drift(linear, 4e-6, 5000)
    fine = _energy_drift(linear, 2e-6, 10000)
    assert fine < 1e-5
    assert fine < coarse / 8  # the drift is the solver's: it falls at RK4's rate
