"""The sensor background (`jaxgear.BackgroundTerm`): its PSD against the closed form,
its wiring in the simulator (exactly the seeded draw, only on its block's sensor), its
parameters (TOML, validation, fittable), and `identification.fit_modes` recovering a
known term beside a known mode."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal

import jaxgear as jg
from jaxgear import BackgroundTerm, SensorMode

FS = 24000.0


def test_band_shape_closed_form():
    f0, z = 3000.0, 0.04
    shape = lambda f: float(jg.background_shape(jnp.asarray(f), f0, z))  # noqa: E731
    assert shape(f0) == pytest.approx(1.0, abs=1e-12)
    lo, hi = f0 * (np.sqrt(1 + z * z) - z), f0 * (np.sqrt(1 + z * z) + z)
    assert shape(lo) == pytest.approx(0.5, abs=1e-9) and shape(hi) == pytest.approx(0.5, abs=1e-9)
    assert shape(0.0) == 0.0 and shape(1e7) < 1e-6
    terms = {"a": BackgroundTerm(f0, z, 2.0), "b": BackgroundTerm(800.0, 0.2, 0.5)}
    f = np.array([500.0, 800.0, 3000.0])
    want = 2.0 * np.asarray(jg.background_shape(f, f0, z)) + 0.5 * np.asarray(
        jg.background_shape(f, 800.0, 0.2)
    )
    np.testing.assert_allclose(np.asarray(jg.background_psd(f, terms)), want, rtol=1e-12)
    assert np.all(np.asarray(jg.background_psd(f, {})) == 0.0)


def test_background_noise_has_the_closed_form_psd():
    """Welch of a long draw against `background_psd`: the mean log ratio within the
    log-chi^2 bias, the band powers within 3 %."""
    terms = {"a": BackgroundTerm(3000.0, 0.03, 1e-2), "b": BackgroundTerm(900.0, 0.15, 4e-3)}
    with jax.enable_x64(True):
        x = np.asarray(jg.background_noise(jax.random.key(4), 2**19, FS, terms))
    f, p = scipy.signal.welch(x, FS, nperseg=1024)
    m = np.asarray(jg.background_psd(f, terms))
    band = (f > 200) & (f < 8000)
    ratio_db = 10 * np.log10(p[band] / m[band])
    # 1023 segments: each bin's log scatter is about 4.34 / sqrt(1023 / 1.9) = 0.19 dB
    assert abs(np.mean(ratio_db)) < 0.1 and np.sqrt(np.mean(ratio_db**2)) < 0.4
    for lo, hi in ((700, 1100), (2800, 3200)):
        sel = (f >= lo) & (f <= hi)
        assert p[sel].sum() == pytest.approx(m[sel].sum(), rel=0.03)
    # differentiable in every field, finite at the DC bin where the PSD is 0
    def energy(fr, z, level):
        terms = {"a": BackgroundTerm(fr, z, level)}
        return jnp.sum(jg.background_noise(jax.random.key(4), 4096, FS, terms) ** 2)

    with jax.enable_x64(True):
        g = jax.grad(energy, argnums=(0, 1, 2))(3000.0, 0.03, 1e-2)
    assert all(np.isfinite(float(v)) and float(v) != 0.0 for v in g), g
    # float32 in, float32 out (the simulator's float32 precision)
    x32 = jg.background_noise(jax.random.key(4), 64, FS, terms, jnp.float32)
    assert x32.dtype == jnp.float32 and bool(jnp.all(jnp.isfinite(x32)))


def test_decimation_response_is_the_filter_that_decimate_applies():
    """White noise at the integration rate through the public `jaxgear.decimate`: its
    Welch PSD at the output rate over the input's is ``decimation_response ** 2``, in
    the pass band, over the -6 dB point at 0.45 fs and down the transition band (-20 to
    -40 dB), where a background drawn at the output rate is now attenuated as the
    impacts are; the simulator's FFT evaluation on its draw grid gives the same values."""
    from jaxgear._sim.simulate import response_on_rfft_grid

    n_sub, fs = 5, 12000.0
    with jax.enable_x64(True):
        w = jax.random.normal(jax.random.key(0), (2**20,), jnp.float64)
        y = np.asarray(jg.decimate(w, n_sub))
    f, p = scipy.signal.welch(y, fs, nperseg=512)
    want = jg.decimation_response(f, fs, n_sub) ** 2 * (2.0 / (fs * n_sub))  # white: 2 / fs_in
    for lo, hi in ((300.0, 4500.0), (5300.0, 5500.0), (5600.0, 5800.0)):
        sel = (f >= lo) & (f <= hi)
        assert p[sel].sum() == pytest.approx(want[sel].sum(), rel=0.05), (lo, hi)
    assert jg.decimation_response(0.45 * fs, fs, n_sub) == pytest.approx(0.5, abs=1e-3)
    assert jg.decimation_response(0.49 * fs, fs, n_sub) < 0.01
    assert np.all(jg.decimation_response(f, fs, 1) == 1.0)  # no filter without decimation
    for n in (1000, 1001, 20):  # 20 samples: shorter than the filter's taps
        direct = jg.decimation_response(np.fft.rfftfreq(n, 1.0), 1.0, n_sub)
        np.testing.assert_allclose(response_on_rfft_grid(n, n_sub), direct, rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def cwru_runs():
    """Short CWRU runs on seed 3: the rig as built, with a silent term, with a live
    term on the drive end, and with the same term on both ends (both channels saved)."""

    with jax.enable_x64(True):
        base = jg.rig("cwru")
        term = BackgroundTerm(2000.0, 0.1, 1e-3)
        silent = jg.with_background(base, "de", {"b1": BackgroundTerm(2000.0, 0.1, 0.0)})
        live = jg.with_background(base, "de", {"b1": term})
        both = jg.with_background(live, "fe", {"b1": term})
        kw = dict(duration=0.05, fs=FS, seed=3, channels=("fe.res_y",))
        runs = {n: jg.simulate(r, **kw) for n, r in
                (("base", base), ("silent", silent), ("live", live), ("both", both))}  # fmt: skip
        # the draw the simulator must add: seed 3's key folded with the background's tag
        # (slips use the key, the bearing force fold 1), then the block's place in the
        # rig, seen through the anti-alias filter of the run's steps per sample
        n = runs["base"].accel.shape[0]
        n_sub = round(1.0 / (FS * runs["base"].meta["dt"]))
        assert n_sub > 1  # the filter is in the path
        response = jg.decimation_response(np.fft.rfftfreq(n, 1.0 / FS), FS, n_sub)
        want = {}
        for b in ("de", "fe"):
            key = jax.random.fold_in(jax.random.fold_in(jax.random.key(3), jg.BACKGROUND_STREAM),
                                     list(base.blocks).index(b))  # fmt: skip
            want[b] = np.asarray(jg.background_noise(key, n, FS, {"b1": term}, None, response))
    return runs, want


def test_the_simulator_adds_exactly_the_seeded_draw_to_its_block_sensor(cwru_runs):
    runs, want = cwru_runs
    base, live, both = runs["base"], runs["live"], runs["both"]
    peak = np.abs(base.accel).max()
    np.testing.assert_allclose(runs["silent"].accel, base.accel, rtol=0, atol=1e-9 * peak)
    np.testing.assert_allclose(live.accel - base.accel, want["de"], rtol=0, atol=1e-9 * peak)
    assert np.std(want["de"]) > 0.01 * np.std(base.accel)  # the term is not negligible here
    fe = "fe.res_y"  # the other block's sensor reads no drive-end background
    fe_peak = np.abs(base.channels[fe]).max()
    np.testing.assert_allclose(live.channels[fe], base.channels[fe], rtol=0, atol=1e-9 * fe_peak)
    # the same term on both blocks: each its own draw
    np.testing.assert_allclose(both.channels[fe] - base.channels[fe], want["fe"], rtol=0,
                               atol=1e-9 * fe_peak)  # fmt: skip
    assert abs(np.corrcoef(want["de"], want["fe"])[0, 1]) < 0.2


def test_background_survives_toml_is_validated_and_fittable():
    rig = jg.with_background(jg.rig("cwru"), "de", {"b1": BackgroundTerm(600.0, 0.2, 3e-4)})
    text = jg.to_toml(rig)
    section = text.split("[blocks.de.background.b1]")[1]
    assert "[A]" in section and "(m/s^2)^2/Hz" in section
    back = jg.load_config(text)  # a plain cwru rig gets the term from the file
    assert float(back.blocks["de"].background["b1"].psd) == pytest.approx(3e-4)
    assert "blocks.de.background.b1.psd" in jg.fittable_paths(back)
    with pytest.raises(jg.ParameterError, match="zeta"):
        jg.with_background(jg.rig("cwru"), "de", {"b1": BackgroundTerm(600.0, 1.5, 1e-3)})
    with pytest.raises(jg.ParameterError, match="psd"):
        jg.with_background(jg.rig("cwru"), "de", {"b1": BackgroundTerm(600.0, 0.1, -1.0)})
    with pytest.raises(jg.ParameterError, match="BackgroundTerm"):
        jg.with_background(jg.rig("cwru"), "de", {"b1": SensorMode(600.0)})
    with pytest.raises(jg.ParameterError, match="no bearing block"):
        jg.with_background(jg.rig("cwru"), "xx", {})
    with pytest.raises(jg.ParameterError, match="freq_hz"):
        jg.validate_rig(jg.set_path(rig, "blocks.de.background.b1.freq_hz", 0.0))


@pytest.fixture(scope="module")
def mode_and_background_record():
    """A 'measured' record of the excited CWRU rig with a known mode and a known
    background term (a broad one at 900 Hz, where the bearing path is weak), and its fit
    from the rig without either at twice the force PSD."""
    import identification as idf

    with jax.enable_x64(True):
        base = idf.with_excitation(jg.rig("cwru"), band=10800.0, psd=1.0)
        mode = {"m1": SensorMode(3000.0, 0.02, 4.0)}
        bg = {"b1": BackgroundTerm(900.0, 0.15, 0.0)}
        probe = jg.simulate(base, duration=0.4, fs=FS, seed=5).accel
        f, p = scipy.signal.welch(probe, FS, nperseg=512)
        bg["b1"] = BackgroundTerm(900.0, 0.15, 30.0 * float(np.interp(900.0, f, p)))  # +15 dB
        truth = jg.with_background(jg.with_modes(base, "de", mode), "de", bg)
        meas = jg.simulate(truth, duration=0.4, fs=FS, seed=5).accel
        target = idf.make_target(meas, FS, band=(500.0, 10000.0), nperseg=512)
        start = jg.set_path(base, "operating.force_psd", 2.0)
        fitted = idf.fit_modes(start, target, 1, n_background=1, duration=0.4, seed=6)
    return truth, meas, target, start, fitted


def test_fit_modes_recovers_a_known_background_term_beside_a_mode(mode_and_background_record):
    truth, _, _, _, res = mode_and_background_record
    assert res.converged, res.message
    assert res.rms_db["de.res_y"] < 1.5, res.rms_db
    assert res.level_db[0] == pytest.approx(-3.01, abs=0.6)
    rep = res.report()
    assert rep["modes_at_bounds"] == 0 and rep["background_at_bounds"] == 0, rep
    assert [h.get("added", "").split(" ")[0] for h in res.history[1:]] in (
        ["mode", "background"], ["background", "mode"])  # fmt: skip
    got, want = res.rig.blocks["de"].background["b1"], truth.blocks["de"].background["b1"]
    assert float(got.freq_hz) == pytest.approx(900.0, rel=0.05)
    assert float(got.zeta) == pytest.approx(0.15, rel=0.3)
    assert 10 * np.log10(float(got.psd) / float(want.psd)) == pytest.approx(0.0, abs=1.5)
    m = res.rig.blocks["de"].modes["m1"]
    assert float(m.freq_hz) == pytest.approx(3000.0, rel=0.01)
    assert float(m.gain) == pytest.approx(4.0, rel=0.3)


def test_calibrating_the_force_beside_a_background_solves_for_its_level(
    mode_and_background_record,
):
    """`calibrate_excitation` on the true rig at twice its force PSD returns the true
    level: the background does not scale with the force, so the level is solved with it
    added, not scaled by the mean gap (which counts the background's power as the
    force's)."""
    import identification as idf

    truth, _, target, _, _ = mode_and_background_record
    with jax.enable_x64(True):
        doubled = jg.set_path(truth, "operating.force_psd", 2.0)
        got = float(idf.calibrate_excitation(doubled, target, duration=0.2).operating.force_psd)
    assert 10 * np.log10(got) == pytest.approx(0.0, abs=0.6), got


def test_fitted_background_holds_on_a_fresh_seed(mode_and_background_record):
    """The fitted rig simulated on a fresh seed (the background drawn in the time
    domain, not the closed form) matches the record as well as the truth does, and
    clearly better than the fit without a background term."""
    import identification as idf

    truth, meas, target, start, res = mode_and_background_record
    with jax.enable_x64(True):
        kw = dict(duration=0.4, fs=FS, seed=7)

        def rms(rig):
            return idf.log_psd_distance(jg.simulate(rig, **kw).accel, meas, FS,
                                        target.band, 512) ** 0.5  # fmt: skip

        d_fit, d_truth = rms(res.rig), rms(truth)
        no_bg = jg.with_background(res.rig, "de", {})
    assert d_fit < d_truth + 0.3, (d_fit, d_truth)
    assert rms(no_bg) > d_fit + 1.0
