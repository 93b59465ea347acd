"""The command-line contract: outputs, parameter round trip, one-line user errors."""

import json
import pathlib
import re

import numpy as np
import pytest

import jaxgear as jg
from jaxgear.cli import main

REPO = pathlib.Path(__file__).resolve().parents[1]
SHORT = [
    "--rig",
    "cwru",
    "--duration",
    "0.05",
    "--fs",
    "12000",
]  # one compiled program for all CLI runs


def test_simulate_writes_signal_meta_and_figure(tmp_path):
    out = tmp_path / "sig.npz"
    assert main(["simulate", *SHORT, "--fault", "inner", "--seed", "5", "--out", str(out)]) == 0
    with np.load(out) as z:
        accel, fs, meta = z["accel"], float(z["fs"]), json.loads(str(z["meta"]))
    assert accel.ndim == 1 and accel.size == 600 and np.all(np.isfinite(accel))
    assert fs == 12000.0
    assert meta["seed"] == 5 and meta["fault"]["type"] == "inner"
    assert meta["params"]["blocks"]["de"]["fault"]["kind"] == [2]
    assert meta["jaxgear_version"] == jg.__version__
    assert meta["fault_frequencies_hz"]["bpfi"] == pytest.approx(162.19, abs=0.01)
    assert (tmp_path / "sig.png").stat().st_size > 10_000


def test_params_round_trip_through_config(tmp_path, capsys):
    assert main(["params", "--rig", "cwru"]) == 0
    text = capsys.readouterr().out
    assert "[A]" in text and "[S]" in text and "[D]" in text
    # every value line carries a unit and a provenance comment
    for line in text.splitlines():
        if "=" in line and not line.startswith(("#", "rig")):
            assert re.search(r"#\s*\S+.*;\s*\S", line), line
    cfg = tmp_path / "p.toml"
    cfg.write_text(text.replace("res_mass = 0.5", "res_mass = 0.25", 1))
    rig = jg._params.load_config(cfg.read_text())
    assert float(rig.blocks["de"].res_mass) == 0.25
    base = jg.rig("cwru")
    assert float(rig.blocks["de"].geometry.kb) == float(base.blocks["de"].geometry.kb)
    out = tmp_path / "s.npz"
    assert (
        main(
            [
                "simulate",
                *SHORT,
                "--config",
                str(cfg),
                "--fault",
                "none",
                "--set",
                "blocks.de.res_c=100.0",
                "--out",
                str(out),
                "--plot",
                "none",
            ]
        )
        == 0
    )
    meta = json.loads(str(np.load(out)["meta"]))
    assert meta["params"]["blocks"]["de"]["res_mass"] == 0.25
    assert meta["params"]["blocks"]["de"]["res_c"] == 100.0
    assert not (tmp_path / "s.png").exists()


def test_params_fittable_lists_only_fittable(capsys):
    assert main(["params", "--rig", "mfpt", "--fittable"]) == 0
    fields = {
        ln.split("=")[0].strip()
        for ln in capsys.readouterr().out.splitlines()
        if "=" in ln and not ln.startswith(("#", "rig"))
    }
    assert fields == set(jg._params.FITTABLE)


