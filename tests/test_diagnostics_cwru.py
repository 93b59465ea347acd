"""Issue 18's checks that are not verdicts of single records: the tacho-less speed on
every shared CWRU record and channel with its RPM removed, the verdict's significance
against off-kinematic combs, and the fan-end bearing's family logic on synthetic series
with misleading lines."""

import numpy as np
import pytest
from synthetic import impact_series

import jaxgear as jg
from jaxgear.diagnostics import CWRU_SPEED_RANGE_RPM, diagnose, estimate_speed_range, load
from jaxgear.diagnostics._evidence import null_combs

FS, N, SHAFT = 12000.0, 120000, 29.93


def test_tacholess_speed_on_every_shared_record_and_channel(data_dir):
    # the file's RPM is read only to compare: the search is given the motor's range
    rng = tuple(r / 60 for r in CWRU_SPEED_RANGE_RPM)
    checked = 0
    for path in sorted((data_dir / "cwru").glob("*.mat")):
        for channel in ("DE", "FE"):
            try:
                rec = load(path, channel=channel)
            except jg.ParameterError:  # 3001 has a DE channel only
                assert "3001" in path.name and channel == "FE"
                continue
            if rec.shaft_hz is None:  # 3001: no RPM in the file
                assert "3001" in path.name
                continue
            speed, info = estimate_speed_range(rec.signal, rec.fs, *rng)
            assert speed == pytest.approx(rec.shaft_hz, rel=0.005), (path.name, channel)
            assert 0.3 < info["confidence"] <= 1, (path.name, channel, info)
            checked += 1
    assert checked == 28  # 14 records with an RPM, both accelerometers


def test_significance_of_a_planted_series_and_of_noise():
    # an outer-race series beats every off-kinematic comb (p at its floor, 1/(n+1)); in
    # white noise the leading family's score is one the null combs reach too
    rng = np.random.default_rng(11)
    g = jg.bearing("skf6205")
    bpfo = float(jg.fault_frequencies(g, SHAFT).as_dict()["bpfo"])
    x = impact_series(FS, N, bpfo, lambda k, t: 1.0, rng)
    x = x + 0.5 * np.std(x) * rng.normal(size=N)
    d = diagnose(x, FS, g, SHAFT, estimate_speed=False)
    sig = d.significance
    assert d.verdict == "outer" and sig["family"] == "outer", (d.scores, sig)
    assert sig["p"] == pytest.approx(1 / (sig["n"] + 1), abs=1e-4) and sig["excess_db"] > 6, sig
    noise = diagnose(rng.normal(size=N), FS, g, SHAFT, estimate_speed=False)
    assert noise.verdict == "none" and noise.significance["p"] > 0.1, noise.significance


def test_null_combs_leave_out_the_familys_own_lines():
    # an SES of an outer series alternating in strength (lines at BPFO/2 multiples): no
    # null comb sits on 1.5 BPFO or BPFO/2, so the family's own lines do not raise its null
    ff = jg.fault_frequencies(jg.bearing("skf6205"), SHAFT).as_dict()
    ff = {k: float(v) for k, v in ff.items()}
    df = 0.1
    f = np.arange(0.0, 1500.0, df)
    s = np.random.default_rng(12).rayleigh(1.0 / np.sqrt(2 * np.log(2)), f.size)
    for m in range(1, 9):
        s[int(round(m * ff["bpfo"] / 2 / df))] = 10 ** ((25 if m % 2 == 0 else 18) / 20)
    sig = null_combs(f, s, ff, SHAFT, "outer")
    assert sig["score_db"] > 20 and sig["null_max_db"] < 12, sig
    assert 15 <= sig["n"] < 48  # the ratios on the family's own lines left out


@pytest.mark.parametrize("family", ["outer", "inner"])
def test_fan_end_bearing_series_under_misleading_lines(family):
    # the SKF 6203 (fan end): an outer series alternating in strength under a weaker,
    # unmodulated series at BPFI from another source reads outer; an inner series
    # modulated once a shaft turn under a weaker unmodulated series at BPFO reads inner
    rng = np.random.default_rng(13)
    g = jg.bearing("skf6203")
    ff = jg.fault_frequencies(g, SHAFT).as_dict()
    bpfo, bpfi = float(ff["bpfo"]), float(ff["bpfi"])
    if family == "outer":
        x = impact_series(FS, N, bpfo, lambda k, t: 1.0 + 0.3 * (k % 2), rng, jitter=0.002)
        x = x + impact_series(FS, N, bpfi, lambda k, t: 0.35, rng, res=3500.0, jitter=0.002)
    else:
        x = impact_series(FS, N, bpfi, lambda k, t: 1 + 0.8 * np.cos(2 * np.pi * SHAFT * t), rng)
        x = x + impact_series(FS, N, bpfo, lambda k, t: 0.3, rng, res=3500.0, jitter=0.002)
    x = x + 0.5 * np.std(x) * rng.normal(size=N)
    d = diagnose(x, FS, g, SHAFT, estimate_speed=False)
    assert d.verdict == family, (d.scores, d.evidence, d.band_hz)
    other = "inner" if family == "outer" else "outer"
    assert d.scores[family] - d.scores[other] > 6, d.scores
    if family == "inner":
        assert d.evidence["inner"]["sidebands"] > 10, d.evidence


def test_a_ball_series_whose_line_shares_bpfos_search_window_reads_ball():
    """The UNSW test bearing (KOYO 1205) at 10 Hz: BPFO 48.9 and 2xBSF 52.2 Hz lie 1.6
    bins apart in a 0.5 s record, and BPFO's search window reached the ball line, so a
    ball series striking one race harder (a BSF line, BPFO/2-like) read as outer (the
    README's own case, simulated for 0.5 s, did). A bin nearer another family's line is
    that family's: it reads ball (before: outer on seeds 1-3, none on seed 0)."""
    fs, n, shaft = 48000.0, 24000, 10.0
    g = jg.bearing("koyo1205")
    ff = jg.fault_frequencies(g, shaft).as_dict()
    bsf2, ftf = float(ff["2xbsf"]), float(ff["ftf"])
    assert abs(bsf2 - float(ff["bpfo"])) < 2 * fs / n  # within two bins: the hard case
    rng = np.random.default_rng(1)

    def amps(k, t):  # alternate strikes stronger (the BSF line), cage-modulated
        return (1 + 0.5 * (k % 2)) * (1 + 0.5 * np.cos(2 * np.pi * ftf * t))

    x = impact_series(fs, n, bsf2, amps, rng, res=9000.0, jitter=0.002)
    x = x + 0.3 * np.std(x) * rng.normal(size=n)
    d = diagnose(x, fs, g, shaft, estimate_speed=False)
    assert d.verdict == "ball", (d.scores, d.lines["bpfo"], d.lines["2xbsf"])
    assert abs(d.lines["bpfo"]["peak_hz"] - float(ff["bpfo"])) < 2  # not the ball line


def test_speed_refinement_keeps_the_nominal_when_the_best_comb_is_an_end():
    """The refinement searches +-0.5 % of the given speed; a best comb on an end of that
    range is a slope or a comb outside it, not an estimate (with no shaft lines, as in
    a simulated balanced rotor, it put the speed 0.5 % off and lost an inner-race
    verdict): the nominal is kept. A comb inside the range is still found."""
    from jaxgear.diagnostics import estimate_shaft_speed

    rng = np.random.default_rng(0)
    t = np.arange(120000) / 12000.0
    outside = sum(np.sin(2 * np.pi * h * 10.07 * t) for h in range(1, 11))
    assert estimate_shaft_speed(outside + rng.normal(size=t.size), 12000.0, 10.0) == 10.0
    inside = sum(np.sin(2 * np.pi * h * 29.99 * t) for h in range(1, 6))
    found = estimate_shaft_speed(inside + rng.normal(size=t.size), 12000.0, 29.95)
    assert found == pytest.approx(29.99, abs=0.015)


def test_an_unmodulated_bpfi_comb_is_no_inner_race_fault():
    """A series at BPFI with no once-a-turn modulation (a constant-amplitude impact train
    of another source) reads none; the same series modulated at the shaft speed, as a
    defect turning through the load zone is, reads inner. Before the inner verdict
    needed its shaft sideband at `SIDEBAND_DB`, the first read inner. (Beside such an
    unmodulated comb the sideband search finds 0-10 dB of noise: 30 draws, 2-6x noise.)"""
    from jaxgear.diagnostics._verdict import SIDEBAND_DB

    g = jg.bearing("skf6205")
    bpfi = float(jg.fault_frequencies(g, SHAFT).as_dict()["bpfi"])
    rng = np.random.default_rng(100)
    flat = impact_series(FS, N, bpfi, lambda k, t: 1.0, rng, jitter=0.0005)
    flat = flat + 4.0 * np.std(flat) * rng.normal(size=N)
    d = diagnose(flat, FS, g, SHAFT, estimate_speed=False)
    ev = d.evidence["inner"]
    assert ev["fundamental"] >= 20 and ev["sidebands"] < SIDEBAND_DB and d.scores["inner"] >= 10
    assert d.verdict == "none", (d.scores, ev)
    turn = impact_series(FS, N, bpfi, lambda k, t: 1 + 0.5 * np.cos(2 * np.pi * SHAFT * t), rng)
    turn = turn + 4.0 * np.std(turn) * rng.normal(size=N)
    d = diagnose(turn, FS, g, SHAFT, estimate_speed=False)
    assert d.verdict == "inner" and d.evidence["inner"]["sidebands"] >= 15, d.evidence["inner"]


def test_the_healthy_record_at_12_khz_reads_none(data_dir):
    """The data README's 12 kHz healthy reference, record 97 decimated by 4 with an
    anti-alias filter (helper-38's audit): none. Its 2.25-3 kHz band carries a BPFI comb
    of 11-15 dB with shaft sidebands of 5 dB, and read inner (weak, 5.2 dB margin)."""
    import scipy.signal

    rec = load(data_dir / "cwru" / "normal_0_97.mat", channel="DE")
    x = scipy.signal.decimate(rec.accel, 4, ftype="fir")
    d = diagnose(x, 12000.0, "skf6205", rec.shaft_hz)
    assert d.verdict == "none", (d.scores, d.evidence)
