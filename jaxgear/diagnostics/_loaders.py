"""Loaders for measured and simulated recordings: CWRU and MFPT ``.mat``, our ``.npz``,
and plain ``.npy``, ``.csv``, ``.wav`` with a given sample rate. No pickle.

Every loader returns a `Recording`; a wrong file, a missing variable or an unknown
format raises `ParameterError` naming what was expected.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import pathlib
import re
import tempfile
import uuid
import warnings

import numpy as np

from .._errors import ParameterError, one_signal
from .._errors import real_array as _real

CWRU_DEFAULT_FS = 12000.0  # most CWRU records (the drive-end and fan-end 12 kHz sets)
CWRU_CHANNELS = ("DE", "FE", "BA")  # drive end, fan end, base accelerometers
RATE_TOL = 0.005  # relative: a given rate this far from the file's contradicts it
#: relative: a catalogued CWRU record's RPM variable this far from the tables' speed at its
#: load is no speed (the shared records' lie within 0.3 %; the motor's 0-3 hp span 4 %)
RPM_TOL = 0.05


#: Standard gravity [m/s^2]: one g, the unit of the CWRU and MFPT records.
STANDARD_GRAVITY = 9.80665
#: Acceleration units a `Recording` may carry, with their factor to m/s^2.
UNITS_TO_SI = {"m/s^2": 1.0, "g": STANDARD_GRAVITY}


@dataclasses.dataclass(frozen=True)
class Recording:
    """A 1-D vibration record.

    Attributes:
        signal: samples in ``unit``, as recorded.
        fs: sample rate [Hz].
        shaft_hz: nominal shaft speed from the file [Hz], or None.
        meta: what the file says about itself (channel, record, load...);
            ``meta["unit_assumed"]`` is True where the file states no unit (.npy, .csv,
            .wav: m/s^2 unless ``load(..., unit=)`` says otherwise).
        unit: the unit of ``signal``: ``"g"`` (CWRU, MFPT) or ``"m/s^2"`` (jaxgear
            .npz); `accel` converts to SI.
    """

    signal: np.ndarray
    fs: float
    shaft_hz: float | None
    meta: dict
    unit: str = "m/s^2"

    def __post_init__(self):
        if self.unit not in UNITS_TO_SI:
            raise ParameterError(
                f"unknown recording unit {self.unit!r}; expected one of {', '.join(UNITS_TO_SI)}"
            )

    @property
    def accel(self) -> np.ndarray:
        """The signal in m/s^2 (SI), whatever the file's unit."""
        return self.signal * UNITS_TO_SI[self.unit]


def _finite(x: np.ndarray, what: str, hint: str = "") -> np.ndarray:
    x = one_signal(x, what, hint)
    if x.size < 16:
        raise ParameterError(f"{what}: expected a signal of at least 16 samples, got {x.size}")
    bad = ~np.isfinite(x)
    if bad.any():
        first = int(np.argmax(bad))
        raise ParameterError(
            f"{what}: {int(bad.sum())} of its {x.size} samples are not finite (NaN or inf; "
            f"the first at sample {first}): a gap in the recording? Cut the record to a "
            "stretch without them (jaxgear does not interpolate)"
        )
    return x


def _read_table(path: pathlib.Path) -> tuple[np.ndarray, str]:
    """A text table of numbers: comma-, semicolon-, tab- or space-separated, with at most
    one header line (column names) skipped. Returns the array and a note ("" if none)."""
    with open(path, encoding="utf-8", errors="replace") as fh:
        head = [fh.readline() for _ in range(3)]
    sample = next((line for line in head[1:] if line.strip()), head[0])
    delimiter = next((d for d in (";", "\t", ",") if d in sample), None)  # None: spaces

    def parse(skip):
        return np.loadtxt(path, delimiter=delimiter, skiprows=skip, ndmin=1)

    try:
        return parse(0), ""
    except ValueError:
        if not head[0].strip():
            raise
        x = parse(1)  # a header line of column names, as pandas' to_csv writes
        return x, f"skipped its first line, a header ({head[0].strip()[:40]!r})"


