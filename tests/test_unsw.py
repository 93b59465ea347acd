"""The 34-DOF UNSW gearbox reproducing the seed paper (MODEL.md V1-V5): gear mesh lines,
tooth-fault sidebands, bearing fault lines, the BSF ablation, gradients and vmap."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal

import jaxgear as jg
from jaxgear._sim.simulate import make_plan, run, trajectory

FS = 48000.0
BAND = (12000.0, 18000.0)  # around the 15 kHz bearing resonance (seed s5.1)
BLOCK = "out_a"  # the test bearing, under the sensor
FAULT_LINES = ("bpfo", "bpfi", "bsf", "2xbsf")


def _batch(rigs, duration):
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *rigs)
    plan, dt = make_plan(duration, FS, channels=(rigs[0].sensor,))
    acc, ok = eqx.filter_vmap(lambda r: run(r, jax.random.key(0), jnp.asarray(dt), plan))(stacked)
    assert np.all(np.asarray(ok))
    return [np.asarray(a[:, 0]) for a in acc]


@pytest.fixture(scope="module")
def base():
    return jg.rig("unsw")


@pytest.fixture(scope="module")
def freqs(base):
    return jg.fault_frequencies(base.blocks[BLOCK].geometry, base.operating.shaft_hz).as_dict()


@pytest.fixture(scope="module")
def one_second(base):
    """Healthy, outer (centre of the load zone), inner and a pinion tooth spall in one
    program, and an extended inner-race fault over 1/8 of the race on its own (stacked,
    its roughness knots would be padded onto every member): 1 s each, slip seed 0."""
    w = jg.DEFAULT_FAULT_WIDTH
    zone = jg.load_zone_angle(base, BLOCK)
    arc = 2 * np.pi * float(base.blocks[BLOCK].geometry.r_inner) / 8

    def on(f):
        return jg.with_fault(base, BLOCK, f)

    healthy = on(jg.fault("none"))
    spall = eqx.tree_at(lambda r: r.meshes["mesh"].spall_depth, healthy, jnp.asarray(20e-6))
    rigs = [
        healthy,
        on(jg.fault("outer", w["outer"], angle=zone)),
        on(jg.fault("inner", w["inner"])),
        spall,
    ]
    names = ["none", "outer", "inner", "spall"]
    out = dict(zip(names, _batch(rigs, 1.0)))
    out["extended_inner"] = _batch([on(jg.fault("extended_inner", arc, seed=3))], 1.0)[0]
    return out


@pytest.fixture(scope="module")
def ball_three_seconds(base):
    """The paper's ball fault and its equal-depth ablation: 3 s, so that BPFO (48.90 Hz)
    and the lower FTF sideband of 2xBSF (48.15 Hz) are 2.25 bins apart."""
    rigs = [
        jg.with_fault(base, BLOCK, jg.fault("ball", 0.5e-3, equal_depths=eq))
        for eq in (False, True)
    ]
    return dict(zip(["ball", "ball_equal"], _batch(rigs, 3.0)))


def _ses_levels(x, freqs):
    f, s = jg.squared_envelope_spectrum(x, FS, BAND)
    return f, s, {k: jg.line_db(f, s, freqs[k]) for k in ("ftf",) + FAULT_LINES}


def _psd_line_db(x, f0):
    """Periodogram level at f0 above the median between the shaft-rate lines nearby."""
    f, p = scipy.signal.periodogram(x, FS, window="hann")
    k = int(np.argmin(np.abs(f - f0)))
    rel = (f - f0) % 10.0
    win = (np.abs(f - f0) < 45) & (rel > 1.5) & (rel < 8.5)
    return 10 * np.log10(p[k] / np.median(p[win]))


def test_defaults_are_the_papers_ball_fault_case():
    rig = jg.rig("unsw")
    g = rig.blocks[BLOCK].geometry
    assert float(g.clearance) == pytest.approx(-3e-6)
    assert float(rig.operating.shaft_hz) == 10.0
    d_in, d_out = jg.fault_depths(jg.fault("ball", jg.DEFAULT_FAULT_WIDTH["ball"]), g)
    assert float(d_in[0]) == pytest.approx(10.7e-6, abs=0.1e-6)
    assert float(d_out[0]) == pytest.approx(7.4e-6, abs=0.05e-6)


def test_gear_mesh_frequency_and_harmonics(one_second):
    for h in (1, 2, 3):
        assert _psd_line_db(one_second["none"], 320.0 * h) >= 20.0


def test_tooth_spall_adds_shaft_rate_sidebands(one_second):
    for h in (1, 2):
        for side in (-10.0, 10.0):
            f0 = 320.0 * h + side
            healthy, faulty = (
                _psd_line_db(one_second["none"], f0),
                _psd_line_db(one_second["spall"], f0),
            )
            assert faulty >= 20.0 and faulty >= healthy + 20.0, (f0, healthy, faulty)


@pytest.mark.parametrize("case", ["outer", "inner"])
def test_faulty_minus_healthy_psd_raised_at_resonance(one_second, case):
    f, p0 = scipy.signal.welch(one_second["none"], FS, nperseg=2048)
    _, p1 = scipy.signal.welch(one_second[case], FS, nperseg=2048)
    band = (f > BAND[0]) & (f < BAND[1])
    assert 10 * np.log10(p1[band].mean() / p0[band].mean()) >= 6.0


def test_outer_race_fault_gives_bpfo(one_second, freqs):
    f, _, lv = _ses_levels(one_second["outer"], freqs)
    assert max(FAULT_LINES, key=lambda k: lv[k][0]) == "bpfo", lv
    assert lv["bpfo"][0] >= 10.0 and abs(lv["bpfo"][1] - freqs["bpfo"]) <= f[1] - f[0]


def test_inner_race_fault_gives_bpfi_with_shaft_sidebands(one_second, freqs):
    f, s, lv = _ses_levels(one_second["inner"], freqs)
    # BPFI - 2 f_s = 51.1 Hz lies 1.1 Hz from 2xBSF: at 1 Hz bins 2xBSF is not a rival
    assert max(("bpfo", "bpfi", "bsf"), key=lambda k: lv[k][0]) == "bpfi", lv
    assert lv["bpfi"][0] >= 10.0 and abs(lv["bpfi"][1] - freqs["bpfi"]) <= f[1] - f[0]
    for side in (-1, 1):
        assert jg.line_db(f, s, freqs["bpfi"] + side * freqs["shaft"])[0] >= 6.0


def test_extended_inner_fault_raises_smeared_content_around_bpfi(one_second, freqs):
    def around_bpfi(x):
        f, s = jg.squared_envelope_spectrum(x, FS, BAND)
        win = np.abs(f - freqs["bpfi"]) <= 2.5 * freqs["shaft"]
        return np.asarray(s)[win], jg.line_db(f, s, freqs["bpfi"])[0]

    (ext, db_ext), (healthy, _), (local, db_local) = (
        around_bpfi(one_second[c]) for c in ("extended_inner", "none", "inner")
    )
    assert 10 * np.log10(np.sum(ext**2) / np.sum(healthy**2)) >= 6.0  # raised
    # smeared: BPFI still shows, but stands less above a higher floor than for a
    # localized spall (measured: 26.6 vs 29.8 dB; floor/peak 0.052 vs 0.033)
    assert db_ext >= 10.0 and db_ext < db_local - 1.0
    assert np.median(ext) / ext.max() > 1.2 * np.median(local) / local.max()


def test_ball_fault_envelope_and_bsf_ablation(ball_three_seconds, one_second, freqs):
    f, s, lv = _ses_levels(ball_three_seconds["ball"], freqs)
    df = f[1] - f[0]
    assert max(FAULT_LINES, key=lambda k: lv[k][0]) == "2xbsf", lv  # V1
    assert abs(lv["2xbsf"][1] - freqs["2xbsf"]) <= df and lv["2xbsf"][0] >= 10.0
    for side in (-1, 1):  # +-FTF sidebands
        assert jg.line_db(f, s, freqs["2xbsf"] + side * freqs["ftf"])[0] >= 6.0
    _, _, eq = _ses_levels(ball_three_seconds["ball_equal"], freqs)
    assert lv["bsf"][0] >= 8.0  # V2: a BSF line from the unequal race depths...
    assert eq["bsf"][0] <= lv["bsf"][0] - 6.0  # ...that falls by >= 6 dB with equal depths
    # V3: the ball fault raises the PSD around the 15 kHz resonance
    fw, p1 = scipy.signal.welch(ball_three_seconds["ball"], FS, nperseg=2048)
    _, p0 = scipy.signal.welch(one_second["none"], FS, nperseg=2048)
    band = (fw > BAND[0]) & (fw < BAND[1])
    assert 10 * np.log10(p1[band].mean() / p0[band].mean()) >= 6.0


@pytest.fixture(scope="module")
def short(base):
    """A 4 ms ball-fault run, and one jitted program for it that may be traced only
    once: the vmap test and the gradient test's finite differences both call it."""
    plan, dt = make_plan(0.004, FS, settle=0.001, channels=(base.sensor,))
    rig = jg.with_fault(base, BLOCK, jg.fault("ball", 0.5e-3))
    dt = jnp.asarray(dt)

    @eqx.filter_jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def one(r, seed):
        return trajectory(r, jax.random.key(seed), dt, plan)[0]

    return rig, plan, dt, one


