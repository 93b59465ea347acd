"""The compiled program: one chunk of samples as the ``vmap`` of `trajectory` over their
parameters (sharded over devices), and one sample alone.
"""

from __future__ import annotations

import time
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Float

from .._errors import ParameterError, SimulationError
from .._model.rig import Rig
from .._sim.noise import sensor_noise
from .._sim.simulate import (
    Plan,
    trajectory,
)
from .._xla import result_settings
from ._deps import require
from ._spec import DatasetSpec, _as_spec
from ._table import _apply, _check_index, _describe, _with_load_zone

#: Compilations of the chunk program, by (plan, load-zone blocks): a trace is a compile.
TRACES: dict = {}


@eqx.filter_jit
def _run_chunk(base: Rig, leaves: dict, seeds, dt, plan: Plan, auto: tuple, blocks: tuple):
    """One chunk: `trajectory` vmapped over the samples' leaves and slip seeds.

    ``plan``, ``auto`` and ``blocks`` are static; everything else is traced, so every
    spec of the same structure (swept leaves, chunk size, plan) shares one
    compilation, whatever its values. Inputs sharded over several devices are
    partitioned by XLA (GSPMD) along the sample axis.

    Returns:
        (accel, ok, angles): shapes (batch, channel, time), (batch,), (batch, bearing).
    """
    TRACES[(plan, auto)] = TRACES.get((plan, auto), 0) + 1  # runs at trace time only

    def one(lv, seed):
        rig = _apply(base, lv)
        if auto:
            rig = _with_load_zone(rig, auto)
        acc, ok = trajectory(rig, jax.random.key(seed), dt, plan)
        angles = jnp.stack([rig.blocks[b].fault.angle[0] for b in blocks])
        return acc.T, ok, angles

    return jax.vmap(one)(leaves, seeds)


