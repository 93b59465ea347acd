"""Speed profiles: closed-form kinematics, the constant case, tacho, one compiled program."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate

import jaxgear as jg
from jaxgear._model.compiled import build_model, nominal_rotation
from jaxgear._model.rig import assemble, dof_index, with_speed
from jaxgear._physics.kinematics import cage_ratio, spin_ratio
from jaxgear._physics.speed import (
    constant_profile,
    parse_speed,
    ramp,
    ramp_up_down,
    sine_speed,
    table_speed,
    tacho_times,
)
from jaxgear._sim.simulate import draw_slips, make_plan, run, trajectory

T_START = 0.02  # model time of record time 0 [s] (a settling time)


def _speed_hz(hz, p, tau):
    """Independent speed law [Hz] at record time tau: np.interp and the sine."""
    r = np.interp(tau, np.asarray(p.times), np.asarray(p.factors))
    a, fm, ph = float(p.sine_depth), float(p.sine_hz), float(p.sine_phase)
    return hz * (r + a * np.sin(2 * np.pi * fm * tau + ph))


def _theta(hz, p, t):
    """Shaft angle [rad] at model time t by quadrature of the speed from model time 0."""
    kinks = list(np.asarray(p.times) + T_START)
    return 2 * np.pi * scipy.integrate.quad(
        lambda s: _speed_hz(hz, p, s - T_START), 0.0, t, points=kinks, limit=200,
        epsabs=1e-13, epsrel=1e-13,
    )[0]


PROFILES = {
    "ramp": ramp(5.0, 15.0, 2.0),
    "coast": ramp(15.0, 5.0, 1.5, start=0.2),
    "updown": ramp_up_down(5.0, 12.0, 0.8, 0.9, hold=0.2),
    "sine": sine_speed(10.0, 0.1, 2.0, phase=0.3),
    "table": table_speed([0.0, 0.5, 0.9, 1.3, 2.0], [8.0, 11.0, 9.0, 14.0, 6.0]),
}


@pytest.mark.parametrize("name", list(PROFILES))
def test_model_angles_are_the_closed_form_integral(name):
    """Cage, inner race, spin and ball angles the contacts use equal the quadrature
    of the profile's speed times the kinematic ratios, to 1e-9 rad over 2 s."""
    hz, p = PROFILES[name]
    rig = with_speed(jg.rig("unsw"), hz, p)
    model = build_model(rig, draw_slips(rig, jax.random.key(0)), t_start=T_START)
    g = rig.blocks["out_a"].geometry
    sr = float(rig.blocks["out_a"].speed_ratio)
    j = list(rig.blocks).index("out_a")
    worst = 0.0
    for t in np.linspace(0.0, T_START + 2.0, 23):
        a = model.angles(jnp.asarray(t))
        th = _theta(hz, p, t)
        worst = max(
            worst,
            abs(float(a["shaft"]) - th),
            abs(float(a["cage"][j]) - float(cage_ratio(g)) * sr * th),
            abs(float(a["inner"][j]) - sr * th),
            abs(float(a["spin"][j]) - float(spin_ratio(g)) * sr * th),
            float(jnp.max(jnp.abs(a["balls"][j, : g.n_balls] - model.bearings.base[j, : g.n_balls]
                                  - float(cage_ratio(g)) * sr * th))),
        )
    assert worst < 1e-9, worst
    # and the speed really varies: the angle is far from the constant-speed one
    if name != "sine":
        assert abs(float(model.angles(jnp.asarray(1.5))["shaft"]) - 2 * np.pi * hz * 1.5) > 1.0


def test_constant_profile_is_the_constant_speed_model():
    """The default profile leaves every angle at nominal rate x t (bit for bit), and
    equivalent constant profiles give the same trajectory to 1e-12 of its peak."""
    rig = jg.with_fault(jg.rig("cwru"), "de", jg.fault("inner", 0.2e-3))
    slips = draw_slips(rig, jax.random.key(0))
    model = build_model(rig, slips, t_start=0.013)
    b = model.bearings
    for t in (0.0, 0.1234, 0.9):
        a = model.angles(jnp.asarray(t))
        assert np.array_equal(a["cage"], b.w_cage * t + b.cage0)
        assert np.array_equal(a["inner"], b.w_shaft * t)
        assert np.array_equal(a["spin"], b.w_spin * t)
    plan, dt = make_plan(0.02, 48000.0, channels=(rig.sensor,))
    ref, ok = run(rig, jax.random.key(0), jnp.asarray(dt), plan)
    assert bool(ok)
    hz = float(rig.operating.shaft_hz)
    same = [
        table_speed([0.1, 0.37, 0.8, 1.9], [hz] * 4),
        ramp(hz, hz, 0.5),
        sine_speed(hz, 0.0, 3.0),
    ]
    peak = float(jnp.max(jnp.abs(ref)))
    for h, p in same:
        out, ok = run(with_speed(rig, h, p), jax.random.key(0), jnp.asarray(dt), plan)
        assert bool(ok)
        assert float(jnp.max(jnp.abs(out - ref))) <= 1e-12 * peak
    # a profile that is not constant changes the signal (the comparison can fail)
    h, p = ramp(hz, 1.2 * hz, 0.02)
    out, _ = run(with_speed(rig, h, p), jax.random.key(0), jnp.asarray(dt), plan)
    assert float(jnp.max(jnp.abs(out - ref))) > 1e-3 * peak


