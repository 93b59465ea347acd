"""Diagnostics routes and family logic on synthetic spectra and signals of known content:
which family a comb of lines belongs to when it lies near two families' lines."""

import numpy as np
import pytest

import jaxgear as jg
from jaxgear.diagnostics._evidence import explained_combs, family_scores, measure

SHAFT = 29.93


def _ses(lines_db, seed=0, df=0.1, top=1500.0):
    """A synthetic SES: a Rayleigh floor (median about 1) and lines {Hz: dB above it}."""
    rng = np.random.default_rng(seed)
    f = np.arange(0.0, top, df)
    s = rng.rayleigh(1.0 / np.sqrt(2 * np.log(2)), f.size)
    for hz, db in lines_db.items():
        s[int(round(hz / df))] = 10 ** (db / 20)
    return f, s


def _ff():
    ff = jg.fault_frequencies(jg.bearing("skf6205"), SHAFT).as_dict()
    return {k: float(v) for k, v in ff.items()}


def test_an_alternating_outer_series_is_not_an_inner_one():
    # CWRU 197-like: an outer-race comb at BPFO with its strongest lines at 1.5, 3 and
    # 4.5 BPFO (0.7 % from BPFI and its multiples) and shaft sidebands beside 1.5 BPFO
    ff = _ff()
    bpfo = ff["bpfo"] * 1.0006
    f, s = _ses({bpfo: 14, 2 * bpfo: 11, 1.5 * bpfo: 23, 3 * bpfo: 15, 4.5 * bpfo: 19,
                 1.5 * bpfo - SHAFT: 12, 1.5 * bpfo + SHAFT: 13})  # fmt: skip
    lines = measure(f, s, ff, SHAFT)
    assert explained_combs(lines, ff, f[1]) == {"inner": "outer"}
    assert all(v.get("explained_by") == "outer" for v in lines.values()
               if v.get("family") == "inner")  # fmt: skip
    scores = family_scores(lines)
    assert max(scores, key=scores.get) == "outer" and scores["inner"] == 0.0, scores


def test_an_inner_series_below_kinematics_stays_inner():
    # CWRU 105-like: an inner-race comb 0.25 % below BPFI, nearer BPFI than 1.5 BPFO,
    # and weak lines near BPFO whose 1.5x falls within a line's tolerance of it
    ff = _ff()
    bpfi = ff["bpfi"] * 0.9975
    lines_db = {h * bpfi: db for h, db in ((1, 47), (2, 42), (3, 38))}
    lines_db |= {bpfi - SHAFT: 28, bpfi + SHAFT: 27}
    lines_db |= {ff["bpfo"] * 1.0023: 11, 2 * ff["bpfo"] * 1.0023: 12}
    f, s = _ses(lines_db, seed=1)
    lines = measure(f, s, ff, SHAFT)
    assert "inner" not in explained_combs(lines, ff, f[1])
    scores = family_scores(lines)
    assert max(scores, key=scores.get) == "inner" and scores["inner"] > 30, scores


def test_a_true_inner_series_is_never_explained_by_noise():
    # no outer comb at all (noise near BPFO): an inner series is the inner family's
    ff = _ff()
    f, s = _ses({h * ff["bpfi"]: 20 for h in (1, 2, 3)}, seed=2)
    lines = measure(f, s, ff, SHAFT)
    assert explained_combs(lines, ff, f[1]) == {}
    assert max(family_scores(lines), key=family_scores(lines).get) == "inner"


def test_remove_discrete_takes_out_lines_and_keeps_the_random_part():
    # oracle: shaft-like harmonics 30 dB above white noise; the separation brings each
    # line down to the noise's level and leaves the noise's power as it was
    from jaxgear.diagnostics import remove_discrete

    fs, n = 12000.0, 2**16
    rng = np.random.default_rng(3)
    t = np.arange(n) / fs
    noise = rng.normal(size=n)
    hz = [k * fs / n * 160 for k in (1, 2, 3, 7)]  # on the bin grid: one bin each
    lines = sum(30 * np.cos(2 * np.pi * f * t + k) for k, f in enumerate(hz))
    y = remove_discrete(noise + lines, fs)
    spec_y, spec_n = np.abs(np.fft.rfft(y)), np.abs(np.fft.rfft(noise))
    for f in hz:
        k = int(round(f * n / fs))
        assert spec_y[k] < 3 * np.median(spec_n[k - 50 : k + 50])  # down to the floor
    assert abs(np.var(y) / np.var(noise) - 1) < 0.05
    assert y.shape == (n,) and np.all(np.isfinite(y))


def test_drs_route_keeps_a_bearing_series_under_strong_shaft_lines():
    # an outer-race impact series under shaft harmonics 20x its rms: drs still reads
    # outer, and the route is reported
    from jaxgear.diagnostics import diagnose

    fs, n = 12000.0, 120000
    rng = np.random.default_rng(4)
    g = jg.bearing("skf6205")
    bpfo = float(jg.fault_frequencies(g, SHAFT).as_dict()["bpfo"])
    t = np.arange(n) / fs
    ring = np.exp(-t[:300] * 2 * np.pi * 3000 * 0.03) * np.sin(2 * np.pi * 3000 * t[:300])
    x = np.zeros(n)
    for t0 in np.arange(0, n / fs - 0.05, 1 / bpfo):
        i = int(t0 * fs * (1 + 0.002 * rng.normal()))
        x[i : i + 300] += ring
    x = x + 0.5 * np.std(x) * rng.normal(size=n)
    x = x + sum(20 * np.std(x) * np.cos(2 * np.pi * h * SHAFT * t) for h in range(1, 6))
    d = diagnose(x, fs, g, SHAFT, estimate_speed=False, routes=("drs",))
    assert d.route == "drs" and d.verdict == "outer", (d.scores, d.band_hz)


