"""Inputs a user meets outside the shared set (an audit of the command line on copies of
the shared records): other CWRU names, files of several records, tables with a time
column, outputs that would overwrite the input, sizes that exhaust memory."""

import json

import numpy as np
import pytest
import scipy.io
from bench_support import load_benchmark

import jaxgear as jg
from jaxgear.cli import main
from jaxgear.diagnostics import load


def _vars(path):
    return {k: v for k, v in scipy.io.loadmat(path).items() if not k.startswith("__")}


def test_the_normal_baseline_is_read_at_48_khz_under_any_of_its_names(data_dir, tmp_path):
    """CWRU's normal baseline (records 97-100) is sampled at 48 kHz; a name of the archive
    (normal_<load>_<record>.mat) or the bare record number must not fall back to 12 kHz
    (read at 12 kHz, record 97 reads as a clear ball fault)."""
    m = {k.replace("X097", "X100"): v for k, v in _vars(data_dir / "cwru/normal_0_97.mat").items()}
    for name in ("normal_3_100.mat", "100.mat"):  # CWRU's own downloads: <record>.mat
        scipy.io.savemat(tmp_path / name, m)
        rec = load(tmp_path / name)
        assert rec.fs == 48000.0 and rec.meta["record"] == "100", rec.meta
        assert not rec.meta.get("fs_assumed")


def test_a_name_without_a_rate_gets_it_from_the_shaft_lines(data_dir, tmp_path):
    """A record outside CWRU's catalogue, named by a number, says no rate: one whose shaft
    harmonics stand out when it is read at 48 kHz is at 48 kHz (three 12 kHz and 48 kHz
    shared records renumbered, variables and all, come out right)."""
    for name, rate in (("48k_Drive_End_OR007@3_0_148.mat", 48000.0),
                       ("48k_Drive_End_B021_0_226.mat", 48000.0),
                       ("12k_Drive_End_IR007_0_105.mat", 12000.0),
                       ("12k_Drive_End_B021_0_222.mat", 12000.0)):  # fmt: skip
        number = name.rsplit("_", 1)[1].removesuffix(".mat")
        m = {k.replace(f"X{number}", f"X9{number}"): v
             for k, v in _vars(data_dir / "cwru" / name).items()}  # fmt: skip
        scipy.io.savemat(tmp_path / f"9{number}.mat", m)
        rec = load(tmp_path / f"9{number}.mat")
        assert rec.fs == rate and "cwru" not in rec.meta, (name, rec.meta)
        note = "read at 48000 Hz" if rate == 48000.0 else "12000 Hz assumed"
        assert any(note in n for n in rec.meta["notes"]), rec.meta["notes"]
    m = _vars(data_dir / "cwru/48k_Drive_End_OR007@3_0_148.mat")
    del m["X148RPM"]  # no speed: no inference; the catalogue knows record 148's rate
    scipy.io.savemat(tmp_path / "148.mat", m)
    rec = load(tmp_path / "148.mat")
    assert rec.fs == 48000.0 and "tables" in rec.meta["fs_source"]
    m = {k.replace("X148", "X9148"): v for k, v in m.items()}  # and outside it: 12 kHz, said
    scipy.io.savemat(tmp_path / "9148.mat", m)
    rec = load(tmp_path / "9148.mat")
    assert rec.fs == 12000.0 and rec.meta["fs_assumed"]