def _catalogued(name: str, keys: list[str], notes: list[str]):
    """The `CWRURecord` a CWRU file is, by its name's number or else by its variables'
    (None if neither is in the catalogue), and how: ``"name"``, ``"variables"``, or
    ``"contradicted"`` for a name that contradicts the catalogue (noted; the catalogue
    is not used)."""
    from ._cwru import cwru_record

    try:
        info = cwru_record(name)
    except ParameterError as e:
        notes.append(f"not looked up in the CWRU catalogue: {e}")
        return None, "contradicted"
    if info is not None:
        return info, "name"
    # e.g. ``B007_0.mat``: the variables' record number
    return next((r for r in map(cwru_record, keys) if r is not None), None), "variables"


def _reconcile(info, var: str, number: str | None, notes: list[str]):
    """The catalogue entry of the variable read, ``var``, against the file name's entry
    ``info`` and number: CWRU's files hold their own record's variables (or, for a few,
    `CWRU_ALIASES`' numbers), so a disagreement means a renamed file, noted, and the
    variable's record is the one catalogued."""
    from ._cwru import cwru_record

    record = re.fullmatch(r"X(\d+)_.*", var).group(1).lstrip("0")
    mine = cwru_record(var)
    if number is None:  # no number in the name: the variable's record
        return mine if mine is not None else info
    if number == record:
        return info if info is not None else mine
    if mine is not None and str(mine.record) == number:  # 3001.mat holds X056_DE_time
        notes.append(
            f"read variable {var}: CWRU record {number} stores its signal under the number "
            f"{record} (the catalogue's aliases)"
        )
        return mine
    if mine is not None and info is not None:
        notes.append(
            f"the file name names CWRU record {info.record} ({info.label}), but the file holds "
            f"{var}, record {mine.record}'s ({mine.label}): read as record {mine.record}"
        )
        return mine
    known = "" if mine is None else f"; catalogued as CWRU record {mine.record}, by its variable"
    notes.append(
        f"read variable {var}: its record number {record} is not the file name's {number}"
        f"{known}"
    )
    return mine if mine is not None else info


def _number(value) -> float | None:
    """The number a .mat scalar holds (its first element; a numeric string such as
    '1797' too), or None where it holds none: empty, text, a struct, complex."""
    try:
        a = np.ravel(np.asarray(value))
        if a.size == 0 or np.iscomplexobj(a):
            return None
        return float(a[0])
    except (TypeError, ValueError):
        return None


def _shown(value) -> str:
    """A short description of a .mat value for a message."""
    a = np.asarray(value)
    if a.size == 0:
        return "empty"
    if a.dtype.kind in "US":
        return repr(str(np.ravel(a)[0]))[:40]
    return f"a {'struct' if a.dtype.kind == 'V' else a.dtype.name} array"


