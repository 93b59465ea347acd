"""Fits to several records at once (issue 14 item 4): a healthy and a fault record
sharing the structural parameters, and the fault's slot width fitted from the fault
record.

Oracle: known parameters. The "measured" records are simulated from the truth with
other slip seeds; the fit starts from perturbed values. CI-sized: 0.2 s measured at
48 kHz, 0.03 s per seed in the fit, Welch 256, three parameters, one compiled
problem serving both recovery tests.
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

import identification as idf
import jaxgear as jg

FS = 48000.0
BAND = (500.0, 20000.0)
NPERSEG = 256
DT = 6e-6  # as in test_identification: the CI-sized step for "measured" and fit alike
WIDTH = 0.007 * 25.4e-3  # CWRU's 0.007 in EDM slot [m]
PATHS = ["blocks.de.res_k", "blocks.de.res_c", "blocks.de.fault.width"]
START = np.array([1.3, 0.8, 0.6])  # start / truth


@pytest.fixture(scope="module")
def two_records():
    healthy = idf.with_excitation(jg.rig("cwru"), 20000.0, 1e-4)
    inner = jg.with_fault(healthy, "de", jg.fault("inner", WIDTH))
    targets = [
        idf.make_target(
            jg.simulate(r, duration=0.2, fs=FS, dt=DT, seed=s).accel, FS, band=BAND, nperseg=NPERSEG
        )
        for r, s in ((healthy, 101), (inner, 102))
    ]
    rigs = [healthy, inner]
    space = idf.param_space(rigs, PATHS)
    true = space.reference.copy()
    res = idf.fit(
        rigs,
        targets,
        space=space,
        start=true * START,
        duration=0.03,
        seeds=4,
        dt=DT,
        steps=12,
        progress=False,
    )
    return res, true


def test_shared_paths_and_record_suffix():
    """A path is shared by the records that have it positive; @k picks one record;
    shared values must agree; a width's box stays below half the ball."""
    h = idf.with_excitation(jg.rig("cwru"), 20000.0, 1e-4)
    f = jg.with_fault(h, "de", jg.fault("outer", WIDTH))
    s = idf.param_space(
        [h, f], ["blocks.de.res_k", "blocks.de.fault.width", "operating.force_psd@1"]
    )
    assert s.records == ((0, 1), (1,), (1,))
    assert s.upper[1] == pytest.approx(0.5 * float(h.blocks["de"].geometry.d_ball))
    assert idf._space.kind_of("blocks.de.fault.width") == "size"
    default = idf.param_space([h, f])
    assert "operating.force_psd@0" in default.paths and "operating.force_psd@1" in default.paths
    assert "blocks.de.res_k" in default.paths
    f2 = jg.set_path(f, "blocks.de.res_k", 1e9)
    with pytest.raises(jg.ParameterError, match="fit blocks.de.res_k@1 separately"):
        idf.param_space([h, f2], ["blocks.de.res_k"])
    with pytest.raises(jg.ParameterError, match="only 2 records"):
        idf.param_space([h, f], ["blocks.de.res_k@2"])
    with pytest.raises(jg.ParameterError, match="only positive"):
        idf.param_space([h, h], ["blocks.de.fault.width"])  # no record has a fault
    with pytest.raises(jg.ParameterError, match="several records"):
        idf.param_space(h, ["blocks.de.res_k@0"])
    t = idf.make_target(np.random.default_rng(0).normal(size=4800), FS, nperseg=NPERSEG)
    with pytest.raises(jg.ParameterError, match="2 rigs for 3 targets"):
        idf.fit([h, f], [t, t, t], space=s)
    with pytest.raises(jg.ParameterError, match="several targets need"):
        idf.fit(h, [t, t], space=idf.param_space(h, ["blocks.de.res_k"]))


def test_two_record_fit_recovers_shared_parameters(two_records):
    """Healthy + inner-fault records, res_k and res_c shared: converged, both within
    the issue's tolerances (3 % stiffness, 10 % damping), and each record's loss is
    reported and lower than at the start."""
    res, true = two_records
    assert res.converged, res.reason
    err = res.fitted / true - 1
    assert abs(err[0]) < 0.03 and abs(err[1]) < 0.10, err
    rl = res.record_losses
    assert len(rl["final"]) == 2 and all(b < a for a, b in zip(rl["initial"], rl["final"]))
    assert sum(rl["final"]) == pytest.approx(res.final_loss, rel=1e-9)
    rep = res.report()
    assert len(rep["records"]) == 2 and rep["params"]["blocks.de.fault.width"]["kind"] == "size"
    # the fitted rigs: shared values in both, the width only in the fault record
    assert float(np.asarray(res.rigs[0].blocks["de"].res_k)) == pytest.approx(res.fitted[0])
    assert float(np.asarray(res.rigs[1].blocks["de"].res_k)) == pytest.approx(res.fitted[0])
    assert float(np.asarray(res.rigs[0].blocks["de"].fault.width).ravel()[0]) == 0.0
    assert float(np.asarray(res.rigs[1].blocks["de"].fault.width).ravel()[0]) == pytest.approx(
        res.fitted[2]
    )


def test_fault_width_fitted_from_fault_record(two_records):
    """The slot width, started 40 % low, ends within 30 % of the truth (the issue's
    criterion for CWRU's 0.178 mm EDM slot)."""
    res, true = two_records
    assert abs(res.fitted[2] / true[2] - 1) < 0.30, res.fitted[2] / true[2]
    assert res.status[2] in ("identified", "weak")


