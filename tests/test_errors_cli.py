"""Issue 15: no traceback, no silent nonsense, nothing lost.

A sweep of bad and out-of-range values over the options of ``simulate``, ``params``,
``dofs``, ``diagnose`` and ``dataset``: each exits with status 2 and one line on stderr
naming the problem, no traceback, and writes nothing. Every case fails before any
simulation (nothing here compiles a solver). Then the outputs' all-or-nothing writes,
the diagnosis of flat, short and quiet records, and the rate a file states.
``docs/errors.md`` lists these cases and their messages.
"""

import json
import pathlib

import numpy as np
import pytest

import jaxgear as jg
from jaxgear.cli import main
from jaxgear.diagnostics import _plot

REPO = pathlib.Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data"
CWRU12 = str(DATA / "cwru" / "12k_Drive_End_IR007_0_105.mat")
NORMAL = str(DATA / "cwru" / "normal_0_97.mat")
CWRU_SHORT = ["--rig", "cwru", "--duration", "0.05", "--fs", "12000"]
DIAG = ["--bearing", "skf6205", "--shaft-hz", "30"]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Input files, in a directory of their own (the commands run in an empty one)."""
    d = tmp_path_factory.mktemp("inputs")
    rng = np.random.default_rng(0)
    np.save(d / "short.npy", rng.normal(size=200))
    np.save(d / "tiny.npy", rng.normal(size=20))
    np.save(d / "zero.npy", np.zeros(24000))
    np.save(d / "const.npy", np.full(24000, 3.5))
    np.save(d / "nan.npy", np.r_[rng.normal(size=23999), np.nan])
    np.save(d / "noise.npy", rng.normal(size=6000))  # 0.5 s at 12 kHz: just long enough
    (d / "u.toml").write_text(jg.to_toml(jg.rig("unsw")))
    (d / "bad.toml").write_text("rig = [unclosed")
    (d / "spec.toml").write_text(jg.example_dataset_spec())
    (d / "outdir.npz").mkdir()
    return d


def _cases(f):
    """(argv, message) for every bad input; ``f`` is the input directory."""
    ro = "/sys"  # a directory that takes no new file, even for root
    sim = [
        (["--duration", "0"], "--duration must be > 0"),
        (["--duration", "-1"], "--duration must be > 0"),
        (["--duration", "nan"], "--duration must be a finite number"),
        (["--duration", "inf"], "--duration must be a finite number"),
        (["--duration", "1e9"], "one run is limited to"),
        (["--fs", "0"], "--fs must be > 0"),
        (["--fs", "-48000"], "--fs must be > 0"),
        (["--fs", "nan"], "--fs must be a finite number"),
        (["--fs", "abc"], "invalid float value"),
        (["--fs", "1e6"], "above the integration rate"),
        (["--dt", "-1e-6"], "--dt must be > 0"),
        (["--dt=-1e-6"], "--dt must be > 0"),
        (["--dt", "0"], "--dt must be > 0"),
        (["--dt", "nan"], "--dt must be a finite number"),
        (["--shaft-hz", "0"], "--shaft-hz must be > 0"),
        (["--shaft-hz", "-30"], "--shaft-hz must be > 0"),
        (["--shaft-hz", "nan"], "--shaft-hz must be a finite number"),
        (["--shaft-hz", "1e6"], "BPFI of bearing de at 5.415e+06 Hz"),
        (["--shaft-hz", "400"], "below 0.15 fs"),
        (["--set", "operating.shaft_hz=1e5"], "operating.shaft_hz = 100000 Hz"),
        (["--seed=-1"], "--seed must be >= 0"),
        (["--seed", "-1"], "--seed must be >= 0"),
        (["--seed", "1.5"], "invalid int value"),
        (["--seed", str(2**63)], "--seed must be <="),
        (["--noise", "-1"], "--noise must be >= 0"),
        (["--noise", "nan"], "--noise must be a finite number"),
        (["--fault-width-mm", "0"], "--fault-width-mm must be > 0"),
        (["--fault-width-mm", "-1"], "--fault-width-mm must be > 0"),
        (["--fault-width-mm", "20"], "narrower than the ball"),
        (["--fault", "cage"], "invalid choice"),
        (["--bearing", "nope"], "unknown bearing"),
        (["--set", "blocks.de.res_k=[1,2]"], "expected a number of shape ()"),
        (["--set", "blocks.de.kbb=1"], "unknown parameter path"),
        (["--config", str(f / "u.toml")], "is for rig 'unsw', but --rig is 'cwru'"),
        (["--config", str(f / "bad.toml")], "not valid TOML"),
        (["--config", str(f / "missing.toml")], "cannot read --config"),
        (["--out", "/nonexistent/dir/a.npz"], "directory /nonexistent/dir does not exist"),
        (["--out", f"{ro}/a.npz"], "cannot write in"),
        (["--out", "a.txt"], "--out must end in .npz"),
        (["--out", str(f / "outdir.npz")], "is a directory"),
        (["--plot", "a.xyz"], "unsupported figure format 'xyz'"),
        (["--plot", "/nonexistent/a.png"], "does not exist"),
        (["--bogus"], "unrecognized arguments"),
    ]
    out = [(["simulate", *CWRU_SHORT, *a], m) for a, m in sim]
    out += [(["simulate", "--rig", "nope"], "unknown rig")]
    out += [
        (["params", "--rig", "nope"], "unknown rig"),
        (["params", "--bogus"], "unrecognized arguments"),
        (["dofs", "--rig", "nope"], "unknown rig"),
        ([], "the following arguments are required: command"),
    ]
    npy = str(f / "short.npy")
    diag = [
        ([str(f / "missing.mat")], "no such file"),
        ([npy], "--fs on the command line"),
        ([npy, "--fs", "12000"], "at least 6000 samples"),
        ([str(f / "tiny.npy"), "--fs", "12000"], "record too short to diagnose: 20 samples"),
        ([str(f / "zero.npy"), "--fs", "12000"], "the signal is flat"),
        ([str(f / "const.npy"), "--fs", "12000"], "the signal is flat"),
        ([str(f / "nan.npy"), "--fs", "12000"], "samples are not finite (NaN or inf"),
        ([str(f / "noise.npy"), "--fs", "100"], "fs = 100 Hz is too low"),
        ([str(f / "noise.npy"), "--fs", "0"], "--fs must be > 0"),
        ([str(f / "noise.npy"), "--fs", "nan"], "--fs must be a finite number"),
        ([str(f / "noise.npy"), "--fs", "-1"], "--fs must be > 0"),
        ([str(f / "noise.npy"), "--fs", "12000", "--shaft-hz", "0"], "--shaft-hz must be > 0"),
        ([str(f / "noise.npy"), "--fs", "12000", "--shaft-hz", "-30"], "--shaft-hz must be >"),
        ([str(f / "noise.npy"), "--fs", "12000", "--shaft-hz", "1e5"], "is too low for shaft"),
        ([str(f / "noise.npy"), "--fs", "12000", "--bearing", "nope"], "unknown bearing"),
        ([str(f / "noise.npy"), "--fs", "12000", "--json", "/nonexistent/d.json"], "not exist"),
        ([str(f / "noise.npy"), "--fs", "12000", "--json", f"{ro}/d.json"], "cannot write in"),
        ([str(f / "noise.npy"), "--fs", "12000", "--json", str(f)], "is a directory"),
        ([str(f / "noise.npy"), "--fs", "12000", "--plot", "o.xyz"], "unsupported figure"),
        ([CWRU12, "--fs", "48000"], "its name says 12000 Hz"),
        ([CWRU12, "--fs", "1000"], "contradicts"),
        ([CWRU12, "--shaft-hz", "0"], "--shaft-hz must be > 0"),
        ([CWRU12, "--shaft-hz", "1e5"], "is too low for shaft speed 100000 Hz"),
        ([CWRU12, "--channel", "XX"], "unknown CWRU channel 'XX'"),
        ([CWRU12, "--geometry", "9,7.94"], "--geometry expects"),
    ]
    out += [(["diagnose", a[0], *DIAG, *a[1:]], m) for a, m in diag]
    spec = str(f / "spec.toml")
    out += [
        (["dataset"], "give a spec"),
        (["dataset", spec], "--out STORE.zarr is required"),
        (["dataset", str(f / "missing.toml"), "--out", "s.zarr"], "cannot read dataset spec"),
        (["dataset", spec, "--out", "/nonexistent/s.zarr"], "does not exist"),
        (["dataset", spec, "--out", f"{ro}/s.zarr"], "cannot write in"),
        (["dataset", spec, "--out", "s.zarr", "--chunk", "0"], "--chunk must be"),
        (["dataset", spec, "--out", "s.zarr", "--workers", "0"], "--workers must be"),
        (["dataset", "--verify", "missing.zarr"], "not a Zarr store"),
        (["dataset", "--out", "missing.zarr", "--resume"], "not a Zarr store"),
    ]
    return out


# the case list needs the input directory: build it with a placeholder, fill it per test
_IDS = [" ".join(a)[:60] for a, _ in _cases(pathlib.Path("F"))]


@pytest.mark.parametrize("index", range(len(_IDS)), ids=_IDS)
def test_bad_input_is_one_line_exit_2_nothing_written(index, files, tmp_path, capsys, monkeypatch):
    argv, message = _cases(files)[index]
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in files.iterdir())
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse
        rc = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, err
    assert len(err) == 1, err
    assert err[0].startswith("jaxgear: error:") and message in err[0], err[0]
    assert "Traceback" not in err[0]
    assert list(tmp_path.iterdir()) == []
    assert sorted(p.name for p in files.iterdir()) == before
    assert not pathlib.Path("/nonexistent").exists()


# ------------------------------------------------------------- all-or-nothing outputs


class _Signal:
    """What the CLI reads of a `jaxgear.Signal` (the tacho channel included)."""

    def __init__(self, rig, fs):
        self.accel = np.random.default_rng(0).normal(size=600)
        self.fs = fs
        self.meta = {"rig": rig.name}
        self.shaft_angle = 2 * np.pi * 30.0 * np.arange(600) / fs
        self.tacho = np.arange(0.0, 600 / fs, 1 / 30.0)


@pytest.fixture
def fake_simulate(monkeypatch):
    """jg.simulate replaced by a stand-in: the CLI's checks and writes, no solver."""
    seen = []

    def fake(rig, *, duration, fs, seed, noise_std, **kw):
        seen.append(rig)
        return _Signal(rig, fs)

    monkeypatch.setattr(jg, "simulate", fake)
    return seen