def _mat(path: pathlib.Path, channel: str | None, fs: float | None) -> Recording:
    import scipy.io

    try:
        m = scipy.io.loadmat(path)
    except Exception as e:  # scipy raises several types for non-MAT input
        raise ParameterError(f"{path.name}: not a readable MATLAB .mat file ({e})") from None
    if "bearing" in m:  # MFPT: struct bearing with gs, sr, rate, load
        if channel is not None:
            raise ParameterError(f"{path.name}: an MFPT file has one channel: drop --channel")
        b = m["bearing"][0, 0]
        names = b.dtype.names or ()
        for need in ("gs", "sr"):
            if need not in names:
                raise ParameterError(f"{path.name}: MFPT struct 'bearing' has no field {need!r}")
        sr = _number(b["sr"])
        if sr is None or not (math.isfinite(sr) and sr > 0):
            if not fs:
                raise ParameterError(
                    f"{path.name}: MFPT field bearing.sr (the sample rate) holds no positive "
                    f"number ({_shown(b['sr'])}): give the rate (--fs)"
                )
            sr = None
        notes = []
        rate = _number(b["rate"]) if "rate" in names else None
        if "rate" in names and (rate is None or not (math.isfinite(rate) and rate > 0)):
            notes.append(f"its field bearing.rate holds no speed ({_shown(b['rate'])}): "
                         "no shaft speed stated")  # fmt: skip
            rate = None
        load = str(np.ravel(b["load"])[0]) if "load" in names and np.size(b["load"]) else None
        meta = {"format": "mfpt", "file": path.name, "load": load, "stated_fs": sr,
                "fs_source": "field bearing.sr" if sr else "given"}  # fmt: skip
        if notes:
            meta["notes"] = notes
        return Recording(
            unit="g",
            signal=_finite(b["gs"], path.name),
            fs=float(fs or sr),
            shaft_hz=rate,
            meta=meta,
        )
    keys = [k for k in m if not k.startswith("__")]
    notes = []
    info, how = _catalogued(path.name, keys, notes)
    if channel is None:  # the faulted bearing's accelerometer: FE for a fan-end record
        fan_end = "_Fan_End_" in path.name or (info is not None and info.end == "FE")
        channel = "FE" if fan_end else "DE"
        if channel == "FE":
            notes.append("a fan-end record: read its FE channel (--channel DE for the other)")
    channel = channel.upper()
    chans = sorted({k.split("_")[1] for k in keys if re.fullmatch(r"X\d+_[A-Z]+_time", k)})
    if channel not in CWRU_CHANNELS:
        raise ParameterError(
            f"{path.name}: unknown CWRU channel {channel!r}: expected one of "
            f"{', '.join(CWRU_CHANNELS)} (this file has {', '.join(chans) or 'none'})"
        )
    hit = [k for k in keys if re.fullmatch(rf"X(\d+)_{channel}_time", k)]
    if not hit:
        held = ", ".join(chans) if chans else ", ".join(sorted(keys)) or "none"
        held = f"channels {held}" if chans else f"variables {held}"
        raise ParameterError(
            f"{path.name}: no CWRU channel {channel!r} (expected a variable X<record>_"
            f"{channel}_time; this file has {held})"
        )
    # the archive's names end in _<load>_<record>; CWRU's own downloads are <record>.mat
    named = re.search(r"(?:^|_[0-3]_)(\d+)\.mat$", path.name)
    number = named.group(1).lstrip("0") if named else None

    def record_of(key):
        return re.fullmatch(r"X(\d+)_.*", key).group(1).lstrip("0")

    # several records' variables in one file: the one the file name names, if any
    var = next((k for k in hit if record_of(k) == number), hit[0])
    record = record_of(var)
    if len(hit) > 1:
        notes.append(f"the file holds {', '.join(hit)}: read {var}")
    own_rpm = f"X{var[1:].split('_')[0]}RPM"
    rpm_key = own_rpm if own_rpm in keys else None
    if rpm_key is None:
        rpm_key = next((k for k in keys if k.endswith("RPM")), None)
        if rpm_key is not None:
            notes.append(f"the speed is {rpm_key}, the only RPM variable (not {var}'s record's)")
    rpm = _number(m[rpm_key]) if rpm_key else None
    if how != "contradicted":
        info = _reconcile(info if how == "name" else None, var, number, notes)
    if rpm_key is None:
        notes.append("the file has no RPM variable: no shaft speed stated")
    elif rpm is None:
        notes.append(f"its RPM variable {rpm_key} holds no number ({_shown(m[rpm_key])}): "
                     "no shaft speed stated")  # fmt: skip
    elif not rpm > 0:
        notes.append(f"its RPM variable {rpm_key} is {rpm:g}: no shaft speed stated")
    elif info is not None and abs(rpm / info.nominal_rpm - 1) > RPM_TOL:
        notes.append(
            f"its RPM variable {rpm_key} is {rpm:g}, far from the {info.nominal_rpm:g} rpm "
            f"CWRU's tables give record {info.record} at {info.load_hp} hp: no shaft speed "
            "stated" + (" (Hz written as rpm?)" if abs(60 * rpm / info.nominal_rpm - 1) <= RPM_TOL
                        else "")
        )  # fmt: skip
        rpm = None
    # the CWRU archive's 12k_/48k_ names state the rate; the normal baseline is 48 kHz
    tag = re.match(r"(12|48)k_", path.name)
    meta = {"format": "cwru", "file": path.name, "channel": channel, "variable": var}
    meta["record"] = str(info.record) if info else (number if number is not None else record)
    # the faulted bearing's end, by name or by the record the file holds: the CLI's
    # diagnose and fit read it for the bearing and for the fault's block
    meta["fan_end"] = "_Fan_End_" in path.name or (info is not None and info.end == "FE")
    if info is not None:
        meta["cwru"] = dataclasses.asdict(info)
        if info.bearing is None:
            notes.append(
                f"CWRU record {info.record}'s {info.size_in:.3f} in fault was seeded in an NTN "
                "bearing 'equivalent' to the SKF 6205, of a geometry CWRU does not give: its "
                "defect frequencies are not known"
            )
    if tag:
        meta.update(stated_fs=float(tag.group(1)) * 1000.0, fs_source="name")
    elif info is not None:
        source = f"CWRU record {info.record} ({info.label}, the Bearing Data Center's tables)"
        meta.update(expected_fs=info.fs, fs_source=source)
    elif path.name.startswith("normal_"):
        meta.update(expected_fs=48000.0, fs_source="a normal-baseline name (48 kHz)")
    rate = fs or meta.get("stated_fs") or meta.get("expected_fs")
    x = _finite(m[var], path.name)
    if rate is None and rpm and rpm > 0:
        from ._speed import RATE_COMB_DB, shaft_comb_db

        level = shaft_comb_db(x, 48000.0, rpm / 60.0)
        if level is not None and level >= RATE_COMB_DB:
            rate = 48000.0
            meta.update(expected_fs=rate, fs_source="the shaft lines at the file's RPM")
            notes.append(
                f"the name states no sample rate: read at 48000 Hz, where the file's shaft "
                f"speed ({rpm:g} rpm) puts its harmonics {level:.1f} dB above the spectrum "
                f"(>= {RATE_COMB_DB:g} dB; at 12 kHz those frequencies are no harmonics): give "
                "--fs to override"
            )
    if rate is None:
        rate, meta["fs_assumed"] = CWRU_DEFAULT_FS, True
        notes.append(
            f"the name states no sample rate: {CWRU_DEFAULT_FS:g} Hz assumed (the shaft lines "
            "do not say 48 kHz): give --fs 48000 for one of CWRU's 48 kHz records"
        )
    if notes:
        meta["notes"] = notes
    shaft = rpm / 60.0 if rpm and rpm > 0 else None
    return Recording(x, rate, shaft, meta, unit="g")


