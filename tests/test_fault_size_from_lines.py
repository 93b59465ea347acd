"""The fault-size inversion of benchmarks/fault_size_from_lines.py: its reading of a score
curve against closed forms, and a simulated record of known width read back."""

import json

import numpy as np
import pytest
from bench_support import load_benchmark

import jaxgear as jg


def test_the_inversion_reads_a_curve_as_its_closed_form():
    """A curve linear in log width, c = 10 + 20 log2(w / 0.1 mm): the crossing of level L
    is 0.1 mm * 2^((L - 10) / 20) and the widths within tol are that of L -+ tol."""
    b = load_benchmark("fault_size_from_lines")
    w = 0.1e-3 * 2.0 ** np.arange(5)  # 0.1 ... 1.6 mm
    curve = 10.0 + 20.0 * np.log2(w / 0.1e-3)
    res = b.invert(w, [curve, curve + 1.0], [25.0, 26.0, 24.0], tol=4.0, truth=0.16e-3)
    # medians: the seeds' curve + 0.5 dB, the pieces' 25 dB
    assert res["measured_db"] == 25.0
    assert res["estimate_mm"] == pytest.approx(0.1 * 2 ** ((25.0 - 10.5) / 20), rel=1e-3)
    ((lo, hi),) = res["consistent_mm"]
    assert lo == pytest.approx(0.1 * 2 ** ((25.0 - 4 - 10.5) / 20), rel=2e-3)
    assert hi == pytest.approx(0.1 * 2 ** ((25.0 + 4 - 10.5) / 20), rel=2e-3)
    assert res["truth_in_consistent"] and res["why_no_estimate"] is None  # 0.144-0.190 mm
    assert res["bootstrap"]["single_crossing_fraction"] == 1.0
    json.dumps(res, allow_nan=False)  # the report is plain JSON (a numpy bool is not)
    # above the whole curve, below it, and a curve that rises and falls: no estimate
    assert b.invert(w, [curve], [95.0], 4.0, 0.3e-3)["why_no_estimate"].endswith("above the curve")
    assert b.invert(w, [curve], [-5.0], 4.0, 0.3e-3)["why_no_estimate"].endswith("below the curve")
    hump = [0.0, 20.0, 30.0, 20.0, 0.0]
    res = b.invert(w, [hump], [25.0], 2.0, 0.4e-3)
    assert res["estimate_mm"] is None and len(res["crossings_mm"]) == 2
    assert "not monotone" in res["why_no_estimate"] and len(res["consistent_mm"]) == 2
    assert not res["truth_in_consistent"]  # 0.4 mm scores 30 dB there, not 25 +- 2
    assert not res["curve_monotone"] and res["consistent_reaches_grid_ends"] == [False, False]
    # bad input is refused, not read: descending widths, a non-finite score
    with pytest.raises(ValueError, match="ascending"):
        b.invert(w[::-1], [curve], [25.0], 4.0, 0.3e-3)
    with pytest.raises(ValueError, match="finite"):
        b.invert(w, [curve], [np.nan], 4.0, 0.3e-3)


def test_a_simulated_record_of_known_width_is_read_back():
    """An outer-race slot of 0.15 mm on the shipped CWRU rig (on the score curve's slope,
    where the ball's drop into the slot nears its contact deflection, and between two of
    the curve's widths), simulated on two seeds that the curve does not use, is read back
    from a five-width curve on two other seeds: 0.5 s at 12 kHz each, one program."""
    b = load_benchmark("fault_size_from_lines")
    rig = jg.set_path(jg.rig("cwru", fitted=True), "operating.shaft_hz", 29.95)
    grid = [0.1e-3, 0.12e-3, 0.14e-3, 0.16e-3, 0.2e-3]
    truth = 0.15e-3

    def faulted(w):
        return jg.with_fault(rig, "de", jg.fault("outer", w, angle=jg.clock_angle(6)))

    rigs = [faulted(w) for w in grid] * 2 + [faulted(truth)] * 2
    seeds = [5] * len(grid) + [6] * len(grid) + [11, 12]
    sig = jg.simulate_batch(rigs, seeds=seeds, duration=0.5, fs=12000.0, dt=6e-6)
    g = jg.bearing("skf6205")
    scores = [jg.diagnose(x, 12000.0, g, 29.95).scores["outer"] for x in sig.accel]
    sim = np.reshape(scores[: 2 * len(grid)], (2, len(grid)))
    assert np.all(np.diff(np.median(sim, axis=0)) > 0)  # the slope: a rising curve
    res = b.invert(np.asarray(grid), sim, scores[-2:], tol=3.0, truth=truth)
    assert res["estimate_mm"] == pytest.approx(0.15, rel=0.15), res
    assert res["truth_in_consistent"], res
