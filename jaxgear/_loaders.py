"""Loaders for measured and simulated recordings: CWRU and MFPT ``.mat``, our ``.npz``,
and plain ``.npy``, ``.csv``, ``.wav`` with a given sample rate. No pickle.

Every loader returns a `Recording`; a wrong file, a missing variable or an unknown
format raises `ParameterError` naming what was expected.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import re

import numpy as np

from ._errors import ParameterError

CWRU_RATES = {"97": 48000.0}  # the normal baseline is a 48 kHz record (data README)


@dataclasses.dataclass(frozen=True)
class Recording:
    """A 1-D vibration record.

    Attributes:
        signal: samples (units as recorded: g for CWRU/MFPT, m/s^2 for jaxgear).
        fs: sample rate [Hz].
        shaft_hz: nominal shaft speed from the file [Hz], or None.
        meta: what the file says about itself (channel, record, load...).
    """

    signal: np.ndarray
    fs: float
    shaft_hz: float | None
    meta: dict


def _finite(x: np.ndarray, what: str) -> np.ndarray:
    x = np.asarray(x, dtype=float).ravel()
    if x.size < 16:
        raise ParameterError(f"{what}: expected a signal of at least 16 samples, got {x.size}")
    if not np.all(np.isfinite(x)):
        raise ParameterError(f"{what}: signal has non-finite values")
    return x


def _mat(path: pathlib.Path, channel: str | None, fs: float | None) -> Recording:
    import scipy.io

    try:
        m = scipy.io.loadmat(path)
    except Exception as e:  # scipy raises several types for non-MAT input
        raise ParameterError(f"{path.name}: not a readable MATLAB .mat file ({e})") from None
    if "bearing" in m:  # MFPT: struct bearing with gs, sr, rate, load
        b = m["bearing"][0, 0]
        names = b.dtype.names or ()
        for need in ("gs", "sr"):
            if need not in names:
                raise ParameterError(f"{path.name}: MFPT struct 'bearing' has no field {need!r}")
        rate = float(np.ravel(b["rate"])[0]) if "rate" in names else None
        load = str(np.ravel(b["load"])[0]) if "load" in names else None
        return Recording(
            _finite(b["gs"], path.name),
            float(np.ravel(b["sr"])[0]),
            rate,
            {"format": "mfpt", "file": path.name, "load": load},
        )
    keys = [k for k in m if not k.startswith("__")]
    channel = (channel or "DE").upper()
    hit = [k for k in keys if re.fullmatch(rf"X(\d+)_{channel}_time", k)]
    if not hit:
        chans = sorted({k.split("_")[1] for k in keys if k.endswith("_time")})
        raise ParameterError(
            f"{path.name}: no CWRU channel {channel!r} (expected a variable X<record>_"
            f"{channel}_time; this file has channels {', '.join(chans) or 'none'})"
        )
    record = re.fullmatch(r"X(\d+)_.*", hit[0]).group(1).lstrip("0")
    rpm_key = next((k for k in keys if k.endswith("RPM")), None)
    rpm = float(np.ravel(m[rpm_key])[0]) if rpm_key else None
    rate = fs or CWRU_RATES.get(record) or (48000.0 if "48k" in path.name else 12000.0)
    return Recording(
        _finite(m[hit[0]], path.name),
        rate,
        rpm / 60.0 if rpm else None,
        {"format": "cwru", "file": path.name, "record": record, "channel": channel},
    )


def load(path, *, channel: str | None = None, fs: float | None = None) -> Recording:
    """Load a recording by its extension (.mat, .npz, .npy, .csv, .wav).

    Args:
        channel: CWRU channel DE, FE or BA (default DE); for ``.npz``, an array name
            (default ``accel``).
        fs: sample rate [Hz]; required for .npy and .csv, overrides a CWRU default.
    """
    p = pathlib.Path(path)
    if not p.is_file():
        raise ParameterError(f"no such file: {p}")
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
        rate = fs or (float(z["fs"]) if "fs" in z else None)
        if rate is None:
            raise ParameterError(f"{p.name}: no 'fs' array; give the sample rate with --fs")
        meta = json.loads(str(z["meta"])) if "meta" in z else {}
        shaft = meta.get("fault_frequencies_hz", {}).get("shaft")
        return Recording(_finite(z[name], p.name), rate, shaft, {"format": "npz", **meta})
    if ext in (".npy", ".csv"):
        if fs is None:
            raise ParameterError(f"{p.name}: {ext} files carry no sample rate; give --fs")
        try:
            x = np.load(p, allow_pickle=False) if ext == ".npy" else np.loadtxt(p, delimiter=",")
        except Exception as e:
            raise ParameterError(f"{p.name}: cannot read as {ext} ({e})") from None
        x = np.asarray(x, dtype=float)
        if x.ndim == 2:
            x = x[:, 0] if x.shape[0] >= x.shape[1] else x[0]  # the first channel
        return Recording(_finite(x, p.name), fs, None, {"format": ext[1:], "file": p.name})
    if ext == ".wav":
        import scipy.io.wavfile

        try:
            rate, x = scipy.io.wavfile.read(p)
        except Exception as e:
            raise ParameterError(f"{p.name}: not a readable .wav file ({e})") from None
        x = np.asarray(x, dtype=float)
        x = x[:, 0] if x.ndim == 2 else x
        return Recording(
            _finite(x, p.name), float(fs or rate), None, {"format": "wav", "file": p.name}
        )
    raise ParameterError(
        f"{p.name}: unknown format {ext or '(none)'}; expected .mat, .npz, .npy, .csv or .wav"
    )