def load(
    path, *, channel: str | None = None, fs: float | None = None, unit: str | None = None
) -> Recording:
    """Load a recording by its extension (.mat, .npz, .npy, .csv, .wav).

    Args:
        channel: CWRU channel DE, FE or BA (default DE; FE for a fan-end record, the
            faulted bearing's: a ``*_Fan_End_*`` name or a fan-end record number of
            `jaxgear.cwru_record`'s catalogue, whose entry is ``meta["cwru"]``); for
            ``.npz``, an array name (default ``accel``).
        fs: sample rate [Hz]; required for .npy and .csv, overrides a CWRU default.
        unit: the signal's unit (``"g"`` or ``"m/s^2"``) for files that state none
            (.npy, .csv, .wav; default m/s^2, noted in ``meta["unit_assumed"]``); a
            unit that contradicts the file's (CWRU/MFPT: g; jaxgear .npz: m/s^2) is an
            error.
    """
    p = pathlib.Path(path)
    if p.is_dir():
        raise ParameterError(f"{p} is a directory: give one recording file")
    if not p.is_file():
        raise ParameterError(f"no such file: {p}")
    if fs is not None:
        fs = check_number(fs, "fs")
    if unit is not None and unit not in UNITS_TO_SI:
        raise ParameterError(f"unit must be one of {', '.join(UNITS_TO_SI)}, got {unit!r}")
    rec = _load(p, channel, fs)
    if rec.meta.get("unit_assumed") and unit is not None:
        meta = {**rec.meta, "unit_assumed": False}
        rec = dataclasses.replace(rec, unit=unit, meta=meta)
    elif unit is not None and unit != rec.unit:
        raise ParameterError(f"{p.name} is in {rec.unit}, not {unit}: drop the unit")
    stated = rec.meta.get("stated_fs")
    if fs is not None and stated and abs(fs / stated - 1.0) > RATE_TOL:
        hint = ""
        if rec.meta.get("fs_source") == "name":  # a name is no measurement: the data decide
            agree = _shaft_lines_agree(rec, fs, stated)
            if agree:
                note = (f"its name states {stated:g} Hz, but its shaft lines at its RPM agree "
                        f"with the given {fs:g} Hz ({agree}): read at {fs:g} Hz (a file "
                        "resampled but not renamed?)")  # fmt: skip
                notes = [*rec.meta.get("notes", []), note]
                return dataclasses.replace(rec, meta={**rec.meta, "fs_source": "given (--fs)",
                                                      "notes": notes})  # fmt: skip
            hint = ", or rename a file resampled since it was named"
        raise ParameterError(
            f"--fs {fs:g} contradicts {p.name}: its {rec.meta['fs_source']} says "
            f"{stated:g} Hz: drop --fs (the file's rate is used){hint}"
        )
    return rec