def test_simulate_writes_both_outputs_or_neither(fake_simulate, tmp_path, monkeypatch):
    out = tmp_path / "s.npz"
    argv = ["simulate", *CWRU_SHORT, "--out", str(out), "--plot", str(tmp_path / "s.svg")]
    assert main(argv) == 0
    assert out.stat().st_size > 0 and (tmp_path / "s.svg").read_text().startswith("<?xml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.npz", "s.svg"]

    def broken(*a, **k):
        raise RuntimeError("disk full while drawing")

    monkeypatch.setattr(_plot, "plot_signal", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        main([*argv[:-4], "--out", str(tmp_path / "t.npz"), "--plot", str(tmp_path / "t.png")])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.npz", "s.svg"]  # no t.*, no temp


def test_config_rig_is_used_without_rig_and_checked_with_it(fake_simulate, tmp_path, files):
    out = str(tmp_path / "u.npz")
    argv = ["simulate", "--config", str(files / "u.toml"), "--out", out, "--plot", "none"]
    argv += ["--duration", "0.05", "--fs", "12000"]
    assert main(argv) == 0 and fake_simulate[-1].name == "unsw"
    assert main([*argv, "--rig", "unsw"]) == 0 and fake_simulate[-1].name == "unsw"
    assert main([*argv, "--rig", "mfpt"]) == 2


def _strict_json(text):
    def refuse(token):
        raise ValueError(f"non-finite JSON token {token}")

    return json.loads(text, parse_constant=refuse)


def test_quiet_record_gives_verdict_none_with_finite_json(files, tmp_path, monkeypatch, capsys):
    """White noise of the minimum length: a verdict of none, every number finite; a
    figure that fails takes the JSON with it."""
    out = tmp_path / "d.json"
    argv = ["diagnose", str(files / "noise.npy"), "--fs", "12000", *DIAG, "--json", str(out)]
    assert main(argv) == 0
    d = _strict_json(out.read_text())
    assert d["verdict"] == "none" and np.isfinite(d["margin_db"]) and np.isfinite(d["kurtosis"])
    assert all(np.isfinite(v["db"]) for v in d["lines"].values())

    def broken(*a, **k):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(_plot, "plot_diagnosis", broken)
    out.unlink()
    with pytest.raises(RuntimeError):
        main([*argv, "--plot", str(tmp_path / "d.png")])
    assert list(tmp_path.iterdir()) == []


def test_diagnose_api_never_returns_nan():
    """The library call, with a given band too (its kurtosis used to be NaN)."""
    from jaxgear.diagnostics._verdict import diagnose

    x = np.random.default_rng(1).normal(size=6000)
    d = diagnose(x, 12000.0, jg.bearing("skf6205"), 30.0, band=(2000.0, 4000.0))
    json.dumps(d.as_dict(), allow_nan=False)
    with pytest.raises(jg.ParameterError, match="too short"):
        diagnose(x[:200], 12000.0, jg.bearing("skf6205"), 30.0)


def test_fs_against_what_the_file_states(tmp_path, capsys):
    """A CWRU 12k_ file's name states its rate (an error to contradict); record 97's
    48 kHz is known from CWRU's tables, not the file (a one-line warning), and read at the
    wrong rate its shaft lines no longer match its RPM (a second warning)."""
    assert main(["diagnose", NORMAL, "--fs", "12000", "--json", str(tmp_path / "d.json")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == (
        "jaxgear: warning: --fs 12000, but CWRU record 97 (normal baseline 0 hp, the Bearing "
        "Data Center's tables) is sampled at 48000 Hz"
    )
    assert len(err) == 2 and err[1].startswith("jaxgear: warning: the shaft speed used"), err
    assert main(["diagnose", CWRU12, "--fs", "12000", "--json", str(tmp_path / "e.json")]) == 0
    assert _strict_json((tmp_path / "e.json").read_text())["verdict"] == "inner"


def test_docs_errors_lists_every_case():
    """docs/errors.md shows each case of the sweep with its message."""
    doc = (REPO / "docs" / "errors.md").read_text()
    missing = [m for _, m in _cases(pathlib.Path("F")) if m not in doc]
    assert not missing, missing
    assert "docs/errors.md" in (REPO / "README.md").read_text()


# ------------------------------------------- conflicting and ignored options (audit)

CWRU3001 = str(DATA / "cwru" / "12k_Drive_End_IR028_0_3001.mat")  # no RPM stated


@pytest.fixture
def no_work(monkeypatch):
    """A simulation, an excitation calibration, a fit or a diagnosis fails the test:
    each refusal comes before any of them."""
    import identification
    from jaxgear.diagnostics import _verdict

    def boom(*a, **k):
        raise AssertionError("work ran before the options were checked")

    monkeypatch.setattr(jg, "simulate", boom)
    monkeypatch.setattr(identification, "calibrate_excitation", boom)
    monkeypatch.setattr(identification, "fit", boom)
    monkeypatch.setattr(_verdict, "diagnose", boom)


def _conflicts(f):
    """(argv, the whole error line after 'jaxgear: error: ') for each refused
    combination; ``f`` is the input directory."""
    npy = str(f / "noise.npy")
    fit = ["fit", NORMAL, "--out", "f.toml"]
    return [
        # 1: two outputs of one command on one file
        (["diagnose", npy, "--fs", "12000", *DIAG, "--json", "same.png", "--plot", "same.png"],
         "--json and --plot name the same file same.png"),
        (["diagnose", npy, "--fs", "12000", *DIAG, "--json", "a/../d.png", "--plot", "d.png"],
         "--json and --plot name the same file d.png"),
        ([*fit, "--report", "r.json", "--checkpoint", "r.json"],
         "--report and --checkpoint name the same file r.json"),
        ([*fit, "--checkpoint", NORMAL],
         f"--checkpoint {NORMAL} is the input file: it would be overwritten"),
        # 2: options of a mode that is off
        ([*fit, "--post-duration", "1"],
         "--post-duration applies to --post-modes only: add --post-modes N or drop it"),
        ([*fit, "--post-background", "2"],
         "--post-background is fitted with the post-filter modes: add --post-modes N"),
        ([*fit, "--post-modes", "2", "--post-background", "-1"],
         "--post-background must be >= 0, got -1"),
        ([*fit, "--method", "lm", "--lr", "0.1"],
         "--lr applies to --method adam only (--method is lm): drop --lr"),
        ([*fit, "--method", "lbfgs", "--lr", "0.1"],
         "--lr applies to --method adam only (--method is lbfgs): drop --lr"),
        # 3: alternatives of the usage line
        (["diagnose", CWRU12, "--shaft-hz", "30", "--speed-range", "1700,1800"],
         "give --shaft-hz or --speed-range, not both"),
        # 4: a slot width with no fault
        (["simulate", *CWRU_SHORT, "--fault", "none", "--fault-width-mm", "0.5"],
         "--fault-width-mm needs a fault: --fault is none"),
        ([*fit, "--fault-width-mm", "0.5"], "--fault-width-mm needs a fault: --fault is none"),
        # an outer-race fault's clock position: for outer-race kinds, an hour in [0, 12]
        (["simulate", *CWRU_SHORT, "--fault", "inner", "--fault-clock", "3"],
         "--fault-clock places an outer-race fault; --fault is inner (an inner-race or ball "
         "fault turns with its ring or ball)"),
        (["simulate", *CWRU_SHORT, "--fault", "outer", "--fault-clock", "13"],
         "--fault-clock (an hour) must be <= 12, got 13.0"),
        (["fit", NORMAL, CWRU12, "--out", "f.toml", "--fault", "inner"],
         "--fault, --fault-width-mm and --fault-clock are for one recording without "
         "--fault-of: give the fault as --fault-of FILE=KIND[@HOUR][:WIDTH]"),
        ([*fit, "--fault", "inner", "--fault-of", "normal_0_97.mat=outer"],
         "--fault, --fault-width-mm and --fault-clock are for one recording without "
         "--fault-of: give the fault as --fault-of FILE=KIND[@HOUR][:WIDTH]"),
        # 5: --channel on a file of unnamed columns
        (["diagnose", npy, "--fs", "12000", *DIAG, "--channel", "FE"],
         "--channel names a CWRU channel or an .npz array; a .npy file is read from its "
         "first column: drop --channel"),
        (["fit", npy, "--fs", "12000", "--channel", "DE", "--out", "f.toml"],
         "--channel names a CWRU channel or an .npz array; a .npy file is read from its "
         f"first column ({npy}): drop --channel"),
        # 7: no nominal speed to use as is
        (["diagnose", npy, "--fs", "12000", "--bearing", "skf6205", "--speed-range",
          "1700,1800", "--no-speed-estimate"],
         f"--no-speed-estimate uses a nominal speed, and {npy} states none: give --shaft-hz"),
        (["diagnose", CWRU3001, "--no-speed-estimate"],
         f"--no-speed-estimate uses a nominal speed, and {CWRU3001} states none: give "
         "--shaft-hz"),
    ]  # fmt: skip


_CONFLICT_IDS = [" ".join(a)[:60] for a, _ in _conflicts(pathlib.Path("F"))]


@pytest.mark.parametrize("index", range(len(_CONFLICT_IDS)), ids=_CONFLICT_IDS)
def test_conflicting_options_are_refused_before_any_work(
    index, files, tmp_path, capsys, monkeypatch, no_work
):
    argv, message = _conflicts(files)[index]
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"jaxgear: error: {message}"]
    assert list(tmp_path.iterdir()) == []


def test_outputs_through_a_link_to_one_file_are_refused(tmp_path, capsys, monkeypatch, no_work):
    """simulate --out/--plot and fit --out/--checkpoint: a link to the other output is
    the same file (an --out ending in .npz and a figure's suffix differ otherwise)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.png").symlink_to(tmp_path / "s.npz")
    assert main(["simulate", *CWRU_SHORT, "--out", "s.npz", "--plot", "s.png"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "jaxgear: error: --out and --plot name the same file s.png"
    ]
    (tmp_path / "c.npz").symlink_to(tmp_path / "f.toml")
    assert main(["fit", NORMAL, "--out", "f.toml", "--checkpoint", "c.npz"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "jaxgear: error: --out and --checkpoint name the same file c.npz"
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.npz", "s.png"]  # the links only


def test_fit_method_options_accepted_where_they_apply():
    """--lr with adam and --post-duration with --post-modes pass the checks; left out,
    they take their defaults; --plot none is no figure."""
    from identification._cli import _check_options
    from jaxgear.cli._main import _parser

    def checked(*extra):
        a = _parser().parse_args(["fit", NORMAL, "--out", "f.toml", *extra])
        _check_options(a)
        return a

    a = checked("--method", "adam", "--lr", "0.1", "--post-modes", "2", "--post-duration", "2")
    assert (a.lr, a.post_duration) == (0.1, 2.0)
    a = checked("--plot", "none")
    assert (a.lr, a.post_duration, a.plot) == (0.05, 1.0, None)


def test_diagnose_plot_none_writes_no_figure(files, tmp_path, capsys, monkeypatch):
    """--plot none means no figure, as for simulate."""
    monkeypatch.chdir(tmp_path)
    argv = ["diagnose", str(files / "noise.npy"), "--fs", "12000", *DIAG, "--json", "d.json"]
    assert main([*argv, "--plot", "none"]) == 0
    assert capsys.readouterr().err == ""
    assert [p.name for p in tmp_path.iterdir()] == ["d.json"]


def test_speed_range_on_a_file_that_states_its_speed_is_noted(tmp_path, capsys, monkeypatch):
    """The file's speed is used (refined); the search range is not, and a note says so."""
    monkeypatch.chdir(tmp_path)
    meta = json.dumps({"fault_frequencies_hz": {"shaft": 30.0}})
    x = np.random.default_rng(2).normal(size=6000)
    np.savez(tmp_path / "r.npz", accel=x, fs=np.float64(12000.0), meta=meta)
    argv = ["diagnose", "r.npz", "--bearing", "skf6205", "--speed-range", "1700,1800"]
    assert main(argv) == 0
    assert capsys.readouterr().err.strip().splitlines() == [
        "jaxgear: note: --speed-range not used: r.npz states its shaft speed (1800 rpm)"
    ]
