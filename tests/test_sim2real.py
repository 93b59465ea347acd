"""Sim-to-real benchmark (benchmarks/sim2real.py, issue 16): the example spec, the CWRU
file-name parser on every shared record, and a tiny end-to-end run."""

import json
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest
from bench_support import load_benchmark

import jaxgear as jg

REPO = pathlib.Path(__file__).resolve().parents[1]


# label, faulted bearing, size [in], outer-race position of every shared CWRU record
SHARED = {
    "normal_0_97.mat": ("none", "de", 0.0, None),
    "12k_Drive_End_B007_0_118.mat": ("ball", "de", 0.007, None),
    "12k_Drive_End_B014_0_185.mat": ("ball", "de", 0.014, None),
    "12k_Drive_End_B021_0_222.mat": ("ball", "de", 0.021, None),
    "12k_Drive_End_IR007_0_105.mat": ("inner", "de", 0.007, None),
    "12k_Drive_End_IR021_0_209.mat": ("inner", "de", 0.021, None),
    "12k_Drive_End_IR028_0_3001.mat": ("inner", "de", 0.028, None),
    "12k_Drive_End_OR007@6_0_130.mat": ("outer", "de", 0.007, 6),
    "12k_Drive_End_OR014@6_0_197.mat": ("outer", "de", 0.014, 6),
    "12k_Drive_End_OR021@6_0_234.mat": ("outer", "de", 0.021, 6),
    "12k_Fan_End_B007_0_282.mat": ("ball", "fe", 0.007, None),
    "12k_Fan_End_IR007_0_278.mat": ("inner", "fe", 0.007, None),
    "12k_Fan_End_OR007@12_0_302.mat": ("outer", "fe", 0.007, 12),
    "48k_Drive_End_B021_0_226.mat": ("ball", "de", 0.021, None),
    "48k_Drive_End_OR007@3_0_148.mat": ("outer", "de", 0.007, 3),
}


def test_example_spec_parses():
    text = jg.example_dataset_spec("cwru-sim2real")
    spec = jg.parse_dataset_spec(text)
    assert spec.n_samples == 512 and spec.fs == 12000.0 and spec.duration == 0.5
    assert jg.example_dataset_spec() != text  # the general example is unchanged
    with pytest.raises(jg.ParameterError, match="cwru-sim2real"):
        jg.example_dataset_spec("nope")
    # the benchmark's overrides keep it valid
    small = load_benchmark("sim2real").training_spec("cwru", 8, 0.25, 1e-5)
    s = jg.parse_dataset_spec(small)
    assert (s.n_samples, s.duration, s.dt, s.rig) == (8, 0.25, 1e-5, "cwru")


def test_the_cache_is_keyed_by_the_specs_values_not_its_text(tmp_path):
    s2r = load_benchmark("sim2real")
    spec = s2r.training_spec("cwru-fitted", 16, 0.5, None)
    same = "# a comment\n" + spec.replace("seed = 16 ", "seed = 16  # reworded\n#")
    assert same != spec and s2r.store_path(same, tmp_path) == s2r.store_path(spec, tmp_path)
    other = spec.replace("seed = 16 ", "seed = 17 ")
    assert s2r.store_path(other, tmp_path) != s2r.store_path(spec, tmp_path)
    # the ball fault's own depth range is part of the spec's values
    d = jg.parse_dataset_spec(spec).random["fault.de.depth"]
    assert d["by_kind"]["ball"] == {"dist": "loguniform", "low": 0.3e-6, "high": 12e-6}


def test_cli_prints_the_named_example(capsys):
    from jaxgear.cli import main

    main(["dataset", "--example", "cwru-sim2real"])
    assert capsys.readouterr().out == jg.example_dataset_spec("cwru-sim2real")
    main(["dataset", "--example"])
    assert capsys.readouterr().out == jg.example_dataset_spec()


