"""Diagnostics: kurtogram and SK oracles, agreement with scipy, loaders, real records,
differentiability, and the `jaxgear diagnose` command."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal
from synthetic import impact_series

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

    for fn in (psd_band, ses_lines):  # one program each (as in a jitted loss)
        g = jax.jit(jax.grad(fn))(x)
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


# Every shared record through the default chain (docs/diagnose_cwru.md, made by
# benchmarks/diagnose_cwru.py): the file's label, and what the method finds where the
# record shows another signature. 118 shows BPFO (data README). 197 (OR 0.014 @6) shows
# a strong comb at 5.385x shaft, stronger than its outer-race comb at BPFO (3.587x), but
# that comb lies on 1.5, 3 and 4.5 BPFO, nearer those than BPFI's multiples: an outer
# series alternating in strength, so outer (`explained_combs`); 302 (fan-end OR @12) shows
# the fan-end bearing's BPFI on FE and no BPFO. 185, 282 (ball) and 3001 show no family
# clearly: none, never a guess.
LABELS = {
    "cwru/12k_Drive_End_B007_0_118.mat": "ball",
    "cwru/12k_Drive_End_B014_0_185.mat": "ball",
    "cwru/12k_Drive_End_B021_0_222.mat": "ball",
    "cwru/12k_Drive_End_IR007_0_105.mat": "inner",
    "cwru/12k_Drive_End_IR021_0_209.mat": "inner",
    "cwru/12k_Drive_End_IR028_0_3001.mat": "inner",
    "cwru/12k_Drive_End_OR007@6_0_130.mat": "outer",
    "cwru/12k_Drive_End_OR014@6_0_197.mat": "outer",
    "cwru/12k_Drive_End_OR021@6_0_234.mat": "outer",
    "cwru/12k_Fan_End_B007_0_282.mat": "ball",
    "cwru/12k_Fan_End_IR007_0_278.mat": "inner",
    "cwru/12k_Fan_End_OR007@12_0_302.mat": "outer",
    "cwru/48k_Drive_End_B021_0_226.mat": "ball",
    "cwru/48k_Drive_End_OR007@3_0_148.mat": "outer",
    "cwru/normal_0_97.mat": "none",
    "mfpt/InnerRaceFault_vload_3.mat": "inner",
    "mfpt/OuterRaceFault_vload_3.mat": "outer",
}
SHOWS = {
    "cwru/12k_Drive_End_B007_0_118.mat": "outer",
    "cwru/12k_Fan_End_OR007@12_0_302.mat": "inner",
    "cwru/12k_Drive_End_B014_0_185.mat": "none",
    "cwru/12k_Fan_End_B007_0_282.mat": "none",
    "cwru/12k_Drive_End_IR028_0_3001.mat": "none",
}


def _diagnose_any(path):
    fe = "Fan_End" in path.name
    rec = load(path, channel="FE" if fe else None)
    name = "mfpt" if rec.meta["format"] == "mfpt" else ("skf6203" if fe else "skf6205")
    speed_range = tuple(r / 60 for r in jg.diagnostics.CWRU_SPEED_RANGE_RPM)
    return diagnose(rec.signal, rec.fs, jg.bearing(name), rec.shaft_hz, speed_range=speed_range)


@pytest.mark.parametrize("name", sorted(LABELS))
def test_every_shared_record(data_dir, name):
    d = _diagnose_any(data_dir / name)
    want = SHOWS.get(name, LABELS[name])
    assert d.verdict == want, (d.verdict, d.scores, d.evidence, d.band_hz)
    if want != "none":
        assert d.margin_db >= 3.0 and d.confidence in ("weak", "clear")
    assert set(d.evidence) == {"outer", "inner", "ball"}
    json.dumps(d.as_dict(), allow_nan=False)


# diagnose(confirm=True): a raw band's verdict must also lead in the record's random part
# (module notes of `_verdict`). Measured with benchmarks/diagnose_cwru.py --confirm: the
# fan-end outer-race 302, whose raw inner reading comes from discrete lines, reads none;
# clear inner and outer records keep their verdict, with the same family in the random part.
CONFIRMED = {
    "cwru/12k_Fan_End_OR007@12_0_302.mat": "none",
    "cwru/12k_Drive_End_IR021_0_209.mat": "inner",
    "cwru/12k_Drive_End_OR007@6_0_130.mat": "outer",
}


@pytest.mark.parametrize("name", sorted(CONFIRMED))
def test_confirmed_verdicts_on_shared_records(data_dir, name):
    path = data_dir / name
    fe = "Fan_End" in path.name
    rec = load(path, channel="FE" if fe else None)
    g = jg.bearing("skf6203" if fe else "skf6205")
    d = diagnose(rec.signal, rec.fs, g, rec.shaft_hz, confirm=True)
    assert d.verdict == CONFIRMED[name], (d.verdict, d.tried)
    raw = [e for e in d.tried if e["route"] == "raw" and "random_part_scores" in e]
    if d.verdict == "none":  # a raw band read a family the random part does not show
        assert raw and all("unconfirmed" in e for e in raw), d.tried
    else:
        rp = raw[-1]["random_part_scores"]
        assert max(rp, key=rp.get) == d.verdict, rp


def test_tacholess_speed_within_half_a_percent_of_the_file(data_dir):
    from jaxgear.diagnostics import estimate_speed_range

    rng = tuple(r / 60 for r in jg.diagnostics.CWRU_SPEED_RANGE_RPM)
    for name in ("12k_Drive_End_OR007@6_0_130.mat", "12k_Drive_End_B021_0_222.mat",
                 "normal_0_97.mat", "12k_Fan_End_B007_0_282.mat"):  # fmt: skip
        rec = load(data_dir / "cwru" / name)  # its RPM is not passed on: removed
        speed, info = estimate_speed_range(rec.signal, rec.fs, *rng)
        assert speed == pytest.approx(rec.shaft_hz, rel=0.005)
        assert 0.5 < info["confidence"] <= 1 and "outside_range_hz" not in info
        # a range that misses the speed finds a sub- or super-harmonic comb (3/5 or
        # 3/2 x), and a higher comb outside it says so: confidence 0, not 0.7
        for wrong in ((1000 / 60, 1100 / 60), (2100 / 60, 3000 / 60)):
            speed, info = estimate_speed_range(rec.signal, rec.fs, *wrong)
            assert info["confidence"] == 0 and "outside_range_hz" in info, (name, info)
        d = diagnose(rec.signal, rec.fs, jg.bearing("skf6205"), None, speed_range=rng)
        assert d.speed["source"] == "estimated"
        assert d.shaft_hz == pytest.approx(rec.shaft_hz, rel=0.005)
    with pytest.raises(jg.ParameterError, match="speed_range"):
        diagnose(rec.signal, rec.fs, jg.bearing("skf6205"), None)
    # read at a speed of confidence 0, a record gives no verdict (it would be a guess at
    # the wrong speed: 130 read ball at both) and says which family it withheld
    rec = load(data_dir / "cwru" / "12k_Drive_End_OR007@6_0_130.mat")
    for wrong in ((1000 / 60, 1100 / 60), (2100 / 60, 3000 / 60)):
        d = diagnose(rec.signal, rec.fs, "skf6205", None, speed_range=wrong)
        assert d.speed["confidence"] == 0 and d.verdict == "none" and d.confidence == "none"
        assert d.speed["withheld_verdict"] in jg.diagnostics.FAMILIES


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
    assert d["speed"]["source"] == "estimated" and 1790 <= d["speed"]["rpm"] <= 1800
    assert 0 < d["speed"]["confidence"] <= 1 and d["notes"]
    assert d["verdict"] in ("inner", "none")  # never a wrong family
    assert main(["diagnose", str(path), "--speed-range", "1800,1720"]) == 2
    capsys.readouterr()
    assert main(["diagnose", str(path), "--speed-range", "2100,3000"]) == 0  # misses 1797
    err = capsys.readouterr().err
    assert "(confidence 0.00)" in err and "outside the speed range stands higher" in err


def test_fan_end_path(data_dir, tmp_path):
    out = tmp_path / "fe.json"
    path = data_dir / "cwru/12k_Fan_End_IR007_0_278.mat"
    argv = ["diagnose", str(path), "--bearing", "skf6203", "--channel", "FE"]
    assert main([*argv, "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["verdict"] == "inner" and d["bearing"] == "skf6203" and d["channel"] == "FE"
    assert d["evidence"]["inner"]["sidebands"] > 10  # the load zone modulates it once a turn
    out2 = tmp_path / "de.json"
    assert main(["diagnose", str(path), "--channel", "DE", "--json", str(out2)]) == 0
    d = json.loads(out2.read_text())  # the name says fan end: skf6203 by default
    assert d["bearing"] == "skf6203" and d["verdict"] == "inner"


def test_outer_series_with_misleading_lines_near_bpfi():
    fs, n, shaft = 12000.0, 120000, 29.93
    rng = np.random.default_rng(7)
    g = jg.bearing("skf6205")
    ff = jg.fault_frequencies(g, shaft).as_dict()
    bpfo, bpfi = float(ff["bpfo"]), float(ff["bpfi"])
    # an outer-race series alternating in strength (lines at BPFO/2 multiples: 1.5 BPFO
    # lies 0.7 % from BPFI) ...
    x = impact_series(fs, n, bpfo, lambda k, t: 1.0 + 0.3 * (k % 2), rng, jitter=0.002)
    # ... plus a weaker series exactly at BPFI, without the shaft-rate modulation of an
    # inner-race fault, from another source
    x = x + impact_series(fs, n, bpfi, lambda k, t: 0.35, rng, res=3500.0, jitter=0.002)
    x = x + 0.5 * np.std(x) * rng.normal(size=n)
    d = diagnose(x, fs, g, shaft, estimate_speed=False)
    assert d.verdict == "outer", (d.scores, d.evidence)
    assert d.evidence["outer"]["harmonics"] > 10
    assert d.scores["outer"] - d.scores["inner"] > 6
    # the same with an inner-race series, modulated once a shaft turn: inner, sidebands
    y = impact_series(fs, n, bpfi, lambda k, t: 1 + 0.8 * np.cos(2 * np.pi * shaft * t), rng)
    y = y + 0.5 * np.std(y) * rng.normal(size=n)
    d = diagnose(y, fs, g, shaft, estimate_speed=False)
    assert d.verdict == "inner" and d.evidence["inner"]["sidebands"] > 10, d.scores


def test_shaft_lines_are_not_ball_lines_on_the_skf6203():
    # on the SKF 6203, 2xBSF lies 0.3 % below 4x shaft: a record whose envelope carries
    # only shaft harmonics (an impact once a turn) must not read as a ball fault
    fs, n, shaft = 12000.0, 120000, 29.93
    rng = np.random.default_rng(9)
    # (a shaft line some 20-30 dB above the SES floor, as in the CWRU records: a line far
    # stronger leaks past the guard through the SES's rectangular window)
    x = impact_series(fs, n, shaft, lambda k, t: 1.0, rng, jitter=0.0005)
    x = x + 3 * np.std(x) * rng.normal(size=n)
    d = diagnose(x, fs, jg.bearing("skf6203"), shaft, estimate_speed=False)
    assert d.verdict == "none", (d.scores, d.lines["2xbsf"])
    assert d.lines["shaft"]["db"] > 15  # the shaft line is there, and seen


def test_loaders_name_what_they_expected(tmp_path, data_dir):
    rec = load(data_dir / "cwru/normal_0_97.mat")
    assert rec.fs == 48000.0 and rec.signal.size == 243938  # the 48 kHz baseline
    assert load(data_dir / "cwru/12k_Drive_End_B007_0_118.mat", channel="BA").signal.size > 0
    with pytest.raises(jg.ParameterError, match="no CWRU channel 'BA'"):
        load(data_dir / "cwru/normal_0_97.mat", channel="BA")
    np.save(tmp_path / "x.npy", np.zeros(100))
    with pytest.raises(jg.ParameterError, match="carry no sample rate; give it"):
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