def _shaft_lines_agree(rec: Recording, fs: float, stated: float) -> str:
    """Whether the record's shaft harmonics, at its stated RPM, say ``fs`` and not the
    ``stated`` rate: at least `RATE_COMB_DB` above the spectrum read at ``fs``, and below
    that read at ``stated`` (or not measurable there: under 1 s). The levels as a phrase,
    or "" (no RPM, or they do not). Not symmetric: a 48 kHz record read at 12 kHz shows
    its 4th, 8th, ... harmonics as a shaft comb, so only a name the data contradict
    yields to ``fs``."""
    from ._speed import RATE_COMB_DB, shaft_comb_db

    if not rec.shaft_hz:
        return ""
    given = shaft_comb_db(rec.signal, fs, rec.shaft_hz)
    if given is None or given < RATE_COMB_DB:
        return ""
    named = shaft_comb_db(rec.signal, stated, rec.shaft_hz)
    if named is not None and named >= RATE_COMB_DB:
        return ""
    at_named = "" if named is None else f", {named:.1f} dB at {stated:g} Hz"
    return f"{given:.1f} dB above the spectrum at {fs:g} Hz{at_named}"


def _first_signal_column(x: np.ndarray, fs: float, name: str) -> tuple[np.ndarray, str]:
    """The first column of a table (samples along axis 0), or the second where the first
    is a sample index (0, 1, 2, ...) or a time axis (a straight line, within 1 % of a
    step: time columns are often written to 6 digits or in float32), whose step must
    agree with ``fs``."""
    col = x[:, 0]
    if x.shape[1] < 2 or col.size < 3 or not np.all(np.diff(col) > 0):
        return col, ""
    k = np.arange(col.size)
    step = (col[-1] - col[0]) / (col.size - 1)
    if np.max(np.abs(col - (col[0] + k * step))) > 0.01 * step:
        return col, ""  # not equally spaced: a signal that happens to rise
    if np.array_equal(col, col[0] + k):
        return x[:, 1], "the first column is a sample index: read the second"
    rate = 1.0 / float(step)
    if abs(rate / fs - 1.0) > RATE_TOL:
        raise ParameterError(
            f"{name}: its first column is a time axis at {rate:g} Hz, but --fs is {fs:g} Hz"
        )
    return x[:, 1], f"the first column is a time axis ({rate:g} Hz): read the second"