def test_label_parser_on_every_shared_record(data_dir):
    b = load_benchmark("sim2real")
    files = sorted(p.name for p in (data_dir / "cwru").glob("*.mat"))
    assert set(files) == set(SHARED), "a shared CWRU record without an expected label here"
    for name in files:
        info = b.parse_cwru_name(name)
        assert (info["label"], info["bearing"], info["size_in"], info["position"]) == SHARED[
            name
        ], name
        assert info["load_hp"] == 0
    assert b.parse_cwru_name("48k_Drive_End_OR021@3_2_247.mat")["fs"] == 48000.0
    assert b.parse_cwru_name("normal_3_100.mat")["load_hp"] == 3
    # CWRU's own download names: the catalogue's label
    assert b.parse_cwru_name("97.mat") == {**b.parse_cwru_name("normal_0_97.mat"), "fs": 48000.0}
    with pytest.raises(ValueError):
        b.parse_cwru_name("not_a_record.mat")


def test_features_are_gain_invariant_and_rate_independent():
    b = load_benchmark("sim2real")
    rng = np.random.default_rng(0)
    g = jg.bearing("skf6205")
    fs48 = 48000.0
    t = np.arange(int(0.5 * fs48)) / fs48
    bpfo = float(jg.fault_frequencies(g, 29.95).bpfo)
    x48 = rng.normal(size=t.size) + 3 * np.sin(2 * np.pi * 3000 * t) * (
        np.sin(np.pi * bpfo * t) ** 40
    )
    x12 = b.to_feature_rate(x48, fs48)
    assert x12.size == t.size // 4
    f1 = b.features(x12, b.FS, g, 29.95)
    f2 = b.features(7.5 * x12, b.FS, g, 29.95)
    assert f1.keys() == f2.keys()
    np.testing.assert_allclose([f1[k] for k in f1], [f2[k] for k in f1], atol=1e-9)
    assert f1["lines.max.score_outer"] > f1["lines.max.score_inner"] + 10


def test_family_windows_put_a_fault_line_at_the_same_place_for_any_bearing():
    """The CNN's input: an outer-race impulse train's BPFO line sits at the centre of
    the first window (raw and pre-whitened SES) for a 6205 and a 6203 alike; the inner
    windows hold no line; gain-invariant. The impacts jitter by 1 % of their spacing
    (slip), as a bearing's do: pre-whitening removes strictly periodic signals."""
    b = load_benchmark("sim2real")
    fs, fr = b.FS, 29.95
    t = np.arange(int(0.5 * fs)) / fs
    rng = np.random.default_rng(2)
    noise = rng.normal(size=t.size)
    ring = np.exp(-800 * t[:200]) * np.sin(2 * np.pi * 3000 * t[:200])  # 3 kHz mode
    for name in ("skf6205", "skf6203"):
        g = jg.bearing(name)
        bpfo = float(jg.fault_frequencies(g, fr).bpfo)
        hits = np.zeros(t.size)
        k = np.arange(int(0.5 * bpfo))
        hits[((k + 0.01 * rng.normal(size=k.size)) / bpfo * fs).astype(int) % t.size] = 1.0
        x = noise + 8 * np.convolve(hits, ring)[: t.size]
        w = b.family_windows(x, fs, g, fr)
        assert w.shape == (18, b.WINDOW_ORDERS.size) and w.dtype == np.float32
        centre = b.WINDOW_ORDERS.size // 2
        for k in (0, 9):  # BPFO h=1: raw, pre-whitened
            assert abs(int(np.argmax(w[k])) - centre) <= 1 and w[k].max() > 0.6, (name, k)
        assert w[3, centre - 2 : centre + 3].max() < w[0].max() - 0.5  # no BPFI line
        np.testing.assert_allclose(b.family_windows(5 * x, fs, g, fr), w, atol=1e-5)


def test_shaft_modulation_puts_shaft_lines_in_a_healthy_envelope():
    """The augmentation adds 1x/2x shaft lines to the SES of broadband noise (the
    unbalance the simulated rotor lacks), is seeded, and leaves gain invariance alone."""
    b = load_benchmark("sim2real")
    fs, fr = b.FS, 29.95
    x = np.random.default_rng(1).normal(size=int(0.5 * fs))
    g = jg.bearing("skf6205")
    y1 = b.shaft_modulation(x, fs, fr, np.random.default_rng(3), depth=(0.3, 0.3))
    y2 = b.shaft_modulation(x, fs, fr, np.random.default_rng(3), depth=(0.3, 0.3))
    np.testing.assert_array_equal(y1, y2)
    assert b.shaft_modulation(x, fs, fr, np.random.default_rng(3), depth=None) is x
    plain, mod = b.features(x, fs, g, fr), b.features(y1, fs, g, fr)
    assert mod["shaft.wide.shaft"] > plain["shaft.wide.shaft"] + 10
    assert mod["shaft.wide.2xshaft"] > plain["shaft.wide.2xshaft"] + 10
    # the fault families do not gain from it
    assert abs(mod["lines.wide.score_outer"] - plain["lines.wide.score_outer"]) < 3


def test_shifted_folds_and_the_joint_choice():
    """`validation_folds` with a domain: two folds split by sample at the domain's median,
    each sample validated once; `train` scores every (feature set, classifier) pair on
    them and refits the best on all rows."""
    b = load_benchmark("sim2real")
    rng = np.random.default_rng(0)
    template = b.features(rng.normal(size=3000), b.FS, jg.bearing("skf6205"), 29.95)
    n = 32
    y = np.array([b.CLASSES[i % 4] for i in range(n)])
    group = np.arange(n)
    domain = rng.uniform(size=n)
    rows = []
    for i in range(n):
        # every line feature carries the class (a separable set), the rest is noise
        r = {k: float(rng.normal()) + 3.0 * b.CLASSES.index(y[i]) * k.startswith("lines.")
             for k in template}  # fmt: skip
        rows.append(r)
    folds = b.validation_folds(group, domain)
    assert len(folds) == 2
    for tr, va in folds:
        assert not np.any(tr & va) and np.all(tr | va)
        assert domain[va].min() > domain[tr].max() or domain[va].max() <= domain[tr].min()
    model, names, chosen, val = b.train(rows, y, group, classifier="logistic", domain=domain)
    assert set(val) == {f"{s}/logistic" for s in b.CANDIDATE_SETS}
    assert chosen == max(val, key=val.get) and val[chosen] > 0.8
    assert "lines.max.score_outer" in names
    assert not any(k.startswith("energy") for k in names) or chosen.startswith("all")


def test_end_to_end_tiny(tmp_path, data_dir):
    """8 simulated signals of 0.25 s, three measured records: the pipeline runs and the
    JSON is whole (the accuracy of so small a set means nothing)."""
    records = tmp_path / "records"
    records.mkdir()
    for name in (
        "normal_0_97.mat",
        "12k_Drive_End_IR007_0_105.mat",
        "48k_Drive_End_OR007@3_0_148.mat",
    ):
        shutil.copy(data_dir / "cwru" / name, records / name)
    out = tmp_path / "s2r.json"
    args = [sys.executable, str(REPO / "benchmarks" / "sim2real.py"), "--records", str(records),
            "--samples", "8", "--piece-s", "0.25", "--dt", "1e-5", "--chunk", "8",
            "--cache", str(tmp_path / "cache"), "--json", str(out), "--no-progress",
            "--classifier", "forest", "--features", "invariant"]  # fmt: skip
    subprocess.run(args, check=True, timeout=240, capture_output=True, text=True)
    r = json.loads(out.read_text())
    assert r["training"]["measured_records_used"] == 0
    assert r["training"]["n_signals"] == 8
    assert [x["file"] for x in r["records"]] == sorted(p.name for p in records.iterdir())
    cm = np.array(r["test"]["confusion"]["matrix"])
    assert cm.shape == (4, 4) and cm.sum() == r["test"]["n_pieces"] == 20 + 40 + 10
    assert cm.sum(axis=1).tolist() == [20, 10, 40, 0]  # none, outer, inner, ball
    assert 0.0 <= r["test"]["accuracy"] <= 1.0
    assert r["features"] == "invariant" and r["classifier"] == "forest"
    assert all(0.0 <= v["mean_shift"] <= 1.0 for v in r["domain_gap"].values())
    env = r["envelope_reading"]
    assert env["faulty_pieces"] == 50 and 0 <= env["strongest_family_is_the_label"] <= 50
    assert all(sum(x["strongest_family"].values()) == x["pieces"] for x in r["records"])
    assert r["cnn"] is None and r["seed_spread_on_measured"]["seeds"] == [0, 1, 2, 3, 4]
    # a second run reuses the store by its spec hash
    subprocess.run(args, check=True, timeout=240, capture_output=True, text=True)
    assert json.loads(out.read_text())["training"]["reused_store"] is True
