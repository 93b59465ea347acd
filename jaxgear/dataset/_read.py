"""Reading a dataset: `open_dataset` (xarray, lazily, via Zarr) and `SampleDataset`
(a PyTorch-style map-style dataset of samples).
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np

from .._errors import ParameterError
from ._deps import require
from ._spec import KIND_NAMES
from ._store import _store_attrs


def open_dataset(path: str | os.PathLike, *, require_complete: bool = True):
    """Open a dataset store as an `xarray.Dataset` (lazy, dask-backed).

    Variables: ``signals`` (sample, channel, time) [m/s^2]; per sample ``label``,
    ``fault_bearing``, ``shaft_hz``, ``load``, ``slip_seed``, ``noise_seed``,
    ``noise_std``, ``ok`` and each swept parameter under its path; per sample and
    bearing ``fault_kind`` (code), ``fault_kind_name``, ``fault_width``, ``fault_depth``,
    ``fault_angle``, ``fault_ball``, ``fault_seed``; ``done`` per chunk. Attributes hold
    the spec, versions, fs and channels.

    Raises:
        ParameterError: not a dataset store, or (``require_complete``) chunks missing.
    """
    xr = require("xarray")

    p = os.fspath(path)
    _store_attrs(p)  # a dataset store, or a clear error
    ds = xr.open_zarr(p)
    done = ds["done"].values
    if require_complete and not done.all():
        raise ParameterError(
            f"{p} is incomplete: {int(done.sum())} of {done.size} chunks done; complete it "
            f"with jaxgear dataset SPEC --out {p} --resume"
        )
    names = np.array(KIND_NAMES)
    ds["fault_kind_name"] = (("sample", "bearing"), names[ds["fault_kind"].values])
    return ds


class SampleDataset:
    """Samples of a store, map-style (``len``, ``[i]``) as `torch.utils.data.DataLoader`
    takes them, and in NumPy batches (`batches`). Picklable (worker processes reopen the
    store).

    Args:
        path: dataset store.
        labels: label variables returned with each signal.
        bearing: bearing whose per-bearing labels (``fault_*``) are returned (default:
            the sensor's).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        labels=("label", "fault_kind", "fault_width", "shaft_hz", "load"),
        bearing: str | None = None,
    ):
        self.path = os.fspath(path)
        attrs = _store_attrs(self.path)
        self.bearing = bearing or attrs["sensor_block"]
        self.labels = tuple(labels)
        self._open()
        if self.bearing not in self._bearings:
            raise ParameterError(
                f"no bearing {self.bearing!r}; bearings: {', '.join(self._bearings)}"
            )
        for name in self.labels:
            if name not in self._group:
                raise ParameterError(f"no label {name!r} in {self.path}")

    def _open(self):
        zarr = require("zarr")

        self._group = zarr.open_group(self.path, mode="r")
        self._bearings = [str(b) for b in self._group["bearing"][...]]
        self._signals = self._group["signals"]
        self._label_data = {}

    def _label(self, name):
        if name not in self._label_data:
            a = np.asarray(self._group[name][...])
            if a.ndim == 2:  # (sample, bearing)
                a = a[:, self._bearings.index(self.bearing)]
            self._label_data[name] = np.array(a.tolist(), dtype=str) if a.dtype.kind in "OT" else a
        return self._label_data[name]

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k in ("path", "bearing", "labels")}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._open()

    def __len__(self) -> int:
        return self._signals.shape[0]

    def __getitem__(self, i: int) -> dict:
        """``{"signal": (channel, time) array, label: value...}`` of sample ``i``."""
        if not -len(self) <= i < len(self):
            raise IndexError(i)
        return {
            "signal": np.asarray(self._signals[i]),
            **{k: self._label(k)[i] for k in self.labels},
        }

    def batches(
        self, batch_size: int = 32, *, shuffle: bool = False, seed: int = 0, drop_last: bool = False
    ) -> Iterator[dict]:
        """Dicts of stacked arrays: ``signal`` (batch, channel, time) and the labels."""
        order = (
            np.random.default_rng(seed).permutation(len(self)) if shuffle else np.arange(len(self))
        )
        for s in range(0, len(self), batch_size):
            idx = order[s : s + batch_size]
            if drop_last and len(idx) < batch_size:
                return
            srt = np.sort(idx)  # zarr reads sorted selections chunk by chunk
            sig = np.asarray(self._signals.oindex[srt])[np.searchsorted(srt, idx)]
            yield {"signal": sig, **{k: self._label(k)[idx] for k in self.labels}}