def test_vmap_over_size_and_seed_pairs_equals_loop(short):
    rig, _, _, one = short
    widths = jnp.linspace(0.1e-3, 0.5e-3, 8)
    seeds = jnp.arange(8)

    def sized(w, seed):
        return one(eqx.tree_at(lambda r: r.blocks[BLOCK].fault.width, rig, jnp.atleast_1d(w)), seed)

    looped = np.stack([np.asarray(sized(w, s)) for w, s in zip(widths, seeds)])
    batched = np.asarray(jax.vmap(sized)(widths, seeds))  # one compiled program
    np.testing.assert_allclose(batched, looped, rtol=1e-9, atol=1e-9 * np.abs(looped).max())


def test_gradients_through_full_model_match_finite_differences(short):
    rig, plan, dt, one = short
    paths = {
        "res_c": lambda r: r.blocks[BLOCK].res_c,
        "ped_ky": lambda r: r.blocks[BLOCK].ped_ky,
        "mesh_damping": lambda r: r.meshes["mesh"].damping,
    }

    def loss(values):
        r = rig
        for name, v in values.items():
            r = eqx.tree_at(paths[name], r, v)
        return jnp.mean(trajectory(r, jax.random.key(0), dt, plan)[0] ** 2)

    def f(values):  # the loss on the vmap test's program (no new compilation)
        r = rig
        for name, v in values.items():
            r = eqx.tree_at(paths[name], r, v)
        return jnp.mean(one(r, jnp.asarray(0, dtype=int)) ** 2)

    x0 = {name: get(rig) for name, get in paths.items()}
    grads = eqx.filter_jit(jax.grad(loss))(x0)
    for name, v in x0.items():
        h = 1e-5 * float(v)
        fd = float(f({**x0, name: v + h}) - f({**x0, name: v - h})) / (2 * h)
        assert float(grads[name]) == pytest.approx(fd, rel=1e-4), name


@pytest.mark.parametrize("case", ["none", "outer", "inner", "ball"])
def test_simulated_unsw_signals_get_the_right_verdict(one_second, ball_three_seconds, freqs, case):
    x = ball_three_seconds["ball"] if case == "ball" else one_second[case]
    g = jg.rig("unsw").blocks[BLOCK].geometry
    d = jg.diagnose(x, FS, g, freqs["shaft"], estimate_speed=False)
    assert d.verdict == case, (d.scores, d.band_hz)
