"""Diagnostics: kurtogram and SK oracles, agreement with scipy, loaders, real records,
differentiability, and the `jaxgear diagnose` command."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal

import jaxgear as jg
from jaxgear._diagnostics import diagnose, estimate_shaft_speed
from jaxgear._kurtogram import kurtogram, spectral_kurtosis
from jaxgear._loaders import load
from jaxgear.cli import main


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


LABELS = {  # the file's fault (from its name); the default chain, bearing by end
    "cwru/12k_Drive_End_IR007_0_105.mat": "inner",
    "cwru/12k_Drive_End_IR021_0_209.mat": "inner",
    "cwru/12k_Drive_End_IR028_0_3001.mat": "inner",
    "cwru/12k_Drive_End_OR007@6_0_130.mat": "outer",
    "cwru/12k_Drive_End_OR014@6_0_197.mat": "outer",
    "cwru/12k_Drive_End_OR021@6_0_234.mat": "outer",
    "cwru/48k_Drive_End_OR007@3_0_148.mat": "outer",
    "cwru/12k_Drive_End_B007_0_118.mat": "ball",
    "cwru/12k_Drive_End_B014_0_185.mat": "ball",
    "cwru/12k_Drive_End_B021_0_222.mat": "ball",
    "cwru/48k_Drive_End_B021_0_226.mat": "ball",
    "cwru/12k_Fan_End_IR007_0_278.mat": "inner",
    "cwru/12k_Fan_End_OR007@12_0_302.mat": "outer",
    "cwru/12k_Fan_End_B007_0_282.mat": "ball",
    "cwru/normal_0_97.mat": "none",
    "mfpt/InnerRaceFault_vload_3.mat": "inner",
    "mfpt/OuterRaceFault_vload_3.mat": "outer",
}
# measured with the default chain (README table): right, except these, which it leaves
# at ``none`` (no clear family) rather than name a wrong one; 118 shows BPFO (data README)
UNRESOLVED = {
    "cwru/12k_Drive_End_IR028_0_3001.mat",
    "cwru/12k_Drive_End_OR014@6_0_197.mat",
    "cwru/12k_Fan_End_OR007@12_0_302.mat",
    "cwru/12k_Fan_End_B007_0_282.mat",
}
OTHER_FAULT = {"cwru/12k_Drive_End_B007_0_118.mat": "outer"}
# known wrong family with the default chain (reported in the README, kept visible):
# 3001 (inner, 0.028 in) reads ball by 2.1 dB; strict, so a fix shows up as a failure
KNOWN_WRONG = {"cwru/12k_Drive_End_IR028_0_3001.mat"}
CWRU_SPEED_RANGE = (1720 / 60, 1800 / 60)


def _diagnose_file(path):
    rec = load(path, channel="FE" if "Fan_End" in str(path) else None)
    name = "mfpt" if rec.meta["format"] == "mfpt" else "skf6205"
    g = jg.bearing("skf6203" if "Fan_End" in str(path) else name)
    return diagnose(rec.signal, rec.fs, g, rec.shaft_hz, speed_range=CWRU_SPEED_RANGE)


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.xfail(strict=True, reason="known miss (README)"))
        if n in KNOWN_WRONG
        else n
        for n in sorted(LABELS)
    ],
)
def test_measured_records_verdict_and_margin(data_dir, name):
    d = _diagnose_file(data_dir / name)
    print(f"{name}: verdict {d.verdict}, margin {d.margin_db:.1f} dB, {d.route} {d.band_hz}")
    want = OTHER_FAULT.get(name, LABELS[name])
    if name in UNRESOLVED:
        assert d.verdict == "none", (d.verdict, d.scores)  # never a wrong family
    else:
        assert d.verdict == want, (d.scores, d.band_hz)
        if want != "none":
            assert d.margin_db >= 2.0
    json.dumps(d.as_dict(), allow_nan=False)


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


def test_tacholess_speed_within_half_a_percent_of_the_file(data_dir):
    from jaxgear._diagnostics import estimate_speed_range

    for name in ("12k_Drive_End_OR007@6_0_130.mat", "12k_Drive_End_B021_0_222.mat"):
        rec = load(data_dir / "cwru" / name)  # its RPM is not used: the search is 1720-1800
        speed, info = estimate_speed_range(rec.signal, rec.fs, *CWRU_SPEED_RANGE)
        assert speed == pytest.approx(rec.shaft_hz, rel=0.005)
        assert 0 < info["confidence"] <= 1
        d = diagnose(rec.signal, rec.fs, jg.bearing("skf6205"), None, speed_range=CWRU_SPEED_RANGE)
        assert d.speed["source"] == "estimated" and d.shaft_hz == pytest.approx(
            rec.shaft_hz, rel=0.005
        )


def test_record_without_speed_and_mismatched_variable(data_dir, tmp_path, capsys):
    path = data_dir / "cwru/12k_Drive_End_IR028_0_3001.mat"
    rec = load(path)
    assert rec.shaft_hz is None and rec.meta["variable"] == "X056_DE_time"
    assert rec.meta["record"] == "3001" and any("X056" in n for n in rec.meta["notes"])
    out = tmp_path / "d.json"
    assert main(["diagnose", str(path), "--json", str(out)]) == 0
    err = capsys.readouterr().err
    assert "X056_DE_time" in err and "no RPM" in err and "estimated from the spectrum" in err
    d = json.loads(out.read_text())
    assert d["speed"]["source"] == "estimated" and 1720 <= d["speed"]["rpm"] <= 1800
    assert d["notes"]  # its verdict: test_measured_records_verdict_and_margin (a known miss)


def test_fan_end_path(data_dir, tmp_path):
    out = tmp_path / "fe.json"
    path = data_dir / "cwru/12k_Fan_End_IR007_0_278.mat"
    assert main(["diagnose", str(path), "--bearing", "skf6203", "--channel", "FE",
                 "--json", str(out)]) == 0  # fmt: skip
    d = json.loads(out.read_text())
    assert d["verdict"] == "inner" and d["bearing"] == "skf6203"
    assert main(["diagnose", str(path), "--bearing", "skf6203", "--channel", "DE"]) == 0


def _series(fs, n, f0, amps, shaft, rng, res=3000.0):
    """Impacts at rate f0 (jittered 0.5 %) ringing at ``res``, amplitude modulated by
    ``amps(t)``, in noise."""
    t = np.arange(400) / fs
    ring = np.exp(-t * 2 * np.pi * res * 0.03) * np.sin(2 * np.pi * res * t)
    x = np.zeros(n)
    times = np.cumsum(rng.normal(1 / f0, 0.005 / f0, size=int(n / fs * f0) + 2))
    for tk in times[times < (n - 400) / fs]:
        i = int(tk * fs)
        x[i : i + 400] += amps(tk) * ring
    return x


def test_outer_series_with_a_misleading_line_near_bpfi():
    fs, n, shaft = 12000.0, 120000, 29.93
    rng = np.random.default_rng(7)
    g = jg.bearing("skf6205")
    bpfo, bpfi = 3.5848 * shaft, 5.4152 * shaft
    x = _series(fs, n, bpfo, lambda t: 1.0, shaft, rng)
    # a weaker impact series at BPFI with no shaft modulation (e.g. another source)
    x = x + _series(fs, n, bpfi, lambda t: 0.3, shaft, rng, res=4500.0)
    x = x + 0.5 * np.std(x) * rng.normal(size=n)
    d = diagnose(x, fs, g, shaft, estimate_speed=False)
    assert d.verdict == "outer", d.scores
    assert d.evidence["outer"]["harmonics"] > 10 and d.evidence["inner"]["sidebands"] < 10
    # an inner-race series, modulated once a shaft turn, with its sidebands: inner
    y = _series(fs, n, bpfi, lambda t: 1 + 0.8 * np.cos(2 * np.pi * shaft * t), shaft, rng)
    y = y + 0.5 * np.std(y) * rng.normal(size=n)
    d = diagnose(y, fs, g, shaft, estimate_speed=False)
    assert d.verdict == "inner" and d.evidence["inner"]["sidebands"] > 10, d.scores


def test_drs_removes_a_discrete_line_and_keeps_the_impacts():
    from jaxgear._drs import drs

    fs, n = 12000.0, 120000
    rng = np.random.default_rng(8)
    imp = _series(fs, n, 107.0, lambda t: 1.0, 30.0, rng)
    tone = 5 * np.std(imp) * np.sin(2 * np.pi * 1234.5 * np.arange(n) / fs)
    r, det = drs(imp + tone, fs)
    assert np.corrcoef(det, tone)[0, 1] > 0.95
    assert np.std(r - imp) < 0.5 * np.std(imp)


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
    from jaxgear._diagnostics import orders, prewhiten

    x = np.convolve(np.random.default_rng(4).normal(size=4096), [1.0, 0.9, 0.5], mode="same")
    mag = np.abs(np.fft.fft(prewhiten(x)))
    assert np.allclose(mag[1:], mag[1], rtol=1e-9)  # unit magnitude at every frequency
    np.testing.assert_allclose(orders([29.95, 107.36], 29.95), [1.0, 3.5847], rtol=1e-4)


def test_psd_comparison_plot(tmp_path):
    from jaxgear._plot import plot_psd_comparison

    rng = np.random.default_rng(5)
    plot_psd_comparison(
        rng.normal(size=8192),
        2 * rng.normal(size=8192),
        10000.0,
        str(tmp_path / "c.png"),
        labels=("healthy", "faulty"),
    )
    assert (tmp_path / "c.png").stat().st_size > 10_000
