"""Fault verdicts in orders (`diagnose_orders`, `jaxgear diagnose --tacho/--speed-profile`)
on synthetic run-ups whose fault orders are known: impacts planted at a fault order of
the shaft angle, each ringing a fixed resonance."""

import json

import numpy as np
import pytest

import jaxgear as jg
from jaxgear.cli import main
from jaxgear.diagnostics import angle_from_channel, diagnose_orders, rising_edges

FS = 12000.0
DUR = 2.0
RUN_UP = (10.0, 20.0)  # shaft speed [Hz] at the start and end of the record
RES_HZ = 3000.0  # the resonance each impact rings (fixed in frequency)
GEOM = jg.bearing("skf6205")
ORDERS = jg.fault_frequencies(GEOM, 1.0).as_dict()  # fault frequencies at 1 Hz = orders
LINE = {"outer": "bpfo", "inner": "bpfi", "ball": "2xbsf"}


def _theta(t, speed=RUN_UP):
    """Shaft angle [rad] of a linear ramp over the record (zero at t = 0)."""
    f0, f1 = speed
    return 2 * np.pi * (f0 * t + 0.5 * (f1 - f0) / DUR * t**2)


def _record(family, speed=RUN_UP, seed=0):
    """Impacts at the family's fault order of the shaft angle: outer at BPFO with a
    constant amplitude, inner at BPFI modulated once a shaft turn, ball at 2xBSF
    modulated once a cage turn; each a decaying 3 kHz ring; plus white noise and a
    shaft line."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(DUR * FS)) / FS
    theta = _theta(t, speed)
    k = ORDERS[LINE[family]]
    hits = np.interp(2 * np.pi * np.arange(1, int(theta[-1] * k / (2 * np.pi))) / k, theta, t)
    th = _theta(hits, speed)
    amp = {"outer": np.ones_like(th), "inner": 0.5 * (1 + np.cos(th)),
           "ball": 0.5 * (1 + np.cos(ORDERS["ftf"] * th))}[family]  # fmt: skip
    x = 0.3 * rng.standard_normal(t.size) + 0.5 * np.cos(theta)
    m = int(0.01 * FS)
    for tk, a in zip(hits, amp):
        i = int(np.ceil(tk * FS))
        u = np.arange(i, min(i + m, t.size)) / FS - tk  # exact impact times, off the grid
        x[i : i + u.size] += (
            a * np.exp(-2 * np.pi * 0.05 * RES_HZ * u) * np.sin(2 * np.pi * RES_HZ * u)
        )
    return t, x, theta


@pytest.fixture(scope="module")
def records():
    return {fam: _record(fam) for fam in LINE}


@pytest.mark.parametrize("family", list(LINE))
def test_order_verdict_finds_the_planted_fault(records, family):
    """The verdict is the planted family, its fundamental lies within one order bin of
    the kinematic order and stands >= 10 dB above the local median with its 2nd and
    3rd harmonics; the plain SES of the same run-up finds no fault (smeared)."""
    t, x, theta = records[family]
    d = diagnose_orders(x, FS, GEOM, theta)
    name = LINE[family]
    assert d.verdict == family and d.confidence == "clear", d.scores
    line = d.lines[name]
    assert abs(line["order"] - ORDERS[name]) < 1e-3
    assert abs(line["peak_order"] - ORDERS[name]) <= d.order_resolution
    assert line["db"] >= 10.0 and d.evidence[family]["harmonics"] >= 10.0, d.evidence
    assert d.speed["revs"] == int(np.floor(theta[-1] / (2 * np.pi)))
    assert abs(d.order_resolution - 1.0 / d.speed["revs"]) < 1e-9
    assert json.dumps(d.as_dict(), allow_nan=False)  # every number finite
    plain = jg.diagnose(x, FS, GEOM, float(np.mean(RUN_UP)), estimate_speed=False)
    assert plain.scores[family] < d.scores[family] - 10.0


def test_constant_speed_matches_the_time_domain_verdict():
    """At constant speed the order-domain scores are the time-domain ones to within
    the resampling (the equivalent-Hz axis keeps the tolerances' meaning)."""
    for family in LINE:
        _, x, theta = _record(family, speed=(15.0, 15.0), seed=1)
        d = diagnose_orders(x, FS, GEOM, theta)
        plain = jg.diagnose(x, FS, GEOM, 15.0, estimate_speed=False)
        assert d.verdict == plain.verdict == family
        assert abs(d.scores[family] - plain.scores[family]) < 3.0, (d.scores, plain.scores)


def test_healthy_run_up_is_none():
    rng = np.random.default_rng(3)
    t = np.arange(int(DUR * FS)) / FS
    x = rng.standard_normal(t.size) + 0.5 * np.cos(_theta(t))
    d = diagnose_orders(x, FS, GEOM, _theta(t))
    assert d.verdict == "none" and max(d.scores.values()) < 10.0, d.scores


def test_angle_from_every_tacho_form(records):
    """Pulse times and an angle per sample give the shaft angle (to a constant) within
    1e-6 rad over the samples they cover (a spline through the pulses of a quadratic
    angle is exact); a sampled pulse train within its edges' half-sample quantisation
    at the top speed, 2 pi f_max / fs."""
    t, _, theta = records["outer"]
    n = t.size
    pulses = np.interp(2 * np.pi * np.arange(1, int(theta[-1] / (2 * np.pi)) + 1), theta, t)
    ttl = (np.mod(theta, 2 * np.pi) < np.pi).astype(float)
    np.testing.assert_allclose(rising_edges(ttl, FS)[:5], pulses[:5], atol=1.0 / FS)
    for form, tol in ((pulses, 1e-6), (ttl, 2 * np.pi * RUN_UP[1] / FS), (theta, 0.0)):
        angle, keep = angle_from_channel(form, FS, n)
        err = angle - theta[keep]
        assert np.ptp(err) <= tol, np.ptp(err)
    assert angle_from_channel(theta, FS, n)[1] == slice(0, n)
    with pytest.raises(jg.ParameterError, match="has 5 pulses; order tracking needs at least 9"):
        angle_from_channel(pulses[:5], FS, n, name="tacho_times")
    with pytest.raises(jg.ParameterError, match="outside the record"):
        angle_from_channel(pulses + 10.0, FS, n)
    with pytest.raises(jg.ParameterError, match="revolutions"):
        diagnose_orders(records["outer"][1][:2400], FS, GEOM, theta[:2400])


def _npz(path, x, theta, pulses=None):
    """A file as `jaxgear simulate` writes it (no meta: the bearing comes from the CLI)."""
    t = np.arange(x.size) / FS
    if pulses is None:
        pulses = np.interp(2 * np.pi * np.arange(1, int(theta[-1] / (2 * np.pi)) + 1), theta, t)
    np.savez(
        path,
        accel=x,
        fs=np.float64(FS),
        shaft_angle=theta,
        tacho_times=pulses,
        tacho=(np.mod(theta, 2 * np.pi) < np.pi).astype(float),
    )


def test_cli_diagnoses_in_orders(tmp_path, records, capsys):
    _, x, theta = records["inner"]
    f = tmp_path / "runup.npz"
    _npz(f, x, theta)
    table = tmp_path / "speed.csv"
    table.write_text(f"time_s,speed_hz\n0,{RUN_UP[0]}\n{DUR},{RUN_UP[1]}\n")
    ramp = f"ramp:{RUN_UP[0]}:{RUN_UP[1]}:{DUR}"
    for i, how in enumerate(
        (["--tacho", "tacho_times"], ["--tacho", "tacho"], ["--tacho", "shaft_angle"],
         ["--speed-profile", ramp], ["--speed-profile", str(table)])
    ):  # fmt: skip
        out = tmp_path / f"d{i}.json"
        assert main(["diagnose", str(f), "--bearing", "skf6205", *how, "--json", str(out)]) == 0
        d = json.loads(out.read_text())
        assert d["domain"] == "order" and d["verdict"] == "inner", (how, d["scores"])
        assert d["lines"]["bpfi"]["db"] >= 10.0
        assert d["angle"] == {how[0].lstrip("-").replace("-", "_"): how[1]}
        # a tacho covers the record from its first pulse to its last (a turn in from each end)
        sp = d["speed"]
        assert RUN_UP[0] - 0.05 < sp["min_hz"] < RUN_UP[0] + 0.6, sp
        assert RUN_UP[1] - 0.6 < sp["max_hz"] < RUN_UP[1] + 0.05, sp
    assert "verdict inner" in capsys.readouterr().out


def test_cli_order_plot_is_a_figure_written_with_the_json(tmp_path, records):
    _, x, theta = records["inner"]
    f = tmp_path / "runup.npz"
    _npz(f, x, theta)
    png, js = tmp_path / "orders.png", tmp_path / "orders.json"
    args = ["diagnose", str(f), "--bearing", "skf6205", "--tacho", "tacho_times"]
    assert main([*args, "--plot", str(png), "--json", str(js)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and js.exists()
    assert png.stat().st_size > 20_000  # three panels drawn, not an empty canvas


@pytest.mark.parametrize(
    "args, message",
    [
        (["--tacho", "rpm"], "no tacho channel 'rpm'"),
        (["--speed-profile", "warp:3"], "unknown speed profile 'warp'"),
        (["--speed-profile", "ramp:10"], "ramp takes 2 to 4 numbers"),
        (["--tacho", "few"], "has 4 pulses"),
        (["--tacho", "tacho", "--speed-profile", "ramp:10:20"], "not both"),
        (["--tacho", "tacho", "--shaft-hz", "10"], "drop --shaft-hz"),
    ],
)
def test_cli_order_errors_are_one_line(tmp_path, records, capsys, args, message):
    _, x, theta = records["inner"]
    f = tmp_path / "runup.npz"
    _npz(f, x, theta)
    with np.load(f) as z:
        arrays = dict(z)
    np.savez(f, **arrays, few=arrays["tacho_times"][:4])
    out = tmp_path / "d.json"
    assert main(["diagnose", str(f), "--bearing", "skf6205", *args, "--json", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not out.exists()
