"""Predictions of the shipped CWRU rig for fault records of known kind and size
(benchmarks/predict_cwru_faults.py, issue 14), against the measured records."""

import numpy as np
import pytest
from bench_support import load_benchmark

import jaxgear as jg


def test_family_scores_depend_on_the_record_length(data_dir):
    """Why the benchmark compares at equal length: on measured record 105 (inner race,
    10 s) the inner-race score of the whole record is far above the median of its 1 s
    pieces' (38.9 against 25.1 dB), so a 1 s simulation read against the whole record
    starts some 14 dB short whatever the model."""
    rec = jg.load_recording(data_dir / "cwru" / "12k_Drive_End_IR007_0_105.mat", channel="DE")
    g = jg.bearing("skf6205")
    whole = jg.diagnose(rec.accel, rec.fs, g, rec.shaft_hz).scores["inner"]
    n = int(rec.fs)
    pieces = [
        jg.diagnose(rec.accel[i * n : (i + 1) * n], rec.fs, g, rec.shaft_hz).scores["inner"]
        for i in range(4)
    ]
    assert whole - np.median(pieces) > 8.0


@pytest.fixture(scope="module")
def predictions(data_dir):
    return load_benchmark("predict_cwru_faults").predict(
        jg.rig("cwru", fitted=True), data_dir, ("105", "130"), duration=1.0, seeds=(5,)
    )


def test_shipped_rig_predicts_the_known_0007_in_faults(predictions):
    """The shipped rig with the EDM slot (0.178 mm) of records 105 (inner) and 130
    (outer @6), nothing else of the records but their speed: the verdict is the known
    kind and the family score is within 6 dB of the measured record's at equal length
    (1 s, the benchmark's default: measured medians 25.2 and 24.3 dB, simulated on this
    seed 22.6 and 29.0 dB when written; at 0.5 s 130's gap is 6.1 dB)."""
    for n, kind in (("105", "inner"), ("130", "outer")):
        p = predictions[n]
        assert p["fault"] == kind and p["width_m"] == pytest.approx(0.007 * 25.4e-3)
        assert p["measured"]["verdict"] == kind
        assert p["simulated"]["verdicts"] == [kind], p["simulated"]
        assert p["verdict_right"] and p["family_within_6db"], (n, p["family_score_gap_db"])
        assert p["measured"]["pieces"] == 10  # 10 s in 1 s pieces


def test_summary_counts_the_targets(predictions):
    s = load_benchmark("predict_cwru_faults").summary(predictions)
    assert s["records"] == 2 and s["verdict_right"] == 2 and s["family_within_6db"] == 2