def test_one_compiled_program_for_constant_and_varying_speed():
    """Every built-in profile kind has the rig's tree structure: no retrace. (The rig
    and plan of the test above: its program comes from the compilation cache.)"""
    rig = jg.with_fault(jg.rig("cwru"), "de", jg.fault("inner", 0.2e-3))
    plan, dt = make_plan(0.02, 48000.0, channels=(rig.sensor,))
    traj = eqx.filter_jit(eqx.debug.assert_max_traces(trajectory, max_traces=1))
    hz = float(rig.operating.shaft_hz)
    for h, p in ((hz, constant_profile()), ramp(hz, 2 * hz, 0.01), sine_speed(hz, 0.1, 5.0),
                 ramp_up_down(hz, 2 * hz, 0.01, 0.01), table_speed([0, 0.1], [hz, 2 * hz])):
        out, ok = traj(with_speed(rig, h, p), jax.random.key(0), jnp.asarray(dt), plan)
        assert bool(ok)


def test_dalembert_torque_of_a_run_up():
    """A ramp puts -J r alpha on every rotation; none at constant speed."""
    rig = jg.rig("unsw")
    r = nominal_rotation(rig)
    index = dof_index(rig)
    assert all(r[index[n]] == 1.0 for n in ("motor", "pinion", "gear", "load"))  # 32:32
    assert r[index["out_a.shaft_x"]] == 0.0
    hz, p = ramp(5.0, 15.0, 2.0)
    model = build_model(with_speed(rig, hz, p), draw_slips(rig, jax.random.key(0)), t_start=0.1)
    alpha = 2 * np.pi * 10.0 / 2.0  # rad/s^2
    mass = np.asarray(assemble(rig).mass)
    f = np.asarray(model.inertial_forces(jnp.asarray(1.0)))
    np.testing.assert_allclose(f, -mass * r * alpha, rtol=1e-12, atol=1e-15)
    assert np.all(np.asarray(model.inertial_forces(jnp.asarray(0.05))) == 0.0)  # settling
    const = build_model(rig, draw_slips(rig, jax.random.key(0)))
    assert np.all(np.asarray(const.inertial_forces(jnp.asarray(1.0))) == 0.0)


def test_tacho_pulses_are_whole_revolutions():
    hz, p = PROFILES["updown"]
    t = tacho_times(hz, p, T_START, T_START + 1.9, T_START)
    for tk in t[::7]:
        assert abs(_theta(hz, p, tk + T_START) / (2 * np.pi) - round(
            _theta(hz, p, tk + T_START) / (2 * np.pi))) < 1e-9
    # one pulse per revolution turned over the record, no more, no less
    turns = (_theta(hz, p, T_START + 1.9) - _theta(hz, p, T_START)) / (2 * np.pi)
    assert abs(len(t) - turns) <= 1.0
    assert np.all(np.diff(t) > 0)


def test_simulated_signal_carries_tacho_and_shaft_angle():
    rig = jg.rig("cwru")
    hz = float(rig.operating.shaft_hz)
    h, p = ramp(hz, 1.5 * hz, 0.1)
    sig = jg.simulate(with_speed(rig, h, p), duration=0.1, fs=20000.0)
    assert sig.shaft_angle.shape == sig.accel.shape
    t0 = sig.meta["settle"]
    for k in (0, 777, 1999):
        assert abs(sig.shaft_angle[k] - _theta_at(h, p, t0, sig.t[k])) < 1e-9
    pulse_angle = np.interp(sig.tacho, sig.t, sig.shaft_angle)
    np.testing.assert_allclose(pulse_angle / (2 * np.pi), np.round(pulse_angle / (2 * np.pi)),
                               atol=1e-4)


def _theta_at(hz, p, t_start, tau):
    return 2 * np.pi * scipy.integrate.quad(
        lambda s: _speed_hz(hz, p, s - t_start), 0.0, t_start + tau, epsabs=1e-13,
        epsrel=1e-13, limit=200)[0]