def test_the_cwru_catalogue_agrees_with_every_shared_records_name(data_dir, tmp_path):
    """The catalogue (the Bearing Data Center's tables) against an independent source,
    the archive names of the 15 shared records: same fault, size, position, load, end and
    rate, and a copy under CWRU's own download name (<record>.mat) is read as under the
    archive's name (channel, rate, variable)."""
    paths = sorted((data_dir / "cwru").glob("*.mat"))
    assert len(paths) == 15
    for path in paths:
        info = jg.cwru_record(path.name)  # raises if the name contradicts the table
        assert info is not None and path.name.endswith(f"_{info.record}.mat"), path.name
        assert any(jg.cwru_record(k) == info for k in _vars(path)), path.name  # X056 -> 3001
        bare = tmp_path / f"{info.record}.mat"
        bare.write_bytes(path.read_bytes())
        named, plain = load(path), load(bare)
        assert (plain.fs, plain.meta["channel"], plain.meta["variable"]) == (
            named.fs,
            named.meta["channel"],
            named.meta["variable"],
        ), path.name
        assert plain.meta["cwru"]["fault"] == info.fault and not plain.meta.get("fs_assumed")
    assert jg.cwru_record("3001.mat").bearing is None  # NTN, geometry not given by CWRU
    assert jg.cwru_record("12k_Fan_End_B007_0_282.mat").bearing == "skf6203"
    assert jg.cwru_record("not_cwru.mat") is None and jg.cwru_record("999.mat") is None
    with pytest.raises(jg.ParameterError, match="CWRU record 105 is DE inner"):
        jg.cwru_record("12k_Drive_End_IR007_1_105.mat")  # the load contradicts the table


def test_cwru_download_names_are_labelled_and_read_on_the_faulted_bearing(data_dir, tmp_path):
    """CWRU's own downloads (<record>.mat) and names with no record (B007_0.mat, as many
    mirrors lay them out): the benchmarks label them, the loader reads a fan-end record's
    FE channel, and `jaxgear diagnose` uses the fan-end bearing and says when CWRU gives
    no geometry (the 0.028 in faults' NTN bearings)."""
    src = data_dir / "cwru"
    (tmp_path / "282.mat").write_bytes((src / "12k_Fan_End_B007_0_282.mat").read_bytes())
    (tmp_path / "B007_0.mat").write_bytes((src / "12k_Drive_End_B007_0_118.mat").read_bytes())
    rec = load(tmp_path / "282.mat")
    assert rec.meta["channel"] == "FE" and rec.meta["cwru"]["end"] == "FE"
    assert load(tmp_path / "B007_0.mat").meta["cwru"]["record"] == 118
    diagnose_cwru = load_benchmark("diagnose_cwru")
    assert diagnose_cwru.label("baseline_2.mat")["fault"] == "none"  # MFPT healthy
    lab = diagnose_cwru.label("282.mat")
    assert (lab["end"], lab["fault"], lab["size_in"], lab["load_hp"]) == ("FE", "ball", 0.007, 0)
    s2r = load_benchmark("sim2real").parse_cwru_name("282.mat")
    assert (s2r["bearing"], s2r["label"], s2r["fs"]) == ("fe", "ball", 12000.0)
    with pytest.raises(ValueError):
        load_benchmark("sim2real").parse_cwru_name("B007_0.mat")  # the name alone says nothing
    renamed = tmp_path / "12k_Drive_End_IR007_1_105.mat"  # a name the table contradicts
    renamed.write_bytes((src / "12k_Drive_End_IR007_0_105.mat").read_bytes())
    assert any("not looked up in the CWRU catalogue" in n for n in load(renamed).meta["notes"])
    # the label a name gives, the benchmarks' one rule: the archive name as it stands (1 hp
    # here, though the table says record 105 is at 0 hp), else the catalogue's
    assert jg.diagnostics.cwru_label(renamed.name).load_hp == 1
    assert jg.diagnostics.cwru_label("X056_DE_time").record == 3001  # an alias variable
    assert jg.diagnostics.cwru_label("B007_0.mat") is None