def test_cli_fault_of_is_checked_before_any_work(tmp_path, capsys):
    """`jaxgear fit A B --fault-of B=KIND[@HOUR][:WIDTH]`: a file that is not among the
    recordings, a bad kind, clock hour or width, --fault-clock with several recordings,
    and --fit-fault-width without a fault record fail with a one-line error (exit 2)
    before any file is read or simulated."""
    from jaxgear.cli import main

    out = str(tmp_path / "f.toml")
    a, b = str(tmp_path / "a.npz"), str(tmp_path / "b.npz")  # never read: errors come first
    cases = [
        (["--fault-of", "c.npz=inner"], "matches none"),
        (["--fault-of", "b.npz=crack"], "KIND must be"),
        (["--fault-of", "b.npz=inner:-1e-4"], "WIDTH must be"),
        (["--fault-of", "b.npz=inner@3"], "@HOUR places an outer-race fault, not inner"),
        (["--fault-of", "b.npz=outer@13"], "HOUR must be a clock hour in [0, 12]"),
        (["--fault-of", "b.npz=outer@x:1e-4"], "HOUR must be a clock hour in [0, 12]"),
        (["--fault-clock", "3"], "--fault-clock are for one recording without --fault-of"),
        (["--fault-of", "b.npz"], "FILE=KIND"),
        (["--fault-of", "b.npz=inner", "--fault-of", "b.npz=outer"], "given twice"),
        (["--fit-fault-width"], "needs a --fault-of"),
    ]
    for extra, msg in cases:
        assert main(["fit", a, b, *extra, "--out", out]) == 2
        err = capsys.readouterr().err
        assert msg in err, (extra, err)


def test_fitted_cwru_rig_ships_with_the_package():
    """jaxgear.rig('cwru', fitted=True) == rig('cwru-fitted'): the parameter file in
    the package, differing from the nominal rig in the fitted values, excitation on."""
    import importlib.resources

    text = importlib.resources.files("jaxgear").joinpath("data", "cwru_fitted.toml")
    assert text.is_file()
    fitted, nominal = jg.rig("cwru", fitted=True), jg.rig("cwru")
    assert fitted.name == "cwru" and float(fitted.operating.force_band) > 0
    k = float(np.asarray(fitted.blocks["de"].res_k))
    assert k != float(np.asarray(nominal.blocks["de"].res_k))
    assert float(np.asarray(jg.rig("cwru-fitted").blocks["de"].res_k)) == k
    jg.validate_rig(fitted)
    with pytest.raises(jg.ParameterError, match="no fitted parameters"):
        jg.rig("unsw", fitted=True)


def test_fitted_cwru_rig_loads_its_drive_end_bearing():
    """Statics of the shipped fit: each bearing carries its lever-rule share of the
    rotor's weight (its shaft mass x g = 29.4 N) within 1 % and its load zone is at the
    bottom, whatever the fitted housing mounts: the shaft link is stress-free
    (`jaxgear.StressFreeSpring`). With the stressed link the previous shipped fit, whose
    drive-end mount had gone to 2e6 N/m, left 5.2 N on that bearing, and an outer-race
    fault at 6 o'clock then made almost no line."""
    rig = jg.rig("cwru", fitted=True)

    @jax.jit
    def static_fy(rig):
        model = jg.build_model(rig, jg.draw_slips(rig, jax.random.key(0)))
        q, ok = jg.equilibrium(model)
        return model.contact_forces(0.0, q, 0 * q, faults=False)[2:4], ok  # de, fe (y)

    fy, ok = static_fy(rig)
    assert bool(ok)
    fy = np.asarray(fy)
    share = [float(rig.blocks[b].shaft_mass) * float(rig.operating.gravity) for b in ("de", "fe")]
    np.testing.assert_allclose(-fy, share, rtol=0.01)


def test_the_shipped_rig_matches_the_healthy_record_on_a_fresh_seed(data_dir):
    """Issue 14's real-rig target, on the measured record: the shipped rig at record
    97's speed, 0.5 s on a seed the fit never saw, is within 2.5 dB rms of its DE log-PSD
    (0.5-20 kHz, 47 Hz bins; measured 2.36 dB on this seed, 2.28 over the benchmark's
    four) and within 3.5 dB on FE (3.05). Its background terms carry that: without them
    DE is 8.8 dB off (their power is not the bearing's, so the modes cannot make it)."""
    rec = jg.load_recording(data_dir / "cwru" / "normal_0_97.mat", channel="DE")
    fe = jg.load_recording(data_dir / "cwru" / "normal_0_97.mat", channel="FE").accel
    rig = jg.set_path(jg.rig("cwru", fitted=True), "operating.shaft_hz", float(rec.shaft_hz))
    kw = dict(duration=0.5, fs=rec.fs, dt=6e-6, seed=1001, channels=("fe.res_y",))

    def misfit(x, meas):
        return idf.log_psd_distance(x, meas, rec.fs, (500.0, 20000.0), 1024) ** 0.5

    with jax.enable_x64(True):
        s = jg.simulate(rig, **kw)
        bare = jg.with_background(jg.with_background(rig, "de", {}), "fe", {})
        s_bare = jg.simulate(bare, **kw)
    assert misfit(s.accel, rec.accel) < 2.5
    assert misfit(s.channels["fe.res_y"], fe) < 3.5
    assert misfit(s_bare.accel, rec.accel) > misfit(s.accel, rec.accel) + 3.0
