"""The Zarr store: creating it, writing a chunk (fsync, checksum, ``done`` flag),
re-reading and verifying chunks.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import shutil
import warnings

import jax
import numpy as np

from .._errors import ParameterError
from .._model.rig import sensor_block
from .._params import UNITS, get_path
from .._physics.faults import KINDS
from .._xla import result_settings
from ._deps import require
from ._program import _Program, _program
from ._spec import _LABEL_CHUNK, FORMAT, KIND_NAMES, DatasetSpec, _parse_cached, _version


def _store_attrs(path: str) -> dict:
    zarr = require("zarr")

    try:
        g = zarr.open_group(path, mode="r")
    except (FileNotFoundError, zarr.errors.GroupNotFoundError):
        raise ParameterError(f"{path} is not a Zarr store") from None
    attrs = dict(g.attrs)
    if attrs.get("format") != FORMAT:
        raise ParameterError(f"{path} is not a jaxgear dataset store (no format {FORMAT!r})")
    return attrs


def _create_store(path: str, spec: DatasetSpec, chunk: int) -> None:
    """Write the store's metadata, coordinates and labels under a temporary name, then
    rename it into place: a store either exists whole or not at all."""
    zarr = require("zarr")

    lay, n = spec.layout, spec.n_samples
    tmp = f"{path}.creating"
    if os.path.exists(tmp):  # a creation killed earlier
        shutil.rmtree(tmp)
    blocks = list(lay.base.blocks)
    n_chunks = -(-n // chunk)
    attrs = {
        "format": FORMAT,
        "spec": spec.text,
        "spec_canonical": spec.canonical,
        "jaxgear_version": _version(),
        "jax_version": jax.__version__,
        "xla_settings": result_settings(),
        "rig": spec.rig,
        "sensor": lay.base.sensor,
        "sensor_block": sensor_block(lay.base),
        "fs": spec.fs,
        "duration": spec.duration,
        "dt": lay.dt,
        "settle": lay.plan.n_settle * lay.dt,
        "channels": list(spec.channels),
        "n_samples": n,
        "chunk": chunk,
        "n_chunks": n_chunks,
        "seed": spec.seed,
        "fault_kinds": dict(KINDS),
        "load_path": lay.load_path,
        "units": "SI: signals m/s^2, widths/depths m, angles rad, speed Hz, load N or N m",
        "reproduce": "jaxgear.generate_sample(STORE, i) regenerates sample i bit for bit",
    }
    g = zarr.open_group(tmp, mode="w-", zarr_format=3, attributes=attrs)

    def put(name, data, dims, chunks=None, **meta):
        data = np.asarray(data)
        a = g.create_array(
            name,
            shape=data.shape,
            chunks=chunks or tuple(min(s, _LABEL_CHUNK) for s in data.shape),
            dtype=str if data.dtype.kind == "U" else data.dtype,  # vlen UTF-8 strings
            dimension_names=dims,
            attributes=meta,
        )
        a[...] = data

    def empty(name, shape, dims, chunks, dtype, fill, **meta):
        g.create_array(
            name,
            shape=shape,
            chunks=chunks,
            dtype=dtype,
            fill_value=fill,
            dimension_names=dims,
            attributes=meta,
        )

    n_out, n_ch, n_b = lay.plan.n_out, len(spec.channels), len(blocks)
    put("sample", np.arange(n), ("sample",), long_name="sample index")
    put("time", np.arange(n_out) / spec.fs, ("time",), units="s", long_name="time after settling")
    put("channel", np.array(spec.channels), ("channel",), long_name="DOF of each signal")
    put("bearing", np.array(blocks), ("bearing",), long_name="bearing block")
    put("chunk", np.arange(n_chunks), ("chunk",), long_name="generation chunk")
    empty(
        "signals",
        (n, n_ch, n_out),
        ("sample", "channel", "time"),
        (chunk, n_ch, n_out),
        spec.dtype,
        np.nan,
        units="m/s^2",
        long_name="acceleration",
    )
    empty("ok", (n,), ("sample",), (chunk,), bool, False, long_name="solve succeeded")
    empty(
        "fault_angle",
        (n, n_b),
        ("sample", "bearing"),
        (chunk, n_b),
        np.float64,
        np.nan,
        units="rad",
        long_name="fault angle (outer race: centre of the load zone if unset)",
    )
    empty(
        "devices",
        (n_chunks,),
        ("chunk",),
        (1,),
        np.int16,
        0,
        long_name="devices the chunk was sharded over (0: not made yet)",
    )
    empty(
        "checksum",
        (n_chunks, 4),
        ("chunk", "digest"),
        (1, 4),
        np.uint64,
        0,
        long_name="SHA-256 of the chunk's signals, ok, fault_angle, devices (before done)",
    )
    empty(
        "done",
        (n_chunks,),
        ("chunk",),
        (1,),
        bool,
        False,
        long_name="chunk written (set after its data)",
    )
    # labels, known before anything is simulated
    kind = np.zeros((n, n_b), dtype=np.int8)
    width, depth = np.zeros((n, n_b)), np.zeros((n, n_b))
    ball, fseed = np.zeros((n, n_b), dtype=np.int64), np.full((n, n_b), -1, dtype=np.int64)
    for j, b in enumerate(blocks):
        if b in lay.faults:
            f = lay.faults[b]
            kind[:, j], width[:, j], depth[:, j] = f["kind"], f["width"], f["depth"]
            ball[:, j], fseed[:, j] = f["ball"], f["seed"]
        else:  # the rig's own fault (healthy unless [set] gave one)
            f = lay.base.blocks[b].fault
            kind[:, j], width[:, j] = int(f.kind[0]), float(f.width[0])
            depth[:, j], ball[:, j] = float(f.depth[0]), int(f.ball[0])
    faulted = [
        "+".join(f"{KIND_NAMES[kind[i, j]]}@{b}" for j, b in enumerate(blocks) if kind[i, j])
        for i in range(n)
    ]
    codes = ", ".join(f"{v} {k}" for k, v in KINDS.items())
    put(
        "label",
        np.array([s or "none" for s in faulted]),
        ("sample",),
        long_name="KIND@BEARING of each faulted bearing, joined by +; none if healthy",
    )
    put(
        "fault_bearing",
        np.array(
            ["+".join(s.split("@")[1] for s in x.split("+")) if x else "none" for x in faulted]
        ),
        ("sample",),
        long_name="faulted bearing(s)",
    )
    put("fault_kind", kind, ("sample", "bearing"), long_name=f"fault kind code: {codes}")
    put("fault_width", width, ("sample", "bearing"), units="m", long_name="slot width 2x")
    put("fault_depth", depth, ("sample", "bearing"), units="m", long_name="slot depth")
    put("fault_ball", ball, ("sample", "bearing"), long_name="spalled ball index")
    put(
        "fault_seed",
        fseed,
        ("sample", "bearing"),
        long_name="roughness seed of an extended fault (-1: bearing not swept)",
    )
    base_speed = float(lay.base.operating.shaft_hz)
    put(
        "shaft_hz",
        lay.cols.get("operating.shaft_hz", np.full(n, base_speed)),
        ("sample",),
        units="Hz",
        long_name="shaft speed",
    )
    load = lay.cols.get(lay.load_path, np.full(n, float(get_path(lay.base, lay.load_path))))
    put(
        "load",
        load,
        ("sample",),
        units="N m" if lay.base.meshes else "N",
        long_name=f"load ({lay.load_path})",
    )
    put("slip_seed", lay.cols["slip_seed"], ("sample",), long_name="seed of the ball slip")
    put("noise_seed", lay.cols["noise_seed"], ("sample",), long_name="seed of the noise")
    put("noise_std", lay.cols["noise_std"], ("sample",), units="m/s^2", long_name="noise std")
    if "grid_index" in lay.cols:
        put("grid_index", lay.cols["grid_index"], ("sample",), long_name="grid point")
    labelled = ("kind", "width", "depth", "angle", "ball", "seed")  # fault_* above
    for name, axis in spec.axes.items():  # every other swept value, under its own name
        if axis.target == "fault" and name.rsplit(".", 1)[-1] in labelled:
            continue
        if name in lay.cols and name not in g:
            unit = UNITS.get(name.rsplit(".", 1)[-1], "-")
            put(name, lay.cols[name], ("sample",), units=unit, long_name=f"swept {name}")
    with warnings.catch_warnings():
        # zarr: consolidated metadata is not (yet) in the Zarr v3 spec; readers that
        # do not know it read the per-array metadata, which is all there too
        warnings.filterwarnings("ignore", message="Consolidated metadata", category=UserWarning)
        zarr.consolidate_metadata(tmp)
    os.rename(tmp, path)


def _done(g) -> np.ndarray:
    """The ``done`` flags; an unreadable flag (it cannot be, as zarr writes atomically,
    but a store copied by another tool might hold one) counts as not done."""
    a = g["done"]
    try:
        return np.asarray(a[...], dtype=bool)
    except Exception:  # any decoding error: recompute that chunk
        out = np.zeros(a.shape, dtype=bool)
        for c in range(a.shape[0]):
            try:
                out[c] = bool(a[c])
            except Exception:
                out[c] = False
        return out


def _remove_partials(path: str) -> None:
    """Delete temporary files of chunk writes a killed run left behind."""
    for root, _, files in os.walk(path):
        for f in files:
            if f.endswith(".partial"):
                os.remove(os.path.join(root, f))


#: the arrays a chunk writes, as (name, dims after the sample/chunk axis)
_CHUNK_ARRAYS = (("signals", 2), ("ok", 0), ("fault_angle", 1))


def _digest(signals, ok, angles, devices) -> np.ndarray:
    """SHA-256 of a chunk's data in its stored dtypes, as 4 uint64."""
    h = hashlib.sha256()
    for a in (signals, ok, angles, devices):
        h.update(np.ascontiguousarray(a).tobytes())
    return np.frombuffer(h.digest(), dtype=np.uint64).copy()