def test_diagnose_reads_a_download_name_with_its_bearing(data_dir, tmp_path, capsys):
    src = data_dir / "cwru"
    (tmp_path / "282.mat").write_bytes((src / "12k_Fan_End_B007_0_282.mat").read_bytes())
    (tmp_path / "3001.mat").write_bytes((src / "12k_Drive_End_IR028_0_3001.mat").read_bytes())
    out = tmp_path / "d.json"
    assert main(["diagnose", str(tmp_path / "282.mat"), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["bearing"] == "skf6203" and d["channel"] == "FE"
    capsys.readouterr()
    assert main(["diagnose", str(tmp_path / "3001.mat"), "--json", str(out)]) == 0
    err = capsys.readouterr().err
    assert "NTN bearing" in err and "read with the skf6205's defect frequencies" in err
    d = json.loads(out.read_text())
    assert d["bearing"] == "skf6205" and any("NTN" in n for n in d["notes"])


def test_a_file_of_several_records_reads_the_one_its_name_names(data_dir, tmp_path):
    both = {**_vars(data_dir / "cwru/12k_Drive_End_B007_0_118.mat"),
            **_vars(data_dir / "cwru/12k_Drive_End_IR007_0_105.mat")}  # fmt: skip
    for name in ("12k_Drive_End_IR007_0_105.mat", "105.mat"):
        path = tmp_path / name
        scipy.io.savemat(path, both)
        rec = load(path)
        assert rec.meta["variable"] == "X105_DE_time", name
        np.testing.assert_array_equal(rec.signal, both["X105_DE_time"].ravel())
        assert rec.shaft_hz == pytest.approx(float(both["X105RPM"].ravel()[0]) / 60)
        assert any("read X105_DE_time" in n for n in rec.meta["notes"])


def test_channels_are_checked_and_a_fan_end_record_reads_its_own(data_dir):
    fe = load(data_dir / "cwru/12k_Fan_End_IR007_0_278.mat")
    assert fe.meta["channel"] == "FE" and fe.meta["variable"] == "X278_FE_time"
    de = load(data_dir / "cwru/12k_Fan_End_IR007_0_278.mat", channel="de")
    assert de.meta["channel"] == "DE"
    with pytest.raises(jg.ParameterError, match="unknown CWRU channel"):
        load(data_dir / "cwru/12k_Drive_End_IR007_0_105.mat", channel=".*")
    with pytest.raises(jg.ParameterError, match="one channel"):
        load(data_dir / "mfpt/InnerRaceFault_vload_3.mat", channel="DE")


def test_a_table_with_a_time_column_reads_the_signal(tmp_path):
    x = np.random.default_rng(0).standard_normal(4000)
    path = tmp_path / "two.csv"
    np.savetxt(path, np.c_[np.arange(x.size) / 12000.0, x], delimiter=",")
    rec = load(path, fs=12000.0)
    np.testing.assert_allclose(rec.signal, x, rtol=1e-6, atol=1e-12)
    assert "time axis" in rec.meta["notes"][0]
    with pytest.raises(jg.ParameterError, match="time axis at 12000 Hz, but --fs is 48000"):
        load(path, fs=48000.0)
    six = tmp_path / "six.csv"  # a time column written to 6 digits, as spreadsheets do
    np.savetxt(six, np.c_[np.arange(x.size) / 12000.0, x], fmt="%.6f", delimiter=",")
    assert np.allclose(load(six, fs=12000.0).signal, x, atol=1e-6)
    index = tmp_path / "index.csv"
    np.savetxt(index, np.c_[np.arange(x.size), x], delimiter=",")
    rec = load(index, fs=12000.0)
    assert np.allclose(rec.signal, x) and "sample index" in rec.meta["notes"][0]
    np.save(tmp_path / "one.npy", np.c_[x, 2 * x])  # no time column: the first, as before
    rec = load(tmp_path / "one.npy", fs=12000.0)
    np.testing.assert_array_equal(rec.signal, x)
    assert rec.meta["notes"] == ["the table has 2 columns: read the first"]
    import scipy.io.wavfile

    scipy.io.wavfile.write(tmp_path / "two.wav", 12000, np.c_[x, 2 * x].astype(np.float32))
    rec = load(tmp_path / "two.wav")
    assert np.allclose(rec.signal, x) and "2 channels: read the first" in rec.meta["notes"][0]


def test_an_npz_array_of_several_signals_is_refused_not_concatenated(tmp_path):
    """An .npz array holding several channels (rows or columns) is refused with its
    shape (ravelling it would interleave or chain the channels into one long record);
    one column, as CWRU stores signals, reads as the signal."""
    x = np.random.default_rng(1).standard_normal((3, 4000))
    for name, arr in (("rows.npz", x), ("cols.npz", x.T)):
        np.savez(tmp_path / name, accel=arr, fs=np.float64(12000.0))
        with pytest.raises(jg.ParameterError, match=r"shape \(.*\).*--channel"):
            load(tmp_path / name)
    np.savez(tmp_path / "one.npz", accel=x[0][:, None], fs=np.float64(12000.0))
    np.testing.assert_array_equal(load(tmp_path / "one.npz").signal, x[0])


def test_outputs_never_overwrite_the_input_and_bad_geometry_is_named(data_dir, tmp_path, capsys):
    src = data_dir / "cwru/12k_Drive_End_IR007_0_105.mat"
    path = tmp_path / "v.mat"
    path.write_bytes(src.read_bytes())
    assert main(["diagnose", str(path), "--json", str(path)]) == 2
    assert "is the input file" in capsys.readouterr().err
    assert path.read_bytes() == src.read_bytes()
    assert main(["diagnose", str(path), "--geometry", "9.5,7.94,39.04,0"]) == 2
    assert "positive integer, got 9.5" in capsys.readouterr().err
    for n in ("inf", "nan"):
        assert main(["diagnose", str(path), "--geometry", f"{n},7.94,39.04,0"]) == 2
        assert "positive integer" in capsys.readouterr().err
    assert main(["diagnose", str(path), "--geometry", "9,7.94,39.04,0", "--bearing",
                 "skf6205"]) == 2  # fmt: skip
    assert "not both" in capsys.readouterr().err


def test_simulate_refuses_a_step_count_that_exhausts_memory(tmp_path, capsys):
    out = tmp_path / "x.npz"
    argv = ["simulate", "--rig", "cwru", "--duration", "0.05", "--fs", "12000"]
    assert main([*argv, "--dt", "1e-10", "--plot", "none", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "integration steps" in err and "limited to 2e+07" in err
    assert not out.exists()


def test_diagnose_benchmark_reports_unreadable_records_and_bad_folders(data_dir, tmp_path):
    bench = load_benchmark("diagnose_cwru")
    folder = tmp_path / "recs"
    folder.mkdir()
    m = _vars(data_dir / "cwru/12k_Drive_End_IR007_0_105.mat")
    m["X105_DE_time"] = m["X105_DE_time"][:3600]  # 0.3 s: too short to diagnose
    scipy.io.savemat(folder / "12k_Drive_End_IR014_1_170.mat", m)
    out = tmp_path / "d.json"
    assert bench.main(["--records", str(folder), "--json", str(out)]) == 0
    (row,) = json.loads(out.read_text())["rows"]
    assert row["verdict"] == "error" and "too short" in row["error"] and not row["correct"]
    with pytest.raises(SystemExit):
        bench.main(["--records", str(tmp_path / "nowhere")])
    with pytest.raises(SystemExit):
        bench.main(["--records", str(tmp_path / "recs"), "--json", "/nonexistent/x.json"])


def test_arrays_that_are_not_real_numbers_are_refused(tmp_path):
    """Strings or complex values in a table are refused by name, not cast (a bare
    ValueError, or the imaginary part dropped with only a NumPy warning)."""
    x = np.random.default_rng(0).normal(size=4096)
    for name, arr, kind in (("s.npy", np.array(["a", "b"]), "non-numeric"),
                            ("c.npy", x.astype(complex), "complex")):  # fmt: skip
        np.save(tmp_path / name, arr)
        with pytest.raises(jg.ParameterError, match=f"{name}: expected real numbers, got a {kind}"):
            load(tmp_path / name, fs=12000.0)
        with pytest.raises(jg.ParameterError, match=kind):
            jg.one_signal(arr, "x")
    with pytest.raises(jg.ParameterError, match="is a directory"):
        load(tmp_path, fs=12000.0)


def test_a_mat_file_without_cwru_channels_lists_its_variables(tmp_path):
    scipy.io.savemat(tmp_path / "mine.mat", {"vib": np.zeros((100, 1)), "rate": 12000.0})
    with pytest.raises(jg.ParameterError, match="this file has variables rate, vib"):
        load(tmp_path / "mine.mat")


def test_a_speed_or_rate_field_that_holds_no_number_is_named_not_a_traceback(tmp_path):
    """A CWRU RPM variable of text, empty or a struct, and an MFPT rate field of text, are
    noted as no stated speed (the tacho-less search then runs); an MFPT sample rate of no
    number is an error naming the field, unless --fs gives it (helper-38: each was a
    ValueError, IndexError or TypeError traceback)."""
    x = np.random.default_rng(0).normal(size=(24000, 1))
    rpms = {"text": "1797 rpm", "empty": np.zeros((0, 0)), "struct": {"value": 1797.0}}
    for kind, rpm in rpms.items():
        scipy.io.savemat(tmp_path / "105.mat", {"X105_DE_time": x, "X105RPM": rpm})
        rec = load(tmp_path / "105.mat")
        assert rec.shaft_hz is None, kind
        assert any("X105RPM holds no number" in n for n in rec.meta["notes"]), (kind, rec.meta)
    scipy.io.savemat(tmp_path / "105.mat", {"X105_DE_time": x, "X105RPM": "1797"})
    assert load(tmp_path / "105.mat").shaft_hz == pytest.approx(29.95)  # a numeric string

    def mfpt(sr, rate):
        b = {"gs": x, "sr": sr, "rate": rate, "load": 270.0}
        scipy.io.savemat(tmp_path / "m.mat", {"bearing": b})
        return tmp_path / "m.mat"

    rec = load(mfpt(48828.0, "25 Hz"))
    assert rec.shaft_hz is None and rec.fs == 48828.0 and "bearing.rate" in rec.meta["notes"][0]
    with pytest.raises(jg.ParameterError, match=r"bearing.sr \(the sample rate\) holds no"):
        load(mfpt(np.zeros((0, 0)), 25.0))
    assert load(mfpt(np.zeros((0, 0)), 25.0), fs=48828.0).fs == 48828.0


def test_fs_overrides_a_name_only_where_the_shaft_lines_contradict_the_name(data_dir, tmp_path):
    """A 48 kHz record decimated to 12 kHz but not renamed: --fs 12000 is taken (its shaft
    lines, at its RPM, stand at 12 kHz and not at the 48 kHz its name states), with a
    note; it was refused, and the advice to drop --fs read it at 48 kHz, wrongly. The
    original record with --fs 12000 is still refused: its lines confirm its name (read at
    12 kHz, a 48 kHz record shows its 4th, 8th, ... harmonics as a shaft comb too)."""
    import scipy.signal

    name = "48k_Drive_End_B021_0_226.mat"
    m = _vars(data_dir / "cwru" / name)
    small = {k: (scipy.signal.decimate(v.ravel(), 4, ftype="fir")[:, None] if "_time" in k else v)
             for k, v in m.items()}  # fmt: skip
    scipy.io.savemat(tmp_path / name, small)
    rec = load(tmp_path / name, fs=12000.0)
    assert rec.fs == 12000.0
    assert any("agree with the given 12000 Hz" in n for n in rec.meta["notes"]), rec.meta
    with pytest.raises(jg.ParameterError, match="contradicts .*rename a file resampled"):
        load(data_dir / "cwru" / name, fs=12000.0)


def test_tables_with_a_header_or_other_separators_and_bad_arguments(data_dir, tmp_path, capsys):
    """helper-38's audit: a .csv with a header line (pandas' to_csv) or separated by
    semicolons, tabs or spaces is read (a header skipped with a note; it was refused);
    NaNs are counted and located; diagnose refuses a rate given as text, a speed_range
    that is no (low, high) pair and a kurtogram depth below 1; a --bearing other than
    the CWRU record's faulted one is noted."""
    x = np.random.default_rng(1).normal(size=12000)
    (tmp_path / "h.csv").write_text("accel_g\n" + "\n".join(f"{v:.6f}" for v in x) + "\n")
    rec = load(tmp_path / "h.csv", fs=12000.0)
    assert rec.signal.size == 12000 and "a header ('accel_g')" in rec.meta["notes"][0]
    for sep in (";", "\t", " "):
        rows = "\n".join(f"{i / 12000:.8f}{sep}{v:.6f}" for i, v in enumerate(x))
        (tmp_path / "s.csv").write_text(rows + "\n")
        got = load(tmp_path / "s.csv", fs=12000.0).signal  # the time column is skipped
        np.testing.assert_allclose(got, x, atol=1e-6)
    y = x.copy()
    y[[100, 5000]] = np.nan
    np.save(tmp_path / "gap.npy", y)
    gap = "2 of its 12000 samples are not finite .*at sample 100"
    with pytest.raises(jg.ParameterError, match=gap):
        load(tmp_path / "gap.npy", fs=12000.0)
    for kw, msg in (({"fs": "12000"}, "fs .* must be a number"),
                    ({"speed_range": 30}, r"speed_range must be \(low, high\) in Hz"),
                    ({"max_level": -1}, "max_level .* integer >= 1")):  # fmt: skip
        args = {"fs": 12000.0, "shaft_hz": 29.95, **kw}
        if "speed_range" in kw:
            args["shaft_hz"] = None
        with pytest.raises(jg.ParameterError, match=msg):
            jg.diagnose(x, args.pop("fs"), "skf6205", args.pop("shaft_hz"), **args)
    out = tmp_path / "d.json"
    f105 = str(data_dir / "cwru" / "12k_Drive_End_IR007_0_105.mat")
    assert main(["diagnose", f105, "--channel", "FE", "--bearing", "skf6203", "--json", str(out),
                 "--plot", "none"]) == 0  # fmt: skip
    notes = json.loads(out.read_text())["notes"]
    assert any("fault is in the drive-end bearing, the skf6205" in n for n in notes), notes
    capsys.readouterr()


def test_a_stated_speed_that_the_shaft_lines_contradict_is_warned_of(data_dir, tmp_path, capsys):
    """A --shaft-hz of half the speed, or of the speed in rpm / 3600 (rpm and Hz confused),
    is warned of on stderr and in the JSON (helper-38: read silently, the first reading
    outer at 16.6 dB on an inner-race record); the file's own speed is not. A catalogued
    record's RPM variable far from CWRU's tables (29.95: Hz written as rpm, read as 0.5
    Hz; or 1) is no stated speed: noted, and the speed estimated (inner, as the record)."""
    src = data_dir / "cwru" / "12k_Drive_End_IR007_0_105.mat"
    out = tmp_path / "d.json"
    cases = [([str(src), "--shaft-hz", "14.975"], "a multiple or fraction of the true one"),
             ([str(src), "--shaft-hz", "0.49917"], "rpm written where Hz are asked"),
             ([str(src)], None)]  # fmt: skip
    for argv, doubt in cases:
        assert main(["diagnose", *argv, "--json", str(out), "--plot", "none"]) == 0
        err = capsys.readouterr().err
        speed = json.loads(out.read_text())["speed"]
        if doubt:
            assert doubt in err and doubt in speed["doubt"], (argv, err)
        else:
            assert "looks wrong" not in err and "doubt" not in speed, (argv, err)
    m = _vars(src)
    for rpm, hint in ((29.95, " (Hz written as rpm?)"), (1.0, "")):
        m["X105RPM"] = np.array([[rpm]])
        scipy.io.savemat(tmp_path / "105.mat", m)
        rec = load(tmp_path / "105.mat")
        note = "far from the 1797 rpm CWRU's tables give record 105 at 0 hp: no shaft speed stated"
        assert rec.shaft_hz is None and any(n.endswith(note + hint) for n in rec.meta["notes"])
        assert main(["diagnose", str(tmp_path / "105.mat"), "--json", str(out)]) == 0
        assert json.loads(out.read_text())["verdict"] == "inner"
    capsys.readouterr()


def test_a_variable_speed_npz_says_its_speed_is_the_starts(tmp_path):
    """A jaxgear .npz simulated at varying speed: the speed it states is the start's,
    and the loader says so (diagnosed as constant speed it would read none)."""
    meta = {"speed_profile": "ramp:25:32", "fault_frequencies_hz": {"shaft": 25.0}}
    x = np.random.default_rng(1).normal(size=6000)
    np.savez(tmp_path / "ramp.npz", accel=x, fs=12000.0, meta=json.dumps(meta),
             tacho_times=np.arange(10) / 28.0)  # fmt: skip
    rec = load(tmp_path / "ramp.npz")
    assert rec.shaft_hz == 25.0 and rec.meta["speed_varies"]
    assert "--tacho tacho_times" in rec.meta["notes"][0] and "ramp:25:32" in rec.meta["notes"][0]
    meta["speed_profile"] = "constant:25"
    np.savez(tmp_path / "const.npz", accel=x, fs=12000.0, meta=json.dumps(meta))
    assert "notes" not in load(tmp_path / "const.npz").meta


def test_spectra_and_diagnose_name_bad_arguments():
    from jaxgear.diagnostics import diagnose
    from jaxgear.diagnostics._verdict import _geometry

    x = np.random.default_rng(2).normal(size=8192)
    for band in ((5000.0, 3000.0), (5000.0, 9000.0), (-1.0, 100.0)):
        with pytest.raises(jg.ParameterError, match="0 <= low < high <= fs/2 = 6000 Hz"):
            jg.squared_envelope_spectrum(x, 12000.0, band)
        with pytest.raises(jg.ParameterError, match="fs/2"):
            jg.bandpass(x, 12000.0, band)
    for call in (lambda: jg.welch_psd(x, 0.0), lambda: jg.squared_envelope_spectrum(x, -1.0)):
        with pytest.raises(jg.ParameterError, match="sample rate"):
            call()
    with pytest.raises(jg.ParameterError, match=r"shape \(8192, 2\): diagnose one channel"):
        diagnose(np.stack([x, x], 1), 12000.0, jg.bearing("skf6205"), 29.95)
    assert _geometry("skf6205") == jg.bearing("skf6205")
    with pytest.raises(jg.ParameterError, match="catalogue name"):
        diagnose(x, 12000.0, 6205, 29.95)
    with pytest.raises(jg.ParameterError, match="must be a LocalizedFault"):
        jg.with_fault(jg.rig("cwru"), "de", "outer")


@pytest.mark.parametrize(
    "rig, setting, message",
    [
        ("cwru", "blocks.de.load_y=nan", "blocks.de.load_y must be finite"),
        ("cwru", "operating.load_torque=inf", "operating.load_torque must be finite"),
        ("unsw", "operating.load_torque=-200", "driven flank"),
    ],
)
def test_a_parameter_no_check_names_is_still_checked(rig, setting, message, tmp_path, capsys):
    """Every floating-point parameter of a rig must be finite (a NaN static load reached
    the solver and came back as "dt probably too large"; a NaN torque on a rig without
    gears was written to the output as non-standard JSON), and a geared rig's torque
    must be positive (the mesh force acts on one flank only)."""
    out = tmp_path / "x.npz"
    argv = ["simulate", "--rig", rig, "--duration", "0.05", "--fs", "12000", "--plot", "none"]
    assert main([*argv, "--set", setting, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