NORMAL = str(REPO.parent / "shared" / "data" / "cwru" / "normal_0_97.mat")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["simulate", "--duration", "-1"], "duration"),
        (["simulate", "--set", "foo"], "PATH=VALUE"),
        (["simulate", "--set", "blocks.de.kbb=1"], "unknown parameter path"),
        (["simulate", "--set", "blocks.de.res_k=abc"], "cannot parse value"),
        (["simulate", "--set", 'blocks.de.res_k="abc"'], "expected a number"),
        (["simulate", "--fs", "1e6"], "above the integration rate"),
        (["simulate", "--rig", "nope"], "unknown rig"),
        (["simulate", "--bearing", "nope"], "unknown bearing"),
        (["simulate", "--fault-width-mm", "20"], "narrower than the ball"),
        (["simulate", "--config", "/nonexistent.toml"], "cannot read"),
        (["simulate", "--out", "x.txt"], "must end in .npz"),
        (["fit", NORMAL, "--params", "blocks.de.res_kk", "--out", "f.toml"], "did you mean"),
        (["fit", NORMAL, "--band", "100,30000", "--out", "f.toml"], "fs/2"),
        (["fit", NORMAL, "--nperseg", "200000", "--out", "f.toml"], "longer record"),
        (["fit", NORMAL, "--out", "f.txt"], "must end in .toml"),
    ],
)
def test_user_errors_are_one_line_and_write_nothing(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    if "--rig" not in argv:
        argv = [argv[0], "--rig", "cwru", *argv[1:]]  # the paths above are the CWRU rig's
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("jaxgear: error:") and message in err[-1]
    assert "Traceback" not in "\n".join(err)
    assert list(tmp_path.iterdir()) == []


def test_unknown_fault_is_rejected_by_argparse(capsys):
    with pytest.raises(SystemExit) as e:
        main(["simulate", "--fault", "cage"])
    assert e.value.code == 2


def test_an_outer_race_fault_outside_the_load_zone_is_warned_of(capsys):
    """`--fault-clock` where the rig's balls carry (almost) no static load warns that the
    fault will make almost no impacts (the CWRU rig, clearance 0 [A], loaded by its
    weight: its load zone spans 3 to 9 o'clock through 6); inside the zone, no warning.
    `jaxgear.static_load_share`: 1 at the zone's centre, falling off either side, 0 at and
    beyond 90 deg with no clearance, still positive at 90 deg with the UNSW rig's
    preload (clearance -3 um: a zone wider than half the race)."""
    import argparse

    from jaxgear.cli import build_rig

    def rig_options(clock):
        return argparse.Namespace(rig="cwru", config=None, set=[], fault="outer",
                                  fault_width_mm=None, fault_clock=clock, bearing=None,
                                  shaft_hz=None)  # fmt: skip

    for clock, warned in ((3, True), (12, True), (4.5, False), (6, False), (None, False)):
        rig, block = build_rig(rig_options(clock))
        err = capsys.readouterr().err
        assert ("makes almost no impacts" in err) == warned, (clock, err)
        if clock is not None:
            assert float(np.ravel(rig.blocks[block].fault.angle)[0]) == jg.clock_angle(clock)
            assert jg.clock_hour(jg.clock_angle(clock)) == pytest.approx(clock)  # its inverse
    cwru, unsw = jg.rig("cwru"), jg.rig("unsw")
    centre = jg.load_zone_angle(cwru, "de")
    shares = [jg.static_load_share(cwru, "de", centre + np.radians(a)) for a in (0, 30, 60, 89)]
    assert shares[0] == pytest.approx(1.0) and all(np.diff(shares) < 0) and shares[-1] > 0
    assert jg.static_load_share(cwru, "de", centre + np.pi / 2) < 1e-6
    assert jg.static_load_share(cwru, "de", jg.clock_angle(12)) == 0.0
    zone = jg.load_zone_angle(unsw, "out_a")
    assert 0.01 < jg.static_load_share(unsw, "out_a", zone + np.pi / 2) < 0.2


def test_dofs_table():
    assert main(["dofs", "--rig", "cwru"]) == 0


def test_readme_commands_and_ci():
    readme = (REPO / "README.md").read_text().splitlines()
    fence = readme.index("```bash")
    run_cmd, test_cmd = readme[fence + 1], readme[fence + 2]
    assert readme[fence + 3] == "```"
    assert run_cmd.startswith("pip install") and "jaxgear simulate" in run_cmd
    assert "pytest" in test_cmd
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    assert test_cmd in ci  # CI runs the README's test command exactly as written


def test_recommended_xla_flags_are_merged_and_version_gated(monkeypatch):
    """The loop threshold and YNN entries are added to a user's XLA_FLAGS, a user's own
    emitters setting is kept, and the emitters entry is offered only on the jaxlib
    versions known to have the flag (XLA aborts on an unknown one)."""
    from jaxgear import _xla

    monkeypatch.setattr(_xla, "_jaxlib_version", lambda: (0, 10))
    merged = _xla._merge("--xla_dump_to=/tmp/x --xla_cpu_use_fusion_emitters=true").split()
    assert "--xla_dump_to=/tmp/x" in merged and "--xla_cpu_use_fusion_emitters=true" in merged
    assert "--xla_cpu_use_fusion_emitters=false" not in merged
    assert any("xla_cpu_small_while_loop_byte_threshold" in p for p in merged)
    assert _xla._YNN_OFF in merged  # not set by the user: added
    assert "--xla_cpu_use_fusion_emitters=false" in _xla._merge("").split()
    bare = _xla._merge("--xla_cpu_use_fusion_emitters").split()  # XLA reads it as true
    assert "--xla_cpu_use_fusion_emitters" in bare and _xla._EMITTERS_OFF not in bare
    for version, has_ynn, has_emitters in (((0, 7), False, False), ((0, 8), True, True),
                                          ((0, 11), True, False)):  # fmt: skip
        monkeypatch.setattr(_xla, "_jaxlib_version", lambda v=version: v)
        flags = _xla.recommended_xla_flags().split()
        assert (_xla._YNN_OFF in flags) == has_ynn
        assert (_xla._EMITTERS_OFF in flags) == has_emitters


def test_main_called_from_python_leaves_jax_config_alone(tmp_path, monkeypatch, capsys):
    """`jaxgear.cli.main` in this process does not set JAX's compilation cache; the
    ``jaxgear`` console script (``jaxgear_command``, a process of its own) does, by
    JAX's environment variables before JAX is imported: the module imports no JAX."""
    import jax

    from jaxgear import cli

    monkeypatch.setenv("JAXGEAR_CACHE_DIR", str(tmp_path / "cli-cache"))
    before = (jax.config.jax_compilation_cache_dir,
              jax.config.jax_persistent_cache_min_compile_time_secs)  # fmt: skip
    assert cli.main(["params", "--rig", "cwru"]) == 0
    assert (jax.config.jax_compilation_cache_dir,
            jax.config.jax_persistent_cache_min_compile_time_secs) == before  # fmt: skip
    assert not (tmp_path / "cli-cache").exists()
    capsys.readouterr()
    import subprocess
    import sys

    import jaxgear_command

    env = {"JAXGEAR_CACHE_DIR": str(tmp_path / "cli-cache")}
    assert jaxgear_command.cache_environment(env) == env["JAX_COMPILATION_CACHE_DIR"]
    assert env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] == "0"
    assert jaxgear_command.cache_environment({"JAXGEAR_CACHE": "0"}) is None
    code = "import sys, jaxgear_command; print('jax' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr
