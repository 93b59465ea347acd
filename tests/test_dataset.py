"""Monte-Carlo datasets: spec validation, labels, bit-for-bit regeneration, kill -9 and
--resume, Dask workers and device sharding.

One 64-sample CWRU spec (4 fault kinds x 4 sizes x 4 slip seeds, random speed, 10 ms
signals) is built once in this process. Three subprocesses build the same spec: a CLI
run killed with SIGKILL once its first chunk is done, a ``--workers 2`` run, and a run
on 2 host devices. They start after the in-process build, so that the killed and the
``--workers 2`` runs load its program from the run's persistent compilation cache
instead of compiling it at the same time on the suite's 2 cores (the 2-device run
compiles its own, partitioned program). Stores are compared by SHA-256 of every array and by
their attributes.
"""

import hashlib
import itertools
import json
import os
import pathlib
import pickle
import shlex
import subprocess
import sys

import jax
import numpy as np
import pytest
import xarray as xr
import zarr

import jaxgear as jg
import jaxgear.dataset as D
from jaxgear import cli
from jaxgear._physics.faults import ROUGHNESS_KNOTS
from jaxgear.dataset._program import TRACES
from jaxgear.dataset._spec import _version

KINDS = ["none", "outer", "inner", "ball"]
WIDTHS = [0.1e-3, 0.2e-3, 0.3e-3, 0.4e-3]  # m; all narrower than the 6205's 7.94 mm ball
SEEDS = [0, 1, 2, 3]
BALL_DEPTH = (1e-7, 1e-6)  # m: the ball fault's own depth range (`by_kind`)
SPEC = f"""
[dataset]
rig = "cwru"
duration = 0.01    # 120 output samples: cheap, and the fault is met (outer: 0.58 ms apart)
fs = 12000.0
settle = 0.005     # s; the default dt (2e-6 s) and FIR padding are kept
chunk = 16         # 4 chunks
seed = 7

[grid]
"fault.kind" = {json.dumps(KINDS)}
"fault.width" = {WIDTHS}
slip_seed = {SEEDS}

[random]
speed = {{ dist = "uniform", low = 28.0, high = 30.0 }}

# a per-kind range: a ball fault's depth of its own (below the curvature-limited drop
# of eqs 8-10, so it sets the loss of contact), the races' from the base range
[random."fault.depth"]
dist = "uniform"
low = 4e-4
high = 5e-4
by_kind.ball = {{ dist = "loguniform", low = {BALL_DEPTH[0]}, high = {BALL_DEPTH[1]} }}
"""
TIMEOUT = 900  # s per subprocess: far above the ~1 min they take, so a hang fails


def _checksums(path) -> dict:
    """SHA-256 of every array of a store (strings joined), by name."""
    out = {}
    for name, a in zarr.open_group(path, mode="r").arrays():
        v = np.asarray(a[...])
        raw = "\0".join(map(str, v.tolist())).encode() if v.dtype.kind in "OTU" else v.tobytes()
        out[name] = hashlib.sha256(raw).hexdigest()
    return out


def _attrs(path) -> dict:
    return dict(zarr.open_group(path, mode="r").attrs)


