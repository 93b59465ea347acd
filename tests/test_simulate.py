"""Whole simulations of the CWRU rig: fault lines where kinematics puts them, the
rolling-element BSF ablation, slip, reproducibility, gradients, vmap, and a scipy
reference integrator.

One vmapped program simulates the seven 1-s cases used by several tests (fault kind,
its position, depth ablation and slip are runtime values, so they share one compilation)."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate

import jaxgear as jg
from jaxgear._model.compiled import build_model
from jaxgear._model.rig import dof_index
from jaxgear._sim.simulate import (
    draw_slips,
    make_plan,
    run,
    static_equilibrium,
    trajectory,
    vector_field,
)

FS = 48000.0
BAND = (3500.0, 6500.0)  # around the drive-end sensor resonance (5 kHz [A])
CASES = ["none", "outer", "inner", "ball", "ball_equal", "none_noslip", "outer_12"]
FAULT_LINES = ("bpfo", "bpfi", "bsf", "2xbsf")  # FTF is the cage modulation, reported apart


def _case(base, name):
    kind = name.split("_")[0]
    angle = jg.clock_angle(12) if name == "outer_12" else None  # the top: no load there
    f = jg.fault(
        kind, jg.DEFAULT_FAULT_WIDTH.get(kind, 0.0), angle=angle, equal_depths=name == "ball_equal"
    )
    rig = jg.with_fault(base, "de", f)
    if name == "none_noslip":
        rig = eqx.tree_at(lambda r: r.blocks["de"].slip_fraction, rig, 0.0)
    return rig


@pytest.fixture(scope="module")
def batch():
    base = jg.rig("cwru")
    rigs = [_case(base, c) for c in CASES]
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *rigs)
    plan, dt = make_plan(1.0, FS, channels=("de.res_y",))
    acc, ok = eqx.filter_vmap(lambda r: run(r, jax.random.key(0), jnp.asarray(dt), plan))(stacked)
    assert np.all(np.asarray(ok))
    freqs = jg.fault_frequencies(base.blocks["de"].geometry, base.operating.shaft_hz).as_dict()
    return {c: np.asarray(acc[i, :, 0]) for i, c in enumerate(CASES)}, freqs


def _ses(x):
    return jg.squared_envelope_spectrum(x, FS, BAND)


def _levels(x, freqs):
    f, s = _ses(x)
    return {k: jg.line_db(f, s, freqs[k]) for k in ("ftf",) + FAULT_LINES}


@pytest.mark.parametrize(
    "case, line, sideband",
    [("outer", "bpfo", None), ("inner", "bpfi", "shaft"), ("ball", "2xbsf", "ftf")],
)
def test_fault_line_is_strongest_and_where_kinematics_says(batch, case, line, sideband):
    signals, freqs = batch
    f, s = _ses(signals[case])
    df = f[1] - f[0]
    levels = _levels(signals[case], freqs)
    db, peak_hz = levels[line]
    assert max(FAULT_LINES, key=lambda k: levels[k][0]) == line, levels
    assert abs(peak_hz - freqs[line]) <= df  # within one frequency bin
    assert db >= 10.0
    # at least 10 dB above the same line in the healthy signal (absolute SES level)
    fh, sh = _ses(signals["none"])
    k = int(round(peak_hz / df))
    assert 20 * np.log10(np.asarray(s)[k] / np.asarray(sh)[k - 1 : k + 2].max()) >= 10.0
    if sideband:
        for sign in (-1, 1):
            assert jg.line_db(f, s, freqs[line] + sign * freqs[sideband])[0] >= 6.0


def test_healthy_shows_no_strong_bearing_line(batch):
    signals, freqs = batch
    levels = _levels(signals["none"], freqs)
    assert all(db < 15.0 for db, _ in levels.values()), levels


def test_an_outer_race_fault_outside_the_load_zone_strikes_no_ball(batch):
    """CWRU's 12 o'clock outer-race slot (`jaxgear.clock_angle(12)`, the top of a bearing
    whose load zone gravity puts at the bottom): no ball is loaded where the slot is, so
    no impact; its BPFO line stays far below the 6 o'clock slot's and the band's
    kurtosis that of the healthy bearing."""
    signals, freqs = batch
    f, s6 = _ses(signals["outer"])
    _, s12 = _ses(signals["outer_12"])
    k = int(np.argmin(np.abs(np.asarray(f) - freqs["bpfo"])))
    near = slice(k - 1, k + 2)
    drop = 10 * np.log10(np.asarray(s6)[near].max() / np.asarray(s12)[near].max())
    assert drop >= 20.0, drop  # measured: 124 dB (no contact ever meets the slot)
    assert _levels(signals["outer_12"], freqs)["bpfo"][0] < 10.0
    k12, k_none = _band_kurtosis(signals["outer_12"]), _band_kurtosis(signals["none"])
    assert k12 == pytest.approx(k_none, rel=0.15)


def test_bsf_line_comes_from_unequal_race_depths(batch):
    # seed s5.2 / MODEL.md V2: a BSF line because inner and outer depths differ;
    # with equal depths only 2xBSF harmonics remain
    signals, freqs = batch
    unequal = _levels(signals["ball"], freqs)
    equal = _levels(signals["ball_equal"], freqs)
    assert unequal["bsf"][0] >= 10.0
    assert equal["bsf"][0] < 5.0
    assert equal["2xbsf"][0] >= 20.0


def _band_kurtosis(x):
    y = np.real(np.asarray(jg.bandpass(x, FS, BAND)))[240:-240]  # 5 ms edges off
    return np.mean(y**4) / np.mean(y**2) ** 2


def test_smooth_slip_adds_no_impulses(batch):
    signals, _ = batch
    k_slip, k_none = _band_kurtosis(signals["none"]), _band_kurtosis(signals["none_noslip"])
    assert k_slip == pytest.approx(k_none, rel=0.15)
    assert _band_kurtosis(signals["outer"]) > 1.2 * k_slip  # a fault does add impulses


# -- short runs: one compiled program shared by the tests below --------------------


@pytest.fixture(scope="module")
def short():
    plan, dt = make_plan(0.01, FS, settle=0.002, channels=("de.res_y",))
    rig = jg.with_fault(jg.rig("cwru"), "de", jg.fault("outer", 0.1778e-3, angle=-np.pi / 2))
    return rig, plan, jnp.asarray(dt)


def test_same_seed_same_signal_bit_for_bit(short):
    rig, plan, dt = short
    a1, _ = run(rig, jax.random.key(3), dt, plan)
    a2, _ = run(rig, jax.random.key(3), dt, plan)
    a3, _ = run(rig, jax.random.key(4), dt, plan)
    assert np.array_equal(np.asarray(a1), np.asarray(a2))
    assert not np.array_equal(np.asarray(a1), np.asarray(a3))
    s1 = jg.simulate(rig, duration=0.01, settle=0.002, seed=3)
    assert np.array_equal(s1.accel, np.asarray(a1[:, 0]))


def test_vmap_over_fault_sizes_equals_loop_without_retracing(short):
    rig, plan, dt = short
    widths = jnp.linspace(0.0, 0.5e-3, 8)

    def with_width(w):
        return eqx.tree_at(lambda r: r.blocks["de"].fault.width, rig, jnp.atleast_1d(w))

    @eqx.filter_jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def one(r):
        return trajectory(r, jax.random.key(0), dt, plan)[0]

    looped = np.stack([np.asarray(one(with_width(w))) for w in widths])  # traces once
    batched = np.asarray(jax.vmap(lambda w: one(with_width(w)))(widths))
    np.testing.assert_allclose(batched, looped, rtol=1e-9, atol=1e-9 * np.abs(looped).max())
    assert np.abs(looped[-1]).max() > 10 * np.abs(looped[0]).max()  # sizes matter


def test_gradients_match_central_differences(short):
    rig, plan, dt = short
    paths = {
        "kb": lambda r: r.blocks["de"].geometry.kb,
        "ped_ky": lambda r: r.blocks["de"].ped_ky,
        "res_c": lambda r: r.blocks["de"].res_c,
    }

    def loss(values):
        r = rig
        for name, v in values.items():
            r = eqx.tree_at(paths[name], r, v)
        acc, _ = trajectory(r, jax.random.key(0), dt, plan)
        return jnp.mean(acc**2)

    def f(values):  # the loss on `run`: the program test_same_seed compiled, not a new one
        r = rig
        for name, v in values.items():
            r = eqx.tree_at(paths[name], r, v)
        return jnp.mean(run(r, jax.random.key(0), dt, plan)[0] ** 2)

    x0 = {name: get(rig) for name, get in paths.items()}
    grads = eqx.filter_jit(jax.grad(loss))(x0)
    for name, v in x0.items():
        h = 1e-5 * float(v)
        up = f({**x0, name: v + h})
        down = f({**x0, name: v - h})
        fd = float(up - down) / (2 * h)
        assert float(grads[name]) == pytest.approx(fd, rel=1e-4), name


def test_rk4_matches_scipy_reference_integrator():
    # the raw (unfiltered, n_sub = 1) sensor acceleration against DOP853 at tight tolerance
    rig = jg.with_fault(jg.rig("cwru"), "de", jg.fault("outer", 0.1778e-3, angle=-np.pi / 2))
    dt = 2e-6
    plan, dt = make_plan(0.002, 1 / dt, dt=dt, settle=0.0, channels=("de.res_y",))
    assert plan.n_sub == 1
    ours = np.asarray(run(rig, jax.random.key(0), jnp.asarray(dt), plan)[0][:, 0])
    slips, index = draw_slips(rig, jax.random.key(0)), dof_index(rig)
    q0, _ = static_equilibrium(rig, slips)
    n = q0.shape[0]
    model = build_model(rig, slips)
    vf = jax.jit(lambda t, y: jnp.concatenate(vector_field(t, (y[:n], y[n:]), model)))
    y0 = np.concatenate([np.asarray(q0), np.zeros(n)])
    t_out = dt * np.arange(plan.n_settle, plan.n_settle + plan.n_out)
    sol = scipy.integrate.solve_ivp(
        lambda t, y: np.asarray(vf(t, y)),
        (0, t_out[-1]),
        y0,
        method="DOP853",
        t_eval=t_out,
        rtol=1e-10,
        atol=1e-16,
    )
    ref = np.array([np.asarray(vf(t, y))[n + index["de.res_y"]] for t, y in zip(sol.t, sol.y.T)])
    np.testing.assert_allclose(ours, ref, atol=1e-3 * np.abs(ref).max())


def test_unstable_step_is_reported_not_written():
    rig = jg.with_fault(jg.rig("cwru"), "de", jg.fault("outer", 0.1778e-3))
    with pytest.raises(jg.SimulationError, match="step"):
        jg.simulate(rig, duration=0.02, fs=5000.0, dt=2e-4, settle=0.0)


def test_bad_simulation_input():
    rig = jg.rig("cwru")
    with pytest.raises(jg.ParameterError, match="duration"):
        jg.simulate(rig, duration=-1.0)
    with pytest.raises(jg.ParameterError, match="above the integration rate"):
        jg.simulate(rig, duration=0.01, fs=1e6, dt=2e-6)
    with pytest.raises(jg.ParameterError, match="unknown channel"):
        jg.simulate(rig, duration=0.01, channels=("nope",))
    bad = dataclasses.replace(rig, sensor="nope")
    with pytest.raises(jg.ParameterError, match="sensor"):
        jg.simulate(bad, duration=0.01)


@pytest.mark.parametrize("case", ["none", "outer", "inner", "ball"])
def test_simulated_cwru_signals_get_the_right_verdict(batch, case):
    signals, freqs = batch
    g = jg.bearing("skf6205")
    d = jg.diagnose(signals[case], FS, g, freqs["shaft"], estimate_speed=False)
    assert d.verdict == case, (d.scores, d.band_hz)