def _load(p: pathlib.Path, channel: str | None, fs: float | None) -> Recording:
    ext = p.suffix.lower()
    if ext == ".mat":
        return _mat(p, channel, fs)
    if ext == ".npz":
        try:
            z = np.load(p, allow_pickle=False)
        except Exception as e:
            raise ParameterError(f"{p.name}: not a readable .npz file ({e})") from None
        name = channel or "accel"
        if name not in z:
            raise ParameterError(f"{p.name}: no array {name!r} (arrays: {', '.join(z.files)})")
        stated = float(np.ravel(z["fs"])[0]) if "fs" in z else None
        rate = fs or stated
        if rate is None:
            raise ParameterError(f"{p.name}: no 'fs' array; give the sample rate with --fs")
        try:
            meta = json.loads(str(z["meta"])) if "meta" in z else {}
        except (ValueError, TypeError):
            raise ParameterError(f"{p.name}: its 'meta' array is not JSON") from None
        meta = meta if isinstance(meta, dict) else {}
        shaft = meta.get("fault_frequencies_hz", {}).get("shaft")
        meta = {"format": "npz", **meta, "stated_fs": stated, "fs_source": "array 'fs'"}
        profile = str(meta.get("speed_profile", ""))
        if profile and not profile.startswith("constant") and shaft is not None:
            tacho = "tacho_times" if "tacho_times" in z else "a tacho array"
            meta["notes"] = [*meta.get("notes", []), (
                f"the speed varies in this file ({profile}): its shaft speed, {shaft:g} Hz, "
                f"is the start's; for a diagnosis at varying speed use --tacho {tacho}"
            )]  # fmt: skip
            meta["speed_varies"] = True
        hint = ": save each channel as its own array and pick it with --channel NAME"
        return Recording(_finite(z[name], f"{p.name}: array {name!r}", hint), rate, shaft, meta)
    if ext in (".npy", ".csv"):
        if fs is None:
            raise ParameterError(
                f"{p.name}: {ext} files carry no sample rate; give it (fs=, --fs on the "
                "command line)"
            )
        try:
            with warnings.catch_warnings():  # an empty file: the size check below says so
                warnings.simplefilter("ignore", UserWarning)
                header = ""
                if ext == ".npy":
                    x = np.load(p, allow_pickle=False)
                else:
                    x, header = _read_table(p)
        except Exception as e:
            why = ("; a .csv is a table of numbers, comma-, semicolon-, tab- or space-"
                   "separated, with at most one header line") if ext == ".csv" else ""  # fmt: skip
            raise ParameterError(f"{p.name}: cannot read as {ext} ({e}){why}") from None
        x = _real(x, p.name)
        meta = {"format": ext[1:], "file": p.name, "unit_assumed": True}
        notes = [header] if header else []
        if x.ndim == 2:
            x = x if x.shape[0] >= x.shape[1] else x.T  # samples along the first axis
            cols = x.shape[1]
            x, note = _first_signal_column(x, fs, p.name)
            if not note and cols > 1:  # say what was left unread
                note = f"the table has {cols} columns: read the first"
            if note:
                notes.append(note)
        if notes:
            meta["notes"] = notes
        return Recording(_finite(x, p.name), fs, None, meta)
    if ext == ".wav":
        import scipy.io.wavfile

        try:
            rate, x = scipy.io.wavfile.read(p)
        except Exception as e:
            raise ParameterError(f"{p.name}: not a readable .wav file ({e})") from None
        x = _real(x, p.name)
        meta = {"format": "wav", "file": p.name, "stated_fs": float(rate), "fs_source": "header"}
        meta["unit_assumed"] = True
        if x.ndim == 2:
            if x.shape[1] > 1:  # say what was left unread
                meta["notes"] = [f"the file has {x.shape[1]} channels: read the first"]
            x = x[:, 0]
        return Recording(_finite(x, p.name), float(fs or rate), None, meta)
    raise ParameterError(
        f"{p.name}: unknown format {ext or '(none)'}; expected .mat, .npz, .npy, .csv or .wav"
    )