SHARDED = """
import json, pathlib, sys
import jax, numpy as np, zarr
from jaxgear.dataset import build_dataset, generate_sample
spec, out = pathlib.Path(sys.argv[1]).read_text(), sys.argv[2]
build_dataset(spec, out, progress=False)
x = generate_sample(out, 37)
equal = bool(x.tobytes() == zarr.open_group(out, mode="r")["signals"][37].tobytes())
print(json.dumps({"devices": len(jax.devices()), "regenerated_equal": equal}))
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Build the reference store here, then start the three subprocess runs."""
    d = tmp_path_factory.mktemp("dataset")
    spec_file = d / "spec.toml"
    spec_file.write_text(SPEC)
    cli_args = [sys.executable, "-m", "jaxgear.cli", "dataset", str(spec_file), "--no-progress"]
    killed = d / "killed.zarr"
    # kill -9 as soon as chunk 0's done flag exists (zarr renames it into place whole)
    watcher = (
        f"{shlex.join(cli_args)} --out {killed} & pid=$!\n"
        f"for i in $(seq 60000); do [ -e {killed}/done/c/0 ] && break; sleep 0.01; done\n"
        'kill -9 $pid; wait $pid; echo "rc=$?"'
    )
    traces_before = sum(TRACES.values())
    ref = d / "reference.zarr"
    report = D.build_dataset(SPEC, ref, progress=False)
    procs = {
        "killed": subprocess.Popen(
            ["bash", "-c", watcher], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        ),
        "dask": subprocess.Popen(
            cli_args + ["--out", str(d / "dask.zarr"), "--workers", "2"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        ),
        "sharded": subprocess.Popen(
            [sys.executable, "-c", SHARDED, str(spec_file), str(d / "sharded.zarr")],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={
                **os.environ,
                "XLA_FLAGS": os.environ.get("XLA_FLAGS", "")
                + " --xla_force_host_platform_device_count=2",
            },
        ),
    }
    try:
        yield {
            "dir": d,
            "spec_file": spec_file,
            "ref": ref,
            "report": report,
            "procs": procs,
            "traces_before": traces_before,
        }
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
            for stream in (p.stdout, p.stderr):  # a deselected test never read them
                if stream is not None and not stream.closed:
                    stream.close()


def _finish(runs, name):
    out, err = runs["procs"][name].communicate(timeout=TIMEOUT)
    return runs["procs"][name].returncode, out, err


def test_labels_match_the_parameters(runs):
    ds = D.open_dataset(runs["ref"]).load()
    assert runs["report"].computed == 4 and runs["report"].skipped == 0
    assert ds.signals.shape == (64, 1, 120) and list(ds.channel.values) == ["de.res_y"]
    assert ds.attrs["fs"] == 12000.0 and ds.attrs["jaxgear_version"] == _version()
    grid = list(itertools.product(KINDS, WIDTHS, SEEDS))  # the last key varies fastest
    de = list(ds.bearing.values).index("de")
    for i, (kind, width, seed) in enumerate(grid):
        assert str(ds.fault_kind_name.values[i, de]) == kind
        assert int(ds.fault_kind.values[i, de]) == jg.FAULT_KINDS[kind]
        assert ds.fault_width.values[i, de] == (0.0 if kind == "none" else width)
        assert str(ds.label.values[i]) == ("none" if kind == "none" else f"{kind}@de")
        assert int(ds.slip_seed.values[i]) == seed
    assert (ds.fault_kind.values[:, 1 - de] == 0).all()  # the fan-end bearing stays healthy
    # speed: draw i of the stream seeded by (seed, "operating.shaft_hz"), as documented
    name = b"operating.shaft_hz"
    u = np.random.default_rng([7, len(name), *name]).random(64)
    np.testing.assert_array_equal(ds.shaft_hz.values, 28.0 + 2.0 * u)
    np.testing.assert_array_equal(ds["operating.shaft_hz"].values, ds.shaft_hz.values)
    # fault depth: one stream, each sample through its own kind's distribution
    name = b"fault.de.depth"
    u = np.random.default_rng([7, len(name), *name]).random(64)
    lo, hi = np.log(BALL_DEPTH)
    kinds = np.array([k for k, _, _ in grid])
    want = np.where(kinds == "ball", np.exp(lo + (hi - lo) * u), 4e-4 + (5e-4 - 4e-4) * u)
    depth = ds.fault_depth.values[:, de]
    np.testing.assert_array_equal(depth[kinds != "none"], want[kinds != "none"])
    ball = kinds == "ball"
    assert (depth[ball] >= BALL_DEPTH[0]).all() and (depth[ball] < BALL_DEPTH[1]).all()
    assert (depth[~ball & (kinds != "none")] >= 4e-4).all() and (depth[~ball] <= 5e-4).all()
    # an unset outer-race angle is the centre of the load zone: gravity alone loads
    # this rig, so the bottom (-pi/2) within the tilt the links give; the others are 0
    outer = ds.fault_kind.values[:, de] == 1
    zone = ds.fault_angle.values[outer, de]
    assert np.ptp(zone) < 1e-12 and abs(zone[0] + np.pi / 2) < 0.02, zone[0]
    assert (ds.fault_angle.values[~outer, de] == 0).all()
    assert ds["ok"].values.all() and ds["done"].values.all()
    assert (ds["devices"].values == 1).all()
    assert np.isfinite(ds.signals.values).all() and np.abs(ds.signals.values).max() > 1e-4


def test_a_spec_of_one_samples_labels_gives_its_signal(runs, tmp_path):
    """Sample 21 (outer race, 0.2 mm, slip seed 1, a random speed) rebuilt from its
    labels alone, beside a faster and a reseeded copy: the labels are what was
    simulated, and speed and seed reach the program. Same structure: no compilation."""
    ds = D.open_dataset(runs["ref"]).load()
    i = 21
    assert str(ds.label.values[i]) == "outer@de" and int(ds.slip_seed.values[i]) == 1
    speed = float(ds.shaft_hz.values[i])
    spec = SPEC.split("[grid]")[0].replace("seed = 7", "seed = 7\nn_samples = 16")
    spec += f"""
[set]
"fault.kind" = "outer"
"fault.width" = {float(ds.fault_width.values[i, 0])!r}
[grid]
speed = [{speed!r}, {speed + 1.0!r}]
slip_seed = [1, 2]
"""
    D.build_dataset(spec, tmp_path / "one.zarr", progress=False)
    got = zarr.open_group(tmp_path / "one.zarr", mode="r")["signals"]
    want = ds.signals.values[i]
    assert got[0].tobytes() == want.tobytes()  # (speed, seed 1): sample 21 bit for bit
    for j in (1, 2, 3):  # another seed, another speed, both
        assert np.abs(got[j] - want).max() > 1e-3 * np.abs(want).max()
    with jax.enable_x64(True):
        r = D.sample_rig(runs["ref"], 41)  # inner race, 0.3 mm, slip seed 1
    assert float(r.operating.shaft_hz) == float(ds.shaft_hz.values[41])
    assert int(r.blocks["de"].fault.kind[0]) == 2 and float(r.blocks["de"].fault.width[0]) == 3e-4
    assert r.blocks["de"].fault.roughness.shape == (1, 0)


@pytest.mark.parametrize("i, source", [(0, "store"), (21, "spec"), (63, "store")])
def test_regenerating_a_sample_alone_is_bit_identical(runs, i, source):
    stored = zarr.open_group(runs["ref"], mode="r")["signals"][i]
    x = D.generate_sample(SPEC if source == "spec" else runs["ref"], i)
    assert x.dtype == stored.dtype and x.tobytes() == stored.tobytes()


def test_regenerating_under_other_xla_settings_warns(runs, tmp_path):
    """A store built with other XLA settings than this process's (a plain Python session
    without `jaxgear.use_recommended_xla_flags`, helper-37) warns that the sample will
    differ in its last bits, instead of silently breaking "bit for bit"."""
    import shutil

    copy = tmp_path / "other.zarr"
    shutil.copytree(runs["ref"], copy)
    zarr.open_group(copy, mode="r+").attrs["xla_settings"] = "loop_threshold=x fusion_emitters=y"
    with pytest.warns(UserWarning, match="built with XLA settings loop_threshold=x"):
        D.generate_sample(copy, 0)


def test_noise_and_float32_reuse_the_program(runs, tmp_path):
    """Noise comes from the noise seed as in jaxgear.simulate; float32 is the cast."""
    spec = SPEC.replace("seed = 7", 'seed = 7\nn_samples = 16\ndtype = "float32"')
    spec += "\n[set]\nnoise_std = 0.02\n"
    D.build_dataset(spec, tmp_path / "noisy.zarr", progress=False)
    noisy = zarr.open_group(tmp_path / "noisy.zarr", mode="r")
    ref = zarr.open_group(runs["ref"], mode="r")
    np.testing.assert_array_equal(noisy["noise_seed"][...], ref["noise_seed"][:16])
    clean = ref["signals"][:16]
    with jax.enable_x64(True):
        keys = [jax.random.key(int(s)) for s in noisy["noise_seed"][...]]
        noise = [np.asarray(jax.random.normal(k, (120, 1))) for k in keys]
    expected = np.stack([(c.T + 0.02 * n).T for c, n in zip(clean, noise)]).astype(np.float32)
    assert noisy["signals"].dtype == np.float32
    assert noisy["signals"][...].tobytes() == expected.tobytes()


def test_failed_solves_are_flagged_or_raised(runs, tmp_path):
    """A resonance far too stiff for dt: every solve diverges."""
    spec = SPEC.replace("seed = 7", "seed = 7\nn_samples = 16\non_failure = 'flag'")
    spec += '\n[set]\n"blocks.de.res_k" = 1e14\n'
    D.build_dataset(spec, tmp_path / "flag.zarr", progress=False)
    g = zarr.open_group(tmp_path / "flag.zarr", mode="r")
    assert not g["ok"][...].any() and np.isnan(g["signals"][...]).all() and g["done"][0]
    with pytest.raises(jg.SimulationError, match="failed"):
        D.build_dataset(spec.replace("'flag'", "'error'"), tmp_path / "err.zarr", progress=False)
    assert not zarr.open_group(tmp_path / "err.zarr", mode="r")["done"][0]
    with pytest.raises(jg.ParameterError, match="incomplete"):
        D.open_dataset(tmp_path / "err.zarr")
    assert D.open_dataset(tmp_path / "err.zarr", require_complete=False).done.values.sum() == 0


def test_kill9_then_resume_is_identical(runs, capsys):
    rc, out, _ = _finish(runs, "killed")
    assert out.strip().endswith("rc=137"), out  # 128 + SIGKILL: it was killed, not done
    killed = runs["dir"] / "killed.zarr"
    done = zarr.open_group(killed, mode="r")["done"][...]
    assert done[0] and not done.all(), done
    # a chunk cut short: garbage in a not-done chunk and a stray temporary file
    c = int(np.flatnonzero(~done)[0])
    chunk_file = killed / "signals" / "c" / str(c) / "0" / "0"
    chunk_file.parent.mkdir(parents=True, exist_ok=True)
    chunk_file.write_bytes(b"half a chunk")
    (chunk_file.parent / "0.1234.partial").write_bytes(b"x")
    assert cli.main(["dataset", str(runs["spec_file"]), "--out", str(killed)]) == 2
    assert "exists" in capsys.readouterr().err  # no --resume: an error, nothing touched
    argv = ["dataset", str(runs["spec_file"]), "--out", str(killed), "--resume", "--no-progress"]
    assert cli.main(argv) == 0
    assert f"{(~done).sum()} computed, {done.sum()} already done" in capsys.readouterr().err
    assert _checksums(killed) == _checksums(runs["ref"])
    assert _attrs(killed) == _attrs(runs["ref"])
    assert not list(killed.rglob("*.partial"))


def test_resume_refuses_other_xla_settings(runs, tmp_path, monkeypatch):
    """A store records the XLA settings that change last bits (`result_settings`);
    --resume under other ones is refused before anything is computed."""
    import shutil

    copy = tmp_path / "copy.zarr"
    shutil.copytree(runs["ref"], copy)
    assert _attrs(copy)["xla_settings"] == jg.result_settings()
    flags = os.environ.get("XLA_FLAGS", "").replace("--xla_cpu_use_fusion_emitters=false", "")
    monkeypatch.setenv("XLA_FLAGS", flags + " --xla_cpu_use_fusion_emitters=true")
    with pytest.raises(jg.ParameterError, match="xla_settings .* would not be bit-identical"):
        D.build_dataset(SPEC, copy, resume=True, progress=False)


def test_workers_2_store_is_identical(runs):
    rc, _, err = _finish(runs, "dask")
    assert rc == 0, err
    assert _checksums(runs["dir"] / "dask.zarr") == _checksums(runs["ref"])
    assert _attrs(runs["dir"] / "dask.zarr") == _attrs(runs["ref"])


def test_sharded_over_two_devices_matches_one_device(runs):
    rc, out, err = _finish(runs, "sharded")
    assert rc == 0, err
    result = json.loads(out.strip().splitlines()[-1])
    assert result == {"devices": 2, "regenerated_equal": True}
    sharded, ref = _checksums(runs["dir"] / "sharded.zarr"), _checksums(runs["ref"])
    differ = {k for k in ref if sharded[k] != ref[k]}
    assert differ <= {"signals", "devices", "checksum"}, differ  # every label is the same
    g, r = (zarr.open_group(p, mode="r") for p in (runs["dir"] / "sharded.zarr", runs["ref"]))
    assert (g["devices"][...] == 2).all()
    # XLA's partitioned program rounds differently from the one-device program; the
    # difference grows through the contact dynamics to ~1e-10 of the signal's scale
    ref = r["signals"][...]
    np.testing.assert_allclose(g["signals"][...], ref, rtol=0, atol=1e-8 * np.abs(ref).max())


def test_store_exists_and_resume_checks(runs, tmp_path):
    before = _checksums(runs["ref"])
    with pytest.raises(jg.ParameterError, match="exists: pass --resume"):
        D.build_dataset(SPEC, runs["ref"], progress=False)
    with pytest.raises(jg.ParameterError, match=r"spec differs.*dataset\.seed: 7 -> 8"):
        D.build_dataset(SPEC.replace("seed = 7", "seed = 8"), runs["ref"], resume=True)
    with pytest.raises(jg.ParameterError, match="chunks of 16, not --chunk 8"):
        D.build_dataset(SPEC, runs["ref"], resume=True, chunk=8, progress=False)
    r = D.build_dataset(SPEC, runs["ref"], resume=True, progress=False)  # nothing to do
    assert (r.computed, r.skipped) == (0, 4)
    assert _checksums(runs["ref"]) == before


def _corrupt(path: pathlib.Path, how: str) -> None:
    """Damage a chunk file as bit rot, a stray writer, a full disk or a lost file would."""
    data = path.read_bytes()
    if how == "random bytes inside":
        start, size = len(data) // 4, min(2000, len(data) // 2)
        noise = np.random.default_rng(0).integers(0, 256, size, dtype=np.uint8).tobytes()
        path.write_bytes(data[:start] + noise + data[start + size :])
    elif how == "text at its start":
        path.write_bytes(b"this is not a zarr chunk" + data[24:])
    elif how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "missing":
        path.unlink()


CORRUPTIONS = ["random bytes inside", "text at its start", "truncated", "missing"]


def test_corrupt_done_chunks_are_detected_and_repaired_by_resume(runs, tmp_path, capsys):
    """Issue 15: each kind of damage to a done chunk (one per chunk of a copy of the
    reference store) is found by --verify and recomputed by --resume, bit for bit."""
    import shutil

    store = tmp_path / "damaged.zarr"
    shutil.copytree(runs["ref"], store)
    assert cli.main(["dataset", "--verify", str(store)]) == 0
    assert "4 chunks verified, checksums match" in capsys.readouterr().err
    for c, how in enumerate(CORRUPTIONS):
        _corrupt(store / "signals" / "c" / str(c) / "0" / "0", how)
    assert zarr.open_group(store, mode="r")["done"][...].all()  # the flags still say done
    assert D.verify_dataset(store).corrupt == (0, 1, 2, 3)
    assert cli.main(["dataset", "--verify", str(store)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "4 of 4 done chunk(s) fail verification (chunks 0, 1, 2, 3)" in err[0]
    # --resume without the spec: the store's own; 4 found, 4 recomputed
    argv = ["dataset", "--out", str(store), "--resume", "--no-progress"]
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    assert "4 computed, 0 already done; 4 done chunk(s) failed verification, recomputed" in err
    assert _checksums(store) == _checksums(runs["ref"])
    assert D.verify_dataset(store).ok
    # a damaged checksum is damage too; an intact store resumes with nothing to do
    (store / "checksum" / "c" / "2" / "0").write_bytes(b"\0" * 7)
    r = D.build_dataset(SPEC, store, resume=True, progress=False)
    assert (r.computed, r.skipped, r.repaired) == (1, 3, 1)
    r = D.build_dataset(SPEC, store, resume=True, progress=False)
    assert (r.computed, r.skipped, r.repaired) == (0, 4, 0)
    assert _checksums(store) == _checksums(runs["ref"])


def test_readers(runs):
    ds = xr.open_zarr(runs["ref"])  # plain xarray: consolidated metadata, no warning
    assert ds.signals.dims == ("sample", "channel", "time")
    samples = D.SampleDataset(runs["ref"])
    assert len(samples) == 64
    item = samples[21]
    assert item["signal"].shape == (1, 120) and item["label"] == "outer@de"
    assert item["fault_kind"] == 1 and item["fault_width"] == WIDTHS[1]
    # shuffled batches (from a pickled copy, as DataLoader workers get it) hold every
    # sample once, in the permutation of the seed
    batches = list(pickle.loads(pickle.dumps(samples)).batches(10, shuffle=True, seed=1))
    assert [len(b["label"]) for b in batches] == [10] * 6 + [4]
    order = np.random.default_rng(1).permutation(64)
    got = np.concatenate([b["signal"] for b in batches])
    np.testing.assert_array_equal(got, ds.signals.values[order])
    np.testing.assert_array_equal(
        np.concatenate([b["label"] for b in batches]), ds.label.values[order]
    )
    assert len(list(samples.batches(10, drop_last=True))) == 6


def test_compiled_once(runs):
    """Every in-process chunk above (reference, regenerations, noisy, failing, resume)
    ran one compilation: fault kind, seeds and values are runtime data."""
    assert sum(TRACES.values()) - runs["traces_before"] == 1


# ------------------------------------------------------------ validation (no simulation)


def test_example_spec_validates_and_prints(capsys):
    spec = D.parse_spec(D.example_spec())
    assert (spec.rig, spec.n_samples, spec.layout.plan.n_out) == ("unsw", 64, 48000)
    assert cli.main(["dataset", "--example"]) == 0
    assert capsys.readouterr().out == D.example_spec()


def test_draws_depend_on_seed_and_index_only():
    spec = SPEC.replace("[grid]", '[random.load]\ndist = "normal"\nmean = -50.0\nstd = 5.0\n[grid]')
    a = D.parse_spec(spec).layout.cols
    b = D.parse_spec(spec.replace("seed = 7", "seed = 7\nn_samples = 100")).layout.cols
    for name in ("operating.shaft_hz", "blocks.de.load_y", "noise_seed", "slip_seed"):
        np.testing.assert_array_equal(a[name], b[name][:64])
    c = D.parse_spec(spec.replace("seed = 7", "seed = 8")).layout.cols
    assert not np.array_equal(a["blocks.de.load_y"], c["blocks.de.load_y"])
    np.testing.assert_array_equal(a["slip_seed"], c["slip_seed"])  # a grid value


def test_fault_leaves_follow_jaxgear_fault():
    kinds = KINDS + ["extended_inner"]
    spec = SPEC.split("\n# a per-kind range")[0].replace(json.dumps(KINDS), json.dumps(kinds))
    spec = spec.replace('"fault.width" = ', '"fault.depth" = [1e-4]\n"fault.width" = ')
    lay = D.parse_spec(spec.replace("seed = 7", "seed = 7\nn_samples = 80")).layout
    assert lay.knots["de"] == ROUGHNESS_KNOTS
    leaves = lay.leaves(np.arange(80))
    for i, (kind, width, seed) in enumerate(itertools.product(kinds, WIDTHS, SEEDS)):
        with jax.enable_x64(True):
            f = jg.fault(kind, width, depth=1e-4, angle=0.0, seed=seed, roughness_knots=512)
        for field in ("kind", "width", "depth", "ball", "edge", "equal_depths", "roughness"):
            got = leaves[f"blocks.de.fault.{field}"][i]
            np.testing.assert_array_equal(got, np.asarray(getattr(f, field)), err_msg=field)
        want_angle = np.nan if kind == "outer" else 0.0  # outer: the load zone, in the program
        np.testing.assert_array_equal(leaves["blocks.de.fault.angle"][i], [want_angle])


def test_by_kind_draws_each_kind_from_its_own_range():
    """``by_kind``: the same uniform draw of a sample through its kind's distribution
    (a partial table overrides the base's keys); the kinds drawn themselves, the other
    fields and the labels (`_fault_columns`) follow."""
    spec = _spec(
        '[random]\n"fault.kind" = { dist = "choice", values = ["none", "outer", "inner", '
        '"ball"] }\n"fault.width" = { dist = "uniform", low = 2e-4, high = 5e-4, by_kind = '
        '{ ball = { low = 1e-4, high = 2e-4 }, inner = { dist = "loguniform", low = 3e-4, '
        'high = 4e-4 } } }\nspeed = { dist = "uniform", low = 28.0, high = 30.0 }',
        n_samples="400",
    )
    lay = D.parse_spec(spec).layout
    plain = D.parse_spec(spec.split(", by_kind")[0] + " }" + spec.split("} } }")[1]).layout
    kind, width = lay.cols["fault.de.kind"], lay.cols["fault.de.width"]
    np.testing.assert_array_equal(kind, plain.cols["fault.de.kind"])  # kinds: unchanged
    np.testing.assert_array_equal(lay.cols["operating.shaft_hz"], plain.cols["operating.shaft_hz"])
    name = b"fault.de.width"
    u = np.random.default_rng([0, len(name), *name]).random(400)
    want = {
        "none": 2e-4 + 3e-4 * u,
        "outer": 2e-4 + 3e-4 * u,
        "ball": 1e-4 + 1e-4 * u,
        "inner": np.exp(np.log(3e-4) + (np.log(4e-4) - np.log(3e-4)) * u),
    }
    ranges = {"outer": (2e-4, 5e-4), "ball": (1e-4, 2e-4), "inner": (3e-4, 4e-4)}
    for k, (lo, hi) in ranges.items():
        at = kind == k
        assert at.sum() > 60  # each kind drawn about 100 times
        np.testing.assert_allclose(width[at], want[k][at], rtol=1e-15)
        assert (width[at] >= lo).all() and (width[at] < hi).all(), k
        assert lay.faults["de"]["kind"][at].tolist() == [jg.FAULT_KINDS[k]] * int(at.sum())
        np.testing.assert_array_equal(lay.faults["de"]["width"][at], width[at])
    assert (lay.faults["de"]["width"][kind == "none"] == 0).all()  # healthy: no fault
    np.testing.assert_array_equal(
        plain.cols["fault.de.width"][kind == "outer"], width[kind == "outer"]
    )
    # the canonical form (the store's identity) holds the overrides, sorted by kind
    canon = json.loads(D.parse_spec(spec).canonical)["random"]["fault.de.width"]["by_kind"]
    assert list(canon) == ["ball", "inner"] and canon["ball"]["dist"] == "uniform"
    # a kind fixed in [set] takes its override too
    one = D.parse_spec(
        _spec(f'[set]\n"fault.kind" = "ball"\n[random]\n"fault.depth" = {BY_KIND_DEPTH}')
    )
    depth = one.layout.faults["de"]["depth"]
    assert (depth >= 1e-7).all() and (depth < 1e-6).all()


def _spec(tables: str = "", **dataset) -> str:
    """A small CWRU spec with ``dataset`` keys (raw TOML values) and extra tables."""
    keys = {"rig": '"cwru"', "duration": "0.01", "fs": "12000.0", "n_samples": "4", **dataset}
    return "[dataset]\n" + "".join(f"{k} = {v}\n" for k, v in keys.items()) + tables


UNIFORM = '{ dist = "uniform", low = 1.0, high = 2.0 }'
BY_KIND_DEPTH = (
    '{ dist = "uniform", low = 1e-4, high = 2e-4, '
    'by_kind = { ball = { dist = "loguniform", low = 1e-7, high = 1e-6 } } }'
)
NORMAL_WIDTH = '{ dist = "normal", mean = 1e-4, std = 1e-3 }'  # draws negative widths
BAD = [
    (_spec('[grid]\n"blocks.de.res_kk" = [1.0]'), "unknown parameter path.*did you mean"),
    (_spec('[random]\nspeed = { dist = "uniform", low = 3.0, high = 3.0 }'), "empty range"),
    (_spec('[random]\nspeed = { dist = "gauss", mean = 3.0, std = 1.0 }'), "unknown distrib"),
    (_spec('[random]\nspeed = { dist = "loguniform", low = 0.0, high = 1.0 }'), "low > 0"),
    (_spec('[random]\nspeed = { dist = "uniform", low = 1.0 }'), "uniform needs high"),
    (_spec(f"[random]\nslip_seed = {UNIFORM}"), "integer: use choice or integers"),
    (
        _spec('[grid]\n"fault.width" = [1e-4, 9e-3]\n"fault.kind" = ["ball"]'),
        "sample 1 .*narrower than the ball",
    ),
    (
        _spec(f'[set]\n"fault.kind" = "inner"\n[random]\n"fault.width" = {NORMAL_WIDTH}'),
        "sample .*width.*>= 0",
    ),
    (_spec('[grid]\n"fault.kind" = ["outer", "crack"]'), "fault kind"),
    (_spec('[grid]\n"fault.colour" = ["red"]'), "unknown fault field 'colour'"),
    (_spec('[grid]\n"fault.xx.kind" = ["outer"]'), "BLOCK one of de, fe"),
    (_spec('[grid]\n"blocks.de.fault.width" = [1e-4]'), "faults are set as fault.de.FIELD"),
    (_spec('[grid]\n"blocks.de.geometry.n_balls" = [8, 9]'), "static"),
    (_spec("[grid]\nspeed = []"), "non-empty list"),
    (_spec(f'[set]\nspeed = 3.0\n[random]\n"operating.shaft_hz" = {UNIFORM}'), "given twice"),
    (_spec("[sweep]\nspeed = [1.0]"), r"unknown table \[sweep\]"),
    (_spec(durations="1.0"), "unknown key dataset.durations; did you mean duration"),
    (_spec(rig='"foo"'), "unknown rig 'foo'"),
    (_spec(channels='["de.nope"]'), "unknown channel 'de.nope'"),
    (_spec(n_samples="0"), "n_samples must be an integer >= 1"),
    (_spec(duration="1e6"), "one sample is limited to"),  # was a MemoryError traceback
    (  # the lines depend on the speed ratio too: every sample is checked
        _spec('[set]\nspeed = 320.0\n[grid]\n"blocks.de.speed_ratio" = [1.0, 1.2]'),
        r"sample \d \(blocks.de.speed_ratio=1.2\).*BPFI",
    ),
    (  # was built and flagged sound, its fault lines far above the Nyquist frequency
        _spec('[random]\nspeed = { dist = "uniform", low = 2000.0, high = 3000.0 }'),
        r"sample \d .*BPFI of bearing de at .*0\.15 fs = 1800 Hz",
    ),
    (_spec(duration="1e-5"), "fewer than 2 samples"),
    (_spec(dtype='"float16"'), "float64 or float32"),
    (_spec(bearings='{ de = "skf9999" }'), "unknown bearing"),
    (_spec("[set]\nnoise_std = -1.0"), "noise_std must be >= 0"),
    (
        _spec('[random]\n"fault.kind" = { dist = "choice", values = ["ball"], p = [0.5] }'),
        "sum to 1",
    ),
    ('[dataset]\nrig = "cwru"\n', "n_samples is required"),
    (
        _spec(f"[random]\nspeed = {UNIFORM[:-2]}, by_kind = {{ ball = {{ low = 1.5 }} }} }}"),
        "by_kind is for a fault field",
    ),
    (
        _spec(f'[random]\n"fault.depth" = {BY_KIND_DEPTH}'),
        r"by_kind needs fault\.de\.kind in \[set\], \[grid\] or \[random\]",
    ),
    (
        _spec(
            f'[grid]\n"fault.kind" = ["outer", "inner"]\n[random]\n"fault.depth" = {BY_KIND_DEPTH}'
        ),
        "by_kind.ball never applies: fault.de.kind takes inner, outer",
    ),
    (
        _spec(
            f'[set]\n"fault.kind" = "ball"\n[random]\n"fault.depth" = '
            f"{BY_KIND_DEPTH.replace('ball', 'bal')}"
        ),
        "by_kind.bal: not a fault kind.*did you mean ball",
    ),
    (
        _spec(
            f'[set]\n"fault.kind" = "ball"\n[random]\n"fault.depth" = '
            f"{BY_KIND_DEPTH.replace('ball', 'none')}"
        ),
        "by_kind.none: not a fault kind.*healthy",
    ),
    (
        _spec(
            f'[set]\n"fault.kind" = "ball"\n[random]\n"fault.depth" = '
            f"{BY_KIND_DEPTH.replace('low = 1e-7', 'low = 1e-5')}"
        ),
        r"by_kind\.ball: empty range: low=1e-05 >= high=1e-06",
    ),
    (
        _spec(
            f'[set]\n"fault.kind" = "ball"\n[random]\n"fault.depth" = '
            f"{BY_KIND_DEPTH.replace('low = 1e-7', 'low = -1e-7')}"
        ),
        r"by_kind\.ball: loguniform needs low > 0",
    ),
    (
        _spec(
            '[set]\n"fault.kind" = "ball"\n[random]\n"fault.depth" = '
            '{ dist = "uniform", low = 1e-4, high = 2e-4, by_kind = { ball = 3e-4 } }'
        ),
        "by_kind.ball: expected a table of distribution keys",
    ),
    (
        _spec(
            '[set]\n"fault.kind" = "ball"\n[random]\n"fault.depth" = '
            '{ dist = "uniform", low = 1e-4, high = 2e-4, by_kind = { ball = { mean = 1.0 } } }'
        ),
        r"by_kind\.ball: uniform takes high, low, not mean",
    ),
    (
        _spec(
            '[set]\n"fault.kind" = "ball"\n[random]\n"fault.depth" = '
            '{ dist = "uniform", low = 1e-4, high = 2e-4, by_kind = [1] }'
        ),
        "by_kind must be a table KIND",
    ),
]


@pytest.mark.parametrize("text, message", BAD, ids=[m[:24] for _, m in BAD])
def test_bad_specs_are_named(text, message):
    with pytest.raises(jg.ParameterError, match=message):
        D.parse_spec(text)


def test_cli_errors_are_one_line(capsys, tmp_path):
    assert cli.main(["dataset"]) == 2
    assert "give a spec" in capsys.readouterr().err
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    assert cli.main(["dataset", str(spec)]) == 2
    assert "--out STORE.zarr is required" in capsys.readouterr().err
    assert cli.main(["dataset", str(tmp_path / "missing.toml"), "--out", "x.zarr"]) == 2
    assert "cannot read dataset spec" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["dataset", str(spec), "--out", "x", "--workers", "2", "--scheduler", "a:1"])
    assert not pathlib.Path("x").exists()
    assert cli.main(["dataset", str(spec), "--out", str(tmp_path / "no" / "s.zarr")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert cli.main(["dataset", "--verify", str(tmp_path / "none.zarr")]) == 2
    assert "not a Zarr store" in capsys.readouterr().err


def test_example_spec_builds_in_full(tmp_path):
    # the documented example at CI size: every grid point (4 kinds x 2 widths) and the
    # random speed, load and res_k draws, with its on_failure = "error" (a load inside
    # its 120-280 N m range used to fail the equilibrium)
    text = D.example_spec()
    for old, new in (
        ("n_samples = 64", "n_samples = 16"),
        ("duration = 1.0", "duration = 0.01"),
        ("settle = 0.02", "settle = 0.005"),
    ):
        assert old in text
        text = text.replace(old, new)
    spec = D.parse_spec(text)
    report = D.build_dataset(spec, tmp_path / "example.zarr", progress=False)
    assert report.computed == report.n_chunks and report.n_samples == 16
    ds = D.open_dataset(tmp_path / "example.zarr")
    assert bool(ds["ok"].values.all()) and np.isfinite(ds["signals"].values).all()
    loads = ds["load"].values
    assert loads.min() >= 120.0 and loads.max() <= 280.0


def test_canonical_form_tells_rigs_apart_by_their_values():
    """Two specs alike but for the base rig's values (the nominal CWRU rig and the
    shipped fit, whose name resolves to the same 'cwru') build different datasets, so
    their canonical forms (the store's identity on --resume, the sim-to-real cache key)
    differ; the same spec twice, or with other comments, has one canonical form."""
    text = jg.example_dataset_spec("cwru-sim2real")
    fitted = jg.parse_dataset_spec(text)
    nominal = jg.parse_dataset_spec(text.replace('rig = "cwru-fitted"', 'rig = "cwru"'))
    assert fitted.canonical != nominal.canonical
    assert jg.parse_dataset_spec("# another comment\n" + text).canonical == fitted.canonical