def _read_chunk(g, c: int, chunk: int):
    """A chunk's data as stored (raises on any decoding error)."""
    start = c * chunk
    stop = min(start + chunk, g["signals"].shape[0])
    return (
        np.asarray(g["signals"][start:stop]),
        np.asarray(g["ok"][start:stop], dtype=bool),
        np.asarray(g["fault_angle"][start:stop], dtype=np.float64),
        np.asarray(g["devices"][c : c + 1], dtype=np.int16),
    )


def _fsync_chunk_files(root: str, c: int, names) -> None:
    """fsync chunk ``c``'s files of arrays ``names`` (zarr v3 default keys
    NAME/c/C/0/...) and their directories: on disk before the done flag."""
    dirs = set()
    for name, extra in names:
        f = os.path.join(root, name, "c", str(c), *(["0"] * extra))
        if os.path.isfile(f):  # a chunk equal to the fill value is not written
            fd = os.open(f, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
            dirs.add(os.path.dirname(f))
    for d in dirs:
        with contextlib.suppress(OSError):  # not every filesystem fsyncs directories
            fd = os.open(d, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)


def _store_root(g) -> str | None:
    root = getattr(g.store, "root", None)
    return None if root is None else os.fspath(root)


def _compute_and_write(prog: _Program, g, c: int) -> int:
    """Generate chunk ``c`` and write it: data first (fsync'ed), then its checksum,
    ``done[c]`` last (a chunk is done only once all its data is on disk)."""
    signals, ok, angles = prog.compute(c)
    start = c * prog.chunk
    stop = start + signals.shape[0]
    signals = np.asarray(signals, dtype=g["signals"].dtype)
    ok, angles = np.asarray(ok, dtype=bool), np.asarray(angles, dtype=np.float64)
    devices = np.array([len(prog.devices)], dtype=np.int16)
    g["signals"][start:stop] = signals
    g["ok"][start:stop] = ok
    g["fault_angle"][start:stop] = angles
    g["devices"][c] = devices[0]
    root = _store_root(g)
    if root is not None:
        _fsync_chunk_files(root, c, (*_CHUNK_ARRAYS, ("devices", 0)))
    if "checksum" in g:
        g["checksum"][c] = _digest(signals, ok, angles, devices)
        if root is not None:
            _fsync_chunk_files(root, c, (("checksum", 1),))
    g["done"][c] = True
    if root is not None:
        _fsync_chunk_files(root, c, (("done", 0),))
    return signals.shape[0]


def _bad_chunks(g, chunks, chunk: int) -> list[int]:
    """The chunks among ``chunks`` whose stored data cannot be read or no longer
    matches its checksum (a store without checksums: cannot be read)."""
    bad = []
    has_sum = "checksum" in g
    for c in chunks:
        try:
            data = _read_chunk(g, int(c), chunk)
            if has_sum:
                want = np.asarray(g["checksum"][int(c)], dtype=np.uint64)
                if not np.array_equal(_digest(*data), want):
                    bad.append(int(c))
        except Exception:  # any decoding error of a damaged chunk file
            bad.append(int(c))
    return bad


@dataclasses.dataclass(frozen=True)
class VerifyReport:
    """What `verify_dataset` found."""

    path: str
    n_chunks: int
    done: int  # chunks marked done
    corrupt: tuple[int, ...]  # done chunks whose data fails its checksum or cannot be read
    checksums: bool  # False for a store written before checksums (readability only)

    @property
    def ok(self) -> bool:
        return not self.corrupt and self.done == self.n_chunks


def verify_dataset(path: str | os.PathLike) -> VerifyReport:
    """Re-read every done chunk of a store and check it against its checksum.

    Raises:
        ParameterError: not a dataset store.
    """
    zarr = require("zarr")

    p = os.path.abspath(os.fspath(path))
    attrs = _store_attrs(p)
    g = zarr.open_group(p, mode="r")
    done = _done(g)
    bad = _bad_chunks(g, np.flatnonzero(done), int(attrs["chunk"]))
    return VerifyReport(p, int(done.size), int(done.sum()), tuple(bad), "checksum" in g)


def _chunk_task(path: str, c: int) -> int:
    """Dask task: generate chunk ``c`` of the store at ``path`` and write it there.

    Runs in a worker process, which enables x64 itself; the spec and chunk size come
    from the store, and the compiled program is cached per worker."""
    zarr = require("zarr")

    with jax.enable_x64(True):
        attrs = _store_attrs(path)
        prog = _program(_parse_cached(attrs["spec"]), int(attrs["chunk"]))
        return _compute_and_write(prog, zarr.open_group(path, mode="r+"), c)