def test_float32_run_up_is_close_to_float64():
    rig = jg.with_fault(jg.rig("cwru"), "de", jg.fault("inner", 0.2e-3))
    hz = float(rig.operating.shaft_hz)
    r = with_speed(rig, *ramp(hz, 1.5 * hz, 0.05))
    a = jg.simulate(r, duration=0.05, fs=48000.0).accel
    b = jg.simulate(r, duration=0.05, fs=48000.0, precision="float32").accel
    assert np.all(np.isfinite(b))
    rms = np.sqrt(np.mean(a**2))
    assert abs(np.sqrt(np.mean(b**2)) / rms - 1) < 0.05
    # the fault impulses fall at the same times: the envelopes (1 ms means) correlate
    box = np.ones(48) / 48
    ea, eb = (np.convolve(x**2, box, "valid") for x in (a, b))
    ea, eb = ea - ea.mean(), eb - eb.mean()
    assert np.dot(ea, eb) / np.sqrt(np.dot(ea, ea) * np.dot(eb, eb)) > 0.9


def test_parse_speed_forms_and_errors(tmp_path):
    assert parse_speed("constant:12", 1.0)[0] == 12.0
    hz, p = parse_speed("ramp:5:15", 2.0)
    assert hz == 5.0 and np.allclose(p.times[:2], [0, 2]) and np.allclose(p.factors[:2], [1, 3])
    hz, p = parse_speed("sine:10:0.1:2", 1.0)
    assert (hz, float(p.sine_depth), float(p.sine_hz)) == (10.0, 0.1, 2.0)
    hz, p = parse_speed("updown:5:10", 2.0)
    assert np.allclose(p.times[:3], [0, 1, 2]) and np.allclose(p.factors[:3], [1, 2, 1])
    f = tmp_path / "s.csv"
    f.write_text("time_s,speed_hz\n0,4\n1,8\n")
    hz, p = parse_speed(f"table:{f}", 1.0)
    assert hz == 4.0 and np.allclose(p.factors[:2], [1, 2])
    for bad in ("warp:1", "ramp:5", "ramp:a:b", "sine:10:1.5:2", "ramp:-5:5", "table:"):
        with pytest.raises(jg.ParameterError):
            parse_speed(bad, 1.0)
    with pytest.raises(jg.ParameterError, match="positive"):
        h, p = sine_speed(10.0, 0.1, 1.0)
        jg.simulate(with_speed(jg.rig("cwru"), h, eqx.tree_at(lambda x: x.sine_depth, p, 1.5)))


def test_cli_speed_profile_writes_tacho_and_angle(tmp_path, capsys):
    from jaxgear.cli import main

    out = tmp_path / "ramp.npz"
    argv = ["simulate", "--rig", "cwru", "--duration", "0.05", "--fs", "12000", "--plot",
            "none", "--speed-profile", "ramp:20:40", "--out", str(out)]
    assert main(argv) == 0
    import json

    with np.load(out) as z:
        angle, pulses, ttl = z["shaft_angle"], z["tacho_times"], z["tacho"]
        meta = json.loads(str(z["meta"]))
    assert meta["speed_profile"] == "ramp:20:40" and meta["params"]["operating"]["shaft_hz"] == 20
    t = np.arange(angle.size) / 12000.0
    # the record runs 20 -> 40 Hz: the angle's slope at both ends
    assert abs(np.gradient(angle, t)[1] / (2 * np.pi) - 20.0) < 0.1
    assert abs(np.gradient(angle, t)[-2] / (2 * np.pi) - 40.0) < 0.1
    assert np.all(np.diff(pulses) > 0) and set(np.unique(ttl)) <= {0.0, 1.0}
    # both speeds at once is a one-line user error
    assert main([*argv[:-4], "--shaft-hz", "10", "--speed-profile", "ramp:20:40", "--out",
                 str(tmp_path / "x.npz")]) == 2
    assert "not both" in capsys.readouterr().err


# ------------------------------------------------------------ dataset profile keys

PROFILE_SPEC = """
[dataset]
rig = "cwru"
duration = 0.01
fs = 12000.0
settle = 0.005
n_samples = 4
chunk = 4
[set]
speed = 28.0
sine_hz = 50.0
[grid]
speed_end = [28.0, 42.0]
ramp_time = [0.005, 0.01]
[random]
sine_depth = { dist = "uniform", low = 0.0, high = 0.1 }
"""