class _Program:
    """A spec's chunks through `_run_chunk`, on this process's devices.

    The batch is the chunk rounded up to a multiple of the device count; a short last
    chunk is padded with copies of its last sample, whose results are dropped. With
    several devices the batch axis is sharded over a 1-D mesh and the rig replicated.
    The partitioned program is not the one-device program: its results agree with
    one device's to rounding grown through the dynamics (about 1e-10 of the signal's
    scale on the CWRU rig), and are bit-identical run to run on the same number of
    devices, which each chunk records in ``devices``.
    """

    def __init__(self, spec: DatasetSpec, chunk: int, devices=None):
        self.spec, self.lay, self.chunk = spec, spec.layout, chunk
        self.devices = tuple(jax.devices() if devices is None else devices)
        n_dev = len(self.devices)
        self.batch = -(-chunk // n_dev) * n_dev
        self._sharding, self._mesh = None, None
        with jax.enable_x64(True):
            base, self._dt = self.lay.base, jnp.asarray(self.lay.dt)
            if n_dev > 1:  # a 1-D mesh: samples split over devices, the rig replicated
                self._mesh = jax.sharding.Mesh(np.asarray(self.devices), ("sample",))
                P = jax.sharding.PartitionSpec
                self._sharding = jax.sharding.NamedSharding(self._mesh, P("sample"))
                repl = jax.sharding.NamedSharding(self._mesh, P())
                base = jax.tree.map(
                    lambda x: jax.device_put(x, repl) if isinstance(x, jax.Array) else x, base
                )
                self._dt = jax.device_put(self._dt, repl)
            self._base = base

    def _args(self, c: int) -> tuple:
        """`_run_chunk`'s arguments for chunk ``c`` (call under x64)."""
        lay, start = self.lay, c * self.chunk
        stop = min(start + self.chunk, self.spec.n_samples)
        idx = np.concatenate([np.arange(start, stop), np.full(self.batch - stop + start, stop - 1)])
        leaves = {k: jnp.asarray(v) for k, v in lay.leaves(idx).items()}
        seeds = jnp.asarray(lay.cols["slip_seed"][idx])
        if self._sharding is not None:
            leaves, seeds = jax.device_put((leaves, seeds), self._sharding)
        return (
            self._base,
            leaves,
            seeds,
            self._dt,
            lay.plan,
            lay.auto_angle,
            tuple(lay.base.blocks),
        )

    def compile(self) -> float:
        """Compile the chunk program ahead of its first call; returns seconds taken."""
        t0 = time.perf_counter()
        with jax.enable_x64(True):
            _run_chunk.lower(*self._args(0)).compile()
        return time.perf_counter() - t0

    def compute(self, c: int):
        """Signals (samples, channel, time), ok flags and fault angles of chunk ``c``.

        Raises `SimulationError` if a solve failed and the spec says ``on_failure = error``.
        """
        spec, lay = self.spec, self.lay
        start = c * self.chunk
        stop = min(start + self.chunk, spec.n_samples)
        m = stop - start
        with jax.enable_x64(True):
            acc, ok, angles = _run_chunk(*self._args(c))
            acc = np.array(acc)[:m]  # gathered from the devices; padding dropped
            ok, angles = np.asarray(ok)[:m], np.asarray(angles)[:m]
            for j, i in enumerate(range(start, stop)):
                std = lay.cols["noise_std"][i]
                if std > 0:  # white noise as jaxgear.simulate adds it, from the noise seed
                    noise = sensor_noise(int(lay.cols["noise_seed"][i]), *acc.shape[:0:-1], std)
                    acc[j] = (acc[j].T + noise).T
        if not ok.all():
            bad = [int(start + j) for j in np.flatnonzero(~ok)]
            if spec.on_failure == "error":
                raise SimulationError(
                    f"{len(bad)} sample(s) of chunk {c} failed (solve diverged or non-finite), "
                    f"e.g. sample {bad[0]} ({_describe(lay, spec, bad[0])}); lower dataset.dt, "
                    "narrow the ranges, or set dataset.on_failure = 'flag'"
                )
            acc[~ok] = np.nan  # flagged in ``ok``, never silent
        return acc.astype(spec.dtype), ok, angles


_PROGRAMS: dict = {}


def _program(spec: DatasetSpec, chunk: int, n_devices: int | None = None) -> _Program:
    """The cached program of (spec, chunk) on this process's first ``n_devices``
    devices (default: all)."""
    devices = jax.devices()
    if n_devices is not None and n_devices > len(devices):
        raise ParameterError(
            f"this chunk was made on {n_devices} devices and this process has "
            f"{len(devices)}: its bits are reproducible only on {n_devices} (results "
            "agree to rounding on any number)"
        )
    devices = tuple(devices[: n_devices or len(devices)])
    key = (spec.canonical, chunk, tuple(str(d) for d in devices))
    if key not in _PROGRAMS:
        _PROGRAMS[key] = _Program(spec, chunk, devices)
    return _PROGRAMS[key]


def generate_sample(
    spec: DatasetSpec | str, index: int, *, chunk: int | None = None
) -> Float[np.ndarray, "channel time"]:
    """Regenerate sample ``index`` alone, bit for bit as the dataset stores it.

    The sample's chunk is run again through the same compiled program (one chunk of
    work), so the result is the stored bytes on the same software, hardware, number of
    devices and XLA settings (`jaxgear.result_settings`; the command line sets them with
    `jaxgear.use_recommended_xla_flags`, so from Python call that first: a store built
    with other settings gives a warning, the sample then differing in its last bits).

    Args:
        spec: a `DatasetSpec`, TOML text, a spec file, or a dataset store (whose spec,
            chunk size and per-chunk device count are then used).
        index: sample index, 0 <= index < n_samples.
        chunk: chunk size the dataset was built with (default: the store's, else the
            spec's ``dataset.chunk``).

    Returns:
        accelerations [m/s^2], shape (channels, time), the store's dtype.

    Raises:
        ParameterError: bad index, or the chunk was made on more devices than this
            process has.
    """
    zarr = require("zarr")

    spec, store = _as_spec(spec)
    _check_index(spec, index)
    n_devices = None
    if store is not None:
        g = zarr.open_group(store, mode="r")
        chunk = int(g.attrs["chunk"]) if chunk is None else chunk
        n_devices = int(g["devices"][index // chunk]) or None  # 0: chunk not made yet
        built, now = g.attrs.get("xla_settings"), result_settings()
        if built is not None and built != now:  # the last bits follow these settings
            warnings.warn(
                f"{store} was built with XLA settings {built}, this process has {now}: the "
                "sample will differ from the stored one in its last bits; for the stored "
                "bytes call jaxgear.use_recommended_xla_flags() (or set XLA_FLAGS as the "
                "build had them) before JAX starts",
                stacklevel=2,
            )
    chunk = spec.chunk_size(chunk)
    with jax.enable_x64(True):
        signals, _, _ = _program(spec, chunk, n_devices).compute(index // chunk)
    return signals[index % chunk]