def test_drs_leaves_no_comb_where_discrete_lines_beat():
    # CWRU 97-like: a healthy record whose discrete lines in one band are spaced near
    # BPFO (off the bin grid). Their beating puts a BPFO-like comb in the raw record's
    # envelope; the separation notches the lines, so no family shows, while keeping
    # their phase at the random level (magnitude only) would have left the comb
    from jaxgear.diagnostics import diagnose, remove_discrete
    from jaxgear.diagnostics._verdict import VERDICT_DB

    fs, n = 12000.0, 120000
    rng = np.random.default_rng(5)
    g = jg.bearing("skf6205")
    spacing = 1.004 * float(jg.fault_frequencies(g, SHAFT).as_dict()["bpfo"])
    t = np.arange(n) / fs
    noise = rng.normal(size=n)
    x = noise + sum(0.3 * np.cos(2 * np.pi * (865.37 + k * spacing) * t + k) for k in range(6))
    band = (750.0, 1500.0)
    raw = diagnose(x, fs, g, SHAFT, estimate_speed=False, band=band, routes=("raw",))
    assert raw.verdict == "outer", raw.scores  # the oracle bites: the lines make a comb
    drs = diagnose(x, fs, g, SHAFT, estimate_speed=False, band=band, routes=("drs",))
    assert drs.verdict == "none" and max(drs.scores.values()) < VERDICT_DB, drs.scores
    assert abs(np.var(remove_discrete(x, fs)) / np.var(noise) - 1) < 0.05  # random part kept


def _impacts(fs, n, rate, amp, rng, jitter=0.01, res_hz=3000.0):
    """Impacts at ``rate`` [Hz], each period jittered by ``jitter`` (relative, as slip
    jitters a bearing's impacts), amplitude ``amp(t)``, each a decaying ring at
    ``res_hz``."""
    t = np.arange(n) / fs
    ring = np.exp(-t[:300] * 2 * np.pi * res_hz * 0.03) * np.sin(2 * np.pi * res_hz * t[:300])
    x, t0 = np.zeros(n), 0.0
    while t0 < n / fs - 0.03:
        i = int(t0 * fs)
        x[i : i + 300] += amp(t0) * ring
        t0 += (1 + jitter * rng.normal()) / rate
    return x


def test_confirm_takes_out_a_comb_that_only_discrete_lines_make():
    # the raw band reads inner: discrete lines spaced BPFI (an inner-like comb with a
    # shaft sideband, as gear or supply lines beating can give); the random part has
    # none of it, so with confirm the band shows no fault, and the reason is reported
    from jaxgear.diagnostics import diagnose

    fs, n = 12000.0, 120000
    rng = np.random.default_rng(6)
    g = jg.bearing("skf6205")
    bpfi = float(jg.fault_frequencies(g, SHAFT).as_dict()["bpfi"])
    t = np.arange(n) / fs
    x = rng.normal(size=n)
    x += sum(0.3 * np.cos(2 * np.pi * (3100.3 + k * bpfi) * t + k) for k in range(4))
    x += 0.3 * np.cos(2 * np.pi * (3100.3 + bpfi + SHAFT) * t)
    band = (3000.0, 3750.0)
    raw = diagnose(x, fs, g, SHAFT, estimate_speed=False, band=band, routes=("raw",))
    assert raw.verdict == "inner", raw.scores  # the oracle bites
    d = diagnose(x, fs, g, SHAFT, estimate_speed=False, band=band, routes=("raw",),
                 confirm=True)  # fmt: skip
    assert d.verdict == "none" and d.tried[0]["unconfirmed"] == "inner", d.tried


@pytest.mark.parametrize("family", ["outer", "ball"])
def test_confirm_keeps_jittered_bearing_series_under_misleading_lines(family):
    # an outer-race series (BPFO, constant amplitude) or a ball series (2xBSF, modulated
    # once a cage turn: FTF sidebands), impacts jittered 1 % as slip does, under shaft
    # harmonics and discrete lines spaced BPFI in the band: confirmed, the planted family
    from jaxgear.diagnostics import diagnose

    fs, n = 12000.0, 120000
    rng = np.random.default_rng(7)
    g = jg.bearing("skf6205")
    ff = jg.fault_frequencies(g, SHAFT).as_dict()
    if family == "outer":
        x = _impacts(fs, n, float(ff["bpfo"]), lambda t: 1.0, rng)
    else:
        ftf = float(ff["ftf"])
        x = _impacts(fs, n, float(ff["2xbsf"]),
                     lambda t: 0.5 * (1 + np.cos(2 * np.pi * ftf * t)), rng)  # fmt: skip
    t = np.arange(n) / fs
    sd = np.std(x)
    x = x + 0.3 * sd * rng.normal(size=n)
    x += sum(3 * sd * np.cos(2 * np.pi * h * SHAFT * t) for h in range(1, 6))
    x += sum(0.5 * sd * np.cos(2 * np.pi * (3100.3 + k * float(ff["bpfi"])) * t)
             for k in range(3))  # fmt: skip
    d = diagnose(x, fs, g, SHAFT, estimate_speed=False, confirm=True)
    assert d.verdict == family, (d.scores, d.band_hz, d.tried)
    decided = [e for e in d.tried if e["band_hz"] == [round(v, 1) for v in d.band_hz]]
    assert decided[-1]["random_part_scores"][family] >= 10.0, decided