def test_dataset_profile_keys_set_the_knots_per_sample():
    """speed_end / ramp_time give each sample the ramp's knots (as `ramp` builds them),
    sine_* are the profile's fluctuation; sample_rig and the program read the same."""
    import jaxgear.dataset as D
    from jaxgear.dataset._table import sample_rig

    spec = D.parse_spec(PROFILE_SPEC)
    lay = spec.layout
    leaves = lay.leaves(np.arange(4))
    cols = lay.cols
    for i in range(4):
        end, span = cols["speed_end"][i], cols["ramp_time"][i]
        _, want = ramp(28.0, end, span)
        np.testing.assert_allclose(leaves["operating.speed.times"][i], want.times, rtol=1e-15)
        np.testing.assert_allclose(leaves["operating.speed.factors"][i], want.factors, rtol=1e-15)
        r = sample_rig(spec, i)
        np.testing.assert_array_equal(r.operating.speed.factors, want.factors)
        assert float(r.operating.speed.sine_depth) == cols["operating.speed.sine_depth"][i]
        assert float(r.operating.speed.sine_hz) == 50.0
    assert 0.0 < cols["operating.speed.sine_depth"].max() < 0.1
    # constant (speed_end = speed) and ramped samples are values of one program
    assert lay.params[-2:] == ("operating.speed.times", "operating.speed.factors")


def test_dataset_profile_samples_share_one_compiled_chunk():
    """A chunk with constant-speed and ramped samples is one compilation; the ramp
    changes the signal, the constant sample equals the rig at constant speed."""
    import jaxgear.dataset as D
    from jaxgear.dataset._program import TRACES
    from jaxgear.dataset._table import sample_rig

    text = (
        PROFILE_SPEC.replace("ramp_time = [0.005, 0.01]\n", "")
        .replace(
            'sine_depth = { dist = "uniform", low = 0.0, high = 0.1 }',
            'slip_seed = { dist = "integers", low = 0, high = 1 }',
        )
        .replace("n_samples = 4\nchunk = 4", "n_samples = 2\nchunk = 2")
        .replace("sine_hz = 50.0\n", "")
    )
    spec = D.parse_spec(text)
    before = sum(TRACES.values())
    const, ramped = (D.generate_sample(spec, i) for i in range(2))
    assert sum(TRACES.values()) - before == 1
    assert np.all(np.isfinite(const)) and np.all(np.isfinite(ramped))
    assert np.max(np.abs(ramped - const)) > 1e-3 * np.max(np.abs(const))
    assert np.allclose(np.asarray(sample_rig(spec, 0).operating.speed.factors), 1.0)


@pytest.mark.parametrize(
    "tables, message",
    [
        ("[set]\nramp_time = 0.5", "ramp_time needs speed_end"),
        ('[set]\nspeed_end = 10.0\n"operating.speed.factors" = [1, 2, 2, 2]', "drop operating"),
        ("[grid]\nspeed_end = [10.0, -1.0]", r"sample 1 \(speed_end=-1.0\): speed_end must be > 0"),
        ("[set]\nsine_depth = 0.5\n[grid]\nspeed_end = [14.0, 2.0]", "speed must stay positive"),
    ],
)
def test_dataset_profile_key_errors(tables, message):
    import jaxgear.dataset as D

    head = '[dataset]\nrig = "cwru"\nduration = 0.01\nfs = 12000.0\nn_samples = 2\n'
    with pytest.raises(jg.ParameterError, match=message):
        D.parse_spec(head + tables.replace("[set]", "[set]\nspeed = 28.0", 1))


def test_dataset_tacho_follows_each_samples_profile():
    """sample_tacho: the pulses of a ramped sample are whole turns of the closed-form
    angle (pulse k at 2 pi (k0 + k)), their count is the profile's integral, and the
    channel is the one `simulate` saves for the sample's rig."""
    import jaxgear.dataset as D

    text = PROFILE_SPEC.replace("duration = 0.01", "duration = 0.5")
    spec = D.parse_spec(text.replace("ramp_time = [0.005, 0.01]", "ramp_time = [0.25, 0.5]"))
    t = np.arange(spec.layout.plan.n_out) / spec.fs
    for i in (0, 3):  # constant, and 28 -> 42 Hz over 0.5 s (nothing is simulated)
        angle, pulses = jg.sample_tacho(spec, i)
        assert angle.shape == t.shape and np.all(np.diff(angle) > 0)
        rig = jg.sample_rig(spec, i)
        hz, prof = float(rig.operating.shaft_hz), rig.operating.speed
        t0 = spec.layout.plan.n_settle * spec.layout.dt  # model time of the first sample
        theta = np.asarray(jg.shaft_angle(hz, prof, t0 + pulses, t0))
        np.testing.assert_allclose(theta / (2 * np.pi), np.round(theta / (2 * np.pi)), atol=1e-9)
        ends = t0 + np.array([0.0, t[-1] + 1 / spec.fs])
        turns = np.floor(np.asarray(jg.shaft_angle(hz, prof, ends, t0)) / (2 * np.pi))
        assert len(pulses) == int(turns[1] - turns[0]) >= 13
        want = np.asarray(jg.shaft_angle(hz, prof, t0 + t, t0))
        np.testing.assert_allclose(angle, want, rtol=1e-12)
