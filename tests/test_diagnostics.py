"""Diagnostics: kurtogram and SK oracles, agreement with scipy, loaders, real records,
differentiability, and the `jaxgear diagnose` command."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal

import jaxgear as jg
from jaxgear.cli import main
from jaxgear.diagnostics._kurtogram import kurtogram, spectral_kurtosis
from jaxgear.diagnostics._loaders import load
from jaxgear.diagnostics._verdict import diagnose, estimate_shaft_speed


def _impulses_in_noise(fs=12000.0, f_res=3000.0, period=0.01, n=2**15, snr=1.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(400) / fs
    ring = np.exp(-t * 2 * np.pi * f_res * 0.03) * np.sin(2 * np.pi * f_res * t)
    x = np.zeros(n)
    for start in np.arange(0, n - 400, int(period * fs)):
        x[start : start + 400] += ring
    return x + snr * np.std(x) * rng.normal(size=n), fs, f_res


def test_kurtogram_finds_the_excited_resonance():
    x, fs, f_res = _impulses_in_noise()
    kg = kurtogram(x, fs, max_level=5)
    assert kg.band[0] <= f_res <= kg.band[1]
    assert kg.value > 1.0


def test_spectral_kurtosis_of_gaussian_noise_is_near_zero():
    x = np.random.default_rng(1).normal(size=2**16)
    _, sk = spectral_kurtosis(x, 10000.0, nperseg=256)
    assert abs(float(np.mean(np.asarray(sk)[2:-2]))) < 0.05
    kg = kurtogram(x, 10000.0, max_level=4)
    assert max(np.max(np.abs(r)) for r in kg.kurtosis) < 0.3


def test_psd_matches_scipy_welch():
    x = np.random.default_rng(2).normal(size=10000)
    f, p = jg.welch_psd(x, 5000.0, nperseg=1024)
    fr, pr = scipy.signal.welch(x, 5000.0, nperseg=1024)
    np.testing.assert_allclose(f, fr)
    np.testing.assert_allclose(np.asarray(p), pr, rtol=1e-10)  # same estimator


def test_ses_matches_scipy_hilbert_envelope():
    # an AM carrier with an integer number of periods: the envelope spectrum has a line at
    # the modulation frequency of known height; compare with scipy's Hilbert envelope
    fs, n = 10000.0, 10000
    t = np.arange(n) / fs
    x = (1 + 0.5 * np.cos(2 * np.pi * 50 * t)) * np.cos(2 * np.pi * 2000 * t)
    f, s = jg.squared_envelope_spectrum(x, fs, (1000.0, 3000.0))
    env2 = np.abs(scipy.signal.hilbert(x)) ** 2
    ref = np.abs(np.fft.rfft(env2 - env2.mean())) / n
    k = int(np.argmin(np.abs(f - 50)))
    assert float(np.asarray(s)[k]) == pytest.approx(ref[k], rel=1e-3)  # 1.0 exactly: (1+...)^2
    assert ref[k] == pytest.approx(0.5, rel=1e-6)
    low = f < 500
    np.testing.assert_allclose(np.asarray(s)[low], ref[low], atol=1e-3)


def test_loss_spectra_are_differentiable():
    x = jnp.asarray(np.random.default_rng(3).normal(size=4096))

    def psd_band(x):
        f, p = jg.welch_psd(x, 10000.0, nperseg=512)
        return jnp.sum(jnp.log(p[(f > 1000) & (f < 3000)]))

    def ses_lines(x):
        f, s = jg.squared_envelope_spectrum(x, 10000.0, (1000.0, 3000.0))
        return jnp.sum(s[np.array([10, 20, 30])])

    for fn in (psd_band, ses_lines):
        g = jax.grad(fn)(x)
        assert np.all(np.isfinite(np.asarray(g))) and float(jnp.max(jnp.abs(g))) > 0


EXPECTED = {
    "cwru/12k_Drive_End_IR007_0_105.mat": "inner",
    "cwru/12k_Drive_End_IR021_0_209.mat": "inner",
    "cwru/12k_Drive_End_OR007@6_0_130.mat": "outer",
    "cwru/12k_Drive_End_OR021@6_0_234.mat": "outer",
    "cwru/normal_0_97.mat": "none",
    "mfpt/InnerRaceFault_vload_3.mat": "inner",
    "mfpt/OuterRaceFault_vload_3.mat": "outer",
}


def _diagnose_file(path):
    rec = load(path)
    g = jg.bearing("mfpt" if rec.meta["format"] == "mfpt" else "skf6205")
    return diagnose(rec.signal, rec.fs, g, rec.shaft_hz)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_measured_records_are_diagnosed_as_documented(data_dir, name):
    d = _diagnose_file(data_dir / name)
    assert d.verdict == EXPECTED[name], (d.scores, d.band_hz)
    if EXPECTED[name] != "none":
        assert d.margin_db >= 3.0


def test_ball_records_as_the_literature_reports_them(data_dir):
    # data README (and Smith & Randall 2015): 118 shows no ball signature but a BPFO
    # line; 222 shows only a weak 2xBSF. We check the tool sees the same, nothing more.
    d118 = _diagnose_file(data_dir / "cwru/12k_Drive_End_B007_0_118.mat")
    assert d118.verdict != "ball" and d118.lines["bpfo"]["db"] >= 15.0
    d222 = _diagnose_file(data_dir / "cwru/12k_Drive_End_B021_0_222.mat")
    fund = {k: d222.lines[k]["db"] for k in ("bpfo", "bpfi", "bsf", "2xbsf")}
    assert max(fund, key=fund.get) == "2xbsf" and fund["2xbsf"] < 20.0


def test_loaders_name_what_they_expected(tmp_path, data_dir):
    rec = load(data_dir / "cwru/normal_0_97.mat")
    assert rec.fs == 48000.0 and rec.signal.size == 243938  # the 48 kHz baseline
    assert load(data_dir / "cwru/12k_Drive_End_B007_0_118.mat", channel="BA").signal.size > 0
    with pytest.raises(jg.ParameterError, match="no CWRU channel 'BA'"):
        load(data_dir / "cwru/normal_0_97.mat", channel="BA")
    np.save(tmp_path / "x.npy", np.zeros(100))
    with pytest.raises(jg.ParameterError, match="give --fs"):
        load(tmp_path / "x.npy")
    assert load(tmp_path / "x.npy", fs=1000.0).fs == 1000.0
    (tmp_path / "x.txt").write_text("1,2,3")
    with pytest.raises(jg.ParameterError, match="unknown format"):
        load(tmp_path / "x.txt")
    (tmp_path / "bad.mat").write_text("not a mat file")
    with pytest.raises(jg.ParameterError, match="not a readable MATLAB"):
        load(tmp_path / "bad.mat")
    np.savetxt(tmp_path / "x.csv", np.arange(64.0), delimiter=",")
    assert load(tmp_path / "x.csv", fs=10.0).signal.size == 64
    np.savez(tmp_path / "y.npz", other=np.zeros(64))
    with pytest.raises(jg.ParameterError, match="no array 'accel'"):
        load(tmp_path / "y.npz")


def test_shaft_speed_estimate_finds_a_drifted_speed():
    fs, n = 12000.0, 120000
    t = np.arange(n) / fs
    true = 29.93
    x = sum(np.sin(2 * np.pi * h * true * t) / h for h in range(1, 6))
    x = x + np.random.default_rng(0).normal(size=n)
    assert estimate_shaft_speed(x, fs, 29.95) == pytest.approx(true, abs=0.01)


def test_cli_diagnose_writes_json(data_dir, tmp_path, capsys):
    out = tmp_path / "d.json"
    path = data_dir / "cwru/12k_Drive_End_OR007@6_0_130.mat"
    assert main(["diagnose", str(path), "--json", str(out), "--plot", str(tmp_path / "d.png")]) == 0
    d = json.loads(out.read_text())
    for key in ("fs", "shaft_hz", "band_hz", "kurtosis", "lines", "verdict"):
        assert key in d
    assert d["verdict"] == "outer" and set(d["lines"]["bpfo"]) >= {"hz", "db"}
    assert (tmp_path / "d.png").stat().st_size > 10_000
    assert main(["diagnose", str(tmp_path / "missing.mat")]) == 2
    assert main(["diagnose", str(path), "--geometry", "9,7.94"]) == 2
    assert "jaxgear: error:" in capsys.readouterr().err


def test_prewhitening_flattens_the_spectrum_and_orders_scale():
    from jaxgear.diagnostics._verdict import orders, prewhiten

    x = np.convolve(np.random.default_rng(4).normal(size=4096), [1.0, 0.9, 0.5], mode="same")
    mag = np.abs(np.fft.fft(prewhiten(x)))
    assert np.allclose(mag[1:], mag[1], rtol=1e-9)  # unit magnitude at every frequency
    np.testing.assert_allclose(orders([29.95, 107.36], 29.95), [1.0, 3.5847], rtol=1e-4)


def test_psd_comparison_plot(tmp_path):
    from jaxgear.diagnostics._plot import plot_psd_comparison

    rng = np.random.default_rng(5)
    plot_psd_comparison(
        rng.normal(size=8192),
        2 * rng.normal(size=8192),
        10000.0,
        str(tmp_path / "c.png"),
        labels=("healthy", "faulty"),
    )
    assert (tmp_path / "c.png").stat().st_size > 10_000