# ------------------------------------------------------- command-line inputs and outputs


def check_number(
    value, name: str, *, low: float = 0.0, strict: bool = True, integer: bool = False, high=None
):
    """``value`` as a float (or int): finite, above ``low`` (or equal, if not ``strict``)
    and at most ``high``; otherwise `ParameterError` naming ``name``."""
    if value is None:
        return None
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    ok = ok and math.isfinite(float(value))
    if integer:
        ok = ok and float(value) == int(value)
    if not ok:
        kind = "an integer" if integer else "a finite number"
        raise ParameterError(f"{name} must be {kind}, got {value!r}")
    if (strict and not value > low) or (not strict and not value >= low):
        raise ParameterError(f"{name} must be {'>' if strict else '>='} {low:g}, got {value!r}")
    if high is not None and value > high:
        raise ParameterError(f"{name} must be <= {high:g}, got {value!r}")
    return int(value) if integer else float(value)


def check_output(
    path, what: str, *, suffixes: tuple[str, ...] = (), figure: bool = False, inputs=()
) -> str:
    """Check, before any work, that ``path`` can be written: not a directory, not one of
    the command's ``inputs``, its parent directory exists and takes a new file, and its
    extension is one of ``suffixes`` (or, with ``figure``, a format matplotlib writes).
    Returns the path as a string."""
    p = os.fspath(path)
    if not p:
        raise ParameterError(f"{what}: empty path")
    for q in inputs:
        if os.path.abspath(p) == os.path.abspath(os.fspath(q)) or (
            os.path.exists(p) and os.path.exists(q) and os.path.samefile(p, q)
        ):
            raise ParameterError(f"{what} {p} is the input file: it would be overwritten")
    if suffixes and not p.lower().endswith(suffixes):
        raise ParameterError(f"{what} must end in {' or '.join(suffixes)}, got {p!r}")
    if figure:
        from ._plot import figure_formats

        ext = os.path.splitext(p)[1].lower().lstrip(".")
        formats = figure_formats()
        if ext not in formats:
            raise ParameterError(
                f"{what} {p}: unsupported figure format {ext or '(none)'!r}; "
                f"use one of {', '.join(sorted(formats))}"
            )
    if os.path.isdir(p):
        raise ParameterError(f"{what} {p} is a directory")
    parent = os.path.dirname(os.path.abspath(p))
    if not os.path.isdir(parent):
        raise ParameterError(f"{what} {p}: directory {parent} does not exist")
    try:  # the only reliable test (root ignores permissions; read-only mounts do not)
        fd, probe = tempfile.mkstemp(dir=parent, prefix=".jaxgear-probe-")
        os.close(fd)
        os.remove(probe)
    except OSError as e:
        raise ParameterError(f"{what} {p}: cannot write in {parent} ({e.strerror})") from None
    return p


class AtomicOutputs:
    """Outputs written under temporary names beside their final ones, and renamed into
    place only when the whole command succeeded: a failed command leaves no partial
    file (nor a changed old one).

    >>> with AtomicOutputs() as out:
    ...     tmp = out.temp("result.json")   # write to tmp; renamed on a clean exit
    """

    def __init__(self):
        self._pending: list[tuple[str, str]] = []

    def temp(self, final) -> str:
        final = os.fspath(final)
        head, tail = os.path.split(os.path.abspath(final))
        tmp = os.path.join(head, f".{tail}.{os.getpid()}.{uuid.uuid4().hex[:8]}.partial")
        self._pending.append((tmp, final))
        return tmp

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if kind is None:
            try:
                for tmp, final in self._pending:
                    with open(tmp, "rb") as fh:  # on disk before the rename
                        os.fsync(fh.fileno())
                    os.replace(tmp, final)
            except OSError as e:
                self._cleanup()
                raise ParameterError(f"cannot write {final}: {e.strerror}") from None
        else:
            self._cleanup()
        return False

    def _cleanup(self):
        for tmp, _ in self._pending:
            with contextlib.suppress(OSError):
                os.remove(tmp)
