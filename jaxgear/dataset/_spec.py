"""The dataset spec: TOML -> `DatasetSpec` (names, grids, distributions with per-kind
ranges, checks), and the documented example spec.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import hashlib
import json
import math
import os
import tomllib
from collections.abc import Iterator
from typing import TYPE_CHECKING

import equinox as eqx
import jax
import numpy as np
import scipy.special

from .._errors import ParameterError
from .._model.rig import Rig, dof_index, sensor_block, validate_rig
from .._params import get_path, set_path
from .._physics.faults import KINDS
from .._physics.geometry import bearing
from .._sim.simulate import (
    DEFAULT_DT,
    DEFAULT_SETTLE,
)
from ..rigs import rig as builtin_rig

if TYPE_CHECKING:
    from ._table import _Layout

#: ``format`` attribute of a store; a store without it is not taken for a dataset.
FORMAT = "jaxgear-dataset/1"
KIND_NAMES = tuple(sorted(KINDS, key=KINDS.get))  # code -> name
#: Keys of the ``[dataset]`` table and their defaults (None: required or derived).
DATASET_KEYS = {
    "rig": "unsw",
    "n_samples": None,
    "duration": 1.0,
    "fs": 48000.0,
    "dt": DEFAULT_DT,
    "settle": DEFAULT_SETTLE,
    "channels": None,
    "seed": 0,
    "chunk": 16,
    "dtype": "float64",
    "on_failure": "error",
    "bearings": {},
}
#: Fault fields settable as ``fault.BLOCK.FIELD`` (or ``fault.FIELD``: the sensor's bearing).
FAULT_FIELDS = {
    "kind": "kind",
    "width": "float",
    "depth": "float",
    "angle": "float",
    "ball": "int",
    "edge": "float",
    "equal_depths": "bool",
    "seed": "int",
}
SPECIAL_NAMES = ("speed", "load", "slip_seed", "noise_seed", "noise_std", "speed_end", "ramp_time")
#: Speed-profile names: a linear ramp from ``speed`` at record time 0 to ``speed_end``
#: [Hz] over ``ramp_time`` [s] (default: the record's duration), held after it; they set
#: ``operating.speed.times`` / ``factors`` per sample (the knots are array leaves, so
#: constant and varying speed share one compiled program).
PROFILE_NAMES = ("speed_end", "ramp_time")
#: Aliases of the profile's sinusoidal fluctuation (``speed (1 + sine_depth sin(2 pi
#: sine_hz t + sine_phase))``), parameter paths of their own.
SPEED_ALIASES = {
    "speed": "operating.shaft_hz",
    "sine_depth": "operating.speed.sine_depth",
    "sine_hz": "operating.speed.sine_hz",
    "sine_phase": "operating.speed.sine_phase",
}
#: distribution -> (required keys, optional keys)
DISTRIBUTIONS = {
    "uniform": ({"low", "high"}, set()),
    "loguniform": ({"low", "high"}, set()),
    "normal": ({"mean", "std"}, {"low", "high"}),
    "choice": ({"values"}, {"p"}),
    "integers": ({"low", "high"}, set()),
}
_DISCRETE = {"int": {"choice", "integers"}, "bool": {"choice"}, "kind": {"choice"}}
_TYPE_WORDS = {
    "float": "a finite number",
    "int": "an integer",
    "bool": "true or false",
    "kind": f"a fault kind ({', '.join(KIND_NAMES)})",
}
#: Key of a ``[random]`` fault field's per-kind distributions: ``"fault.depth" = { dist
#: = "uniform", low = 2e-4, high = 5e-4, by_kind = { ball = { dist = "loguniform", low =
#: 1e-7, high = 1e-5 } } }`` draws a ball fault's depth from its own range, every other
#: kind's from the base one. A table without ``dist`` overrides the base's keys.
BY_KIND = "by_kind"
#: Default slip/noise seeds are drawn from [0, 2**31) (as ``integers`` would).
DEFAULT_SEED_RANGE = 2**31
_LABEL_CHUNK = 1 << 16  # samples per Zarr chunk of the label arrays (written once)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("jaxgear")
    except PackageNotFoundError:  # a source tree, as in jaxgear/__init__.py
        return "0.1.0.dev0"


# --------------------------------------------------------------------------- the spec


@dataclasses.dataclass(frozen=True)
class _Axis:
    """A swept or fixed quantity: canonical name, what it drives, its value type."""

    name: str  # a rig path, fault.BLOCK.FIELD, slip_seed, noise_seed or noise_std
    target: str  # "param", "fault", "seed" or "noise"
    type: str  # "float", "int", "bool" or "kind"


@dataclasses.dataclass(frozen=True, eq=False)
class DatasetSpec:
    """A parsed and validated dataset spec (build one with `parse_spec` or `load_spec`).

    Attributes:
        text: the TOML text it was parsed from (stored in the dataset's attributes).
        rig: built-in rig name.
        n_samples: number of signals.
        duration, fs, dt, settle: recorded seconds, output rate [Hz], largest step [s]
            and settling time [s] (see `jaxgear.simulate`).
        channels: DOFs whose acceleration is stored.
        seed: seed of every random draw.
        chunk: samples per generation chunk (before clamping to ``n_samples``).
        dtype: stored signal dtype, ``float64`` or ``float32``.
        on_failure: ``error`` (stop at a failed solve) or ``flag`` (store NaN, ``ok`` False).
        bearings: catalogue bearing by block, applied before ``fixed``.
        fixed: ``[set]`` values by canonical name.
        grid: ``[grid]`` value lists by canonical name, in spec order (last varies fastest).
        random: ``[random]`` distributions by canonical name.
        axes: every named quantity (`_Axis`) by canonical name.
        base: the rig with ``bearings`` and the ``[set]`` paths applied.
    """

    text: str
    rig: str
    n_samples: int
    duration: float
    fs: float
    dt: float
    settle: float
    channels: tuple[str, ...]
    seed: int
    chunk: int
    dtype: str
    on_failure: str
    bearings: dict
    fixed: dict
    grid: dict
    random: dict
    axes: dict  # canonical name -> _Axis
    base: Rig = dataclasses.field(repr=False)  # bearings and [set] paths applied

    @functools.cached_property
    def canonical(self) -> str:
        """The spec as canonical JSON (defaults filled in, aliases resolved, no comments):
        two specs that build the same dataset have the same canonical form."""
        data = {
            "dataset": {
                k: getattr(self, k)
                for k in DATASET_KEYS
                if k not in ("chunk",)  # layout, checked separately on resume
            },
            "set": {k: _jsonable(self.fixed[k]) for k in sorted(self.fixed)},
            "grid": {k: list(v) for k, v in self.grid.items()},  # order matters
            "random": {k: self.random[k] for k in sorted(self.random)},
        }
        data["dataset"]["channels"] = list(self.channels)
        # the base rig's values, not only its name: a rig file that changes (the
        # shipped fitted rig, refitted) must not match a store built from the old one
        data["dataset"]["base_rig_sha256"] = _rig_digest(self.base)
        return json.dumps(data, sort_keys=False)

    def chunk_size(self, chunk: int | None = None) -> int:
        """Effective chunk size: ``chunk`` (or the spec's) clamped to ``n_samples``."""
        c = self.chunk if chunk is None else chunk
        if not (isinstance(c, int) and not isinstance(c, bool) and c >= 1):
            raise ParameterError(f"chunk must be an integer >= 1, got {c!r}")
        return min(c, self.n_samples)

    @functools.cached_property
    def layout(self) -> _Layout:
        """Base rig, plan and the per-sample table (computed once, validated)."""
        from ._table import _build_layout  # the table builds on the spec

        with jax.enable_x64(True):  # dataset rigs and signals are always float64
            return _build_layout(self)


def _rig_digest(rig: Rig) -> str:
    """SHA-256 of a rig's structure and every parameter value (float64 bytes)."""
    h = hashlib.sha256(str(jax.tree.structure(rig)).encode())
    for leaf in jax.tree.leaves(rig):
        h.update(np.asarray(leaf, dtype=float).tobytes())
    return h.hexdigest()


def _jsonable(v):
    return np.asarray(v).tolist() if isinstance(v, (np.ndarray, jax.Array)) else v


def _suggest(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=3)
    return f"; did you mean {', '.join(close)}?" if close else ""


def _flat(node: dict, prefix: str = "", leaf=None) -> Iterator[tuple[str, object]]:
    """Dotted (path, value) pairs of nested TOML tables; ``leaf(value)`` stops descent."""
    for k, v in node.items():
        p = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict) and not (leaf and leaf(v)):
            yield from _flat(v, p, leaf)
        else:
            yield p, v


def load_spec(path: str | os.PathLike) -> DatasetSpec:
    """Read and validate a dataset spec file (TOML). Raises `ParameterError`."""
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as e:
        raise ParameterError(f"cannot read dataset spec {os.fspath(path)}: {e.strerror}") from None
    return parse_spec(text)


def parse_spec(text: str) -> DatasetSpec:
    """Parse and validate a dataset spec from TOML text.

    Everything is checked before anything is simulated: unknown tables, keys,
    parameter paths, rigs, bearings and channels; value types; empty ranges and bad
    distributions; and every sample's parameters, against the rig's own checks (a
    fault wider than the ball, a negative stiffness...).

    A ``[random]`` fault field (``fault.FIELD``, ``fault.BLOCK.FIELD``; not ``kind``)
    may give a fault kind a range of its own, ``by_kind = { KIND = TABLE }`` (`BY_KIND`):
    the samples of that kind draw the field from ``TABLE`` (its keys override the base
    distribution's; with ``dist``, a distribution of its own), the other kinds from the
    base. The same uniform draw per sample is used, so nothing else changes. Each
    ``KIND`` must be one the spec can give the bearing (``[set]``, ``[grid]`` or a
    ``choice``), not ``none``; each merged table is checked as a distribution.

    Raises:
        ParameterError: naming the key, its value and what is allowed.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"dataset spec is not valid TOML: {e}") from None
    tables = {"dataset", "set", "grid", "random"}
    for k, v in data.items():
        if k not in tables:
            raise ParameterError(
                f"unknown table [{k}] in dataset spec; tables: {', '.join(sorted(tables))}"
                + _suggest(k, tables)
            )
        if not isinstance(v, dict):
            raise ParameterError(f"[{k}] must be a table, got {v!r}")
    ds = dict(data.get("dataset", {}))
    for k in ds:
        if k not in DATASET_KEYS:
            raise ParameterError(f"unknown key dataset.{k}" + _suggest(k, DATASET_KEYS))
    opts = {**DATASET_KEYS, **ds}

    def number(key, positive=True):
        v = opts[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f"dataset.{key} must be a finite number, got {v!r}")
        if positive and v <= 0:
            raise ParameterError(f"dataset.{key} must be > 0, got {v!r}")
        return float(v)

    def integer(key, low):
        v = opts[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise ParameterError(f"dataset.{key} must be an integer >= {low}, got {v!r}")
        return v

    with jax.enable_x64(True):
        rig = builtin_rig(opts["rig"]) if isinstance(opts["rig"], str) else None
        if rig is None:
            raise ParameterError(f"dataset.rig must be a rig name, got {opts['rig']!r}")
        bearings = opts["bearings"]
        if not isinstance(bearings, dict):
            raise ParameterError(f"dataset.bearings must be a table BLOCK = NAME, got {bearings!r}")
        for block, name in bearings.items():
            if block not in rig.blocks:
                raise ParameterError(
                    f"dataset.bearings: no bearing block {block!r} in rig {rig.name!r}; "
                    f"blocks: {', '.join(rig.blocks)}"
                )
            geometry = bearing(name) if isinstance(name, str) else None
            if geometry is None:
                raise ParameterError(f"dataset.bearings.{block} must be a bearing name")
            rig = eqx.tree_at(lambda r, b=block: r.blocks[b].geometry, rig, geometry)
        # tables: [random] entries are inline tables (a dict with "dist")
        fixed, grid, random, axes = {}, {}, {}, {}
        is_dist = lambda v: "dist" in v  # noqa: E731
        entries = [("set", p, v) for p, v in _flat(data.get("set", {}))]
        entries += [("grid", p, v) for p, v in _flat(data.get("grid", {}))]
        entries += [("random", p, v) for p, v in _flat(data.get("random", {}), leaf=is_dist)]
        fixed_params = []
        for table, name, value in entries:
            where = f"[{table}] {name}"
            axis = _resolve(name, rig, where, sweep=table != "set")
            if axis.name in axes:
                raise ParameterError(
                    f"{where}: {axis.name} is given twice (in [set], [grid] or [random], "
                    "or by an alias: speed, load, sine_depth, sine_hz, sine_phase, fault.FIELD)"
                )
            axes[axis.name] = axis
            if table == "set":
                if axis.target == "param":
                    fixed_params.append((axis.name, value))
                    fixed[axis.name] = value
                else:
                    fixed[axis.name] = _scalar(axis, value, where)
            elif table == "grid":
                if not isinstance(value, list) or not value:
                    raise ParameterError(f"{where}: a grid needs a non-empty list, got {value!r}")
                grid[axis.name] = [_scalar(axis, v, where) for v in value]
            else:
                random[axis.name] = _distribution(axis, value, where)
        _check_by_kind(random, axes, fixed, grid)
        for path, value in fixed_params:
            rig = set_path(rig, path, value)
        validate_rig(rig)
        _check_profile_names(axes)

        grid_size = math.prod(len(v) for v in grid.values()) if grid else 1
        if "n_samples" not in ds and grid:
            opts["n_samples"] = grid_size
        if opts["n_samples"] is None:
            raise ParameterError("dataset.n_samples is required when there is no [grid]")
        n = integer("n_samples", 1)
        channels = opts["channels"]
        if channels is None:
            channels = [rig.sensor]
        if isinstance(channels, str):
            channels = [channels]
        index = dof_index(rig)
        if not isinstance(channels, list) or not channels:
            raise ParameterError(f"dataset.channels must be a non-empty list, got {channels!r}")
        for c in channels:
            if c not in index:
                raise ParameterError(
                    f"dataset.channels: unknown channel {c!r}"
                    + _suggest(str(c), index)
                    + f" (DOFs: jaxgear dofs --rig {rig.name})"
                )
        if len(set(channels)) != len(channels):
            raise ParameterError(f"dataset.channels has duplicates: {channels}")
        seed = integer("seed", 0)
        if seed >= 2**32:
            raise ParameterError(f"dataset.seed must be < 2**32, got {seed}")
        if opts["dtype"] not in ("float64", "float32"):
            raise ParameterError(f"dataset.dtype must be float64 or float32, got {opts['dtype']!r}")
        if opts["on_failure"] not in ("error", "flag"):
            raise ParameterError(
                f"dataset.on_failure must be 'error' or 'flag', got {opts['on_failure']!r}"
            )
        spec = DatasetSpec(
            text=text,
            rig=rig.name,
            n_samples=n,
            duration=number("duration"),
            fs=number("fs"),
            dt=number("dt"),
            settle=number("settle", positive=False),
            channels=tuple(channels),
            seed=seed,
            chunk=integer("chunk", 1),
            dtype=opts["dtype"],
            on_failure=opts["on_failure"],
            bearings=dict(bearings),
            fixed=fixed,
            grid=grid,
            random=random,
            axes=axes,
            base=rig,
        )
        spec.layout  # noqa: B018  (plan sizes and every sample's parameters checked here)
    return spec


def _load_path(rig: Rig) -> str:
    """The path the ``load`` alias drives: the load torque of a gear rig, else the radial
    load (y, N) on the sensor's bearing."""
    return "operating.load_torque" if rig.meshes else f"blocks.{sensor_block(rig)}.load_y"


def _resolve(name: str, rig: Rig, where: str, *, sweep: bool) -> _Axis:
    """The canonical axis of a spec name (aliases resolved, path checked)."""
    if name in SPEED_ALIASES:
        name = SPEED_ALIASES[name]
    elif name == "load":
        name = _load_path(rig)
    if name in PROFILE_NAMES:
        return _Axis(name, "profile", "float")
    if name in ("slip_seed", "noise_seed"):
        return _Axis(name, "seed", "int")
    if name == "noise_std":
        return _Axis(name, "noise", "float")
    parts = name.split(".")
    if parts[0] == "fault":
        if len(parts) == 2:
            parts = ["fault", sensor_block(rig), parts[1]]
        if len(parts) != 3 or parts[1] not in rig.blocks:
            raise ParameterError(
                f"{where}: use fault.FIELD (the sensor's bearing) or fault.BLOCK.FIELD, "
                f"BLOCK one of {', '.join(rig.blocks)}"
            )
        if parts[2] not in FAULT_FIELDS:
            raise ParameterError(
                f"{where}: unknown fault field {parts[2]!r}; fields: {', '.join(FAULT_FIELDS)}"
                + _suggest(parts[2], FAULT_FIELDS)
            )
        return _Axis(".".join(parts), "fault", FAULT_FIELDS[parts[2]])
    if len(parts) > 2 and parts[0] == "blocks" and parts[2] == "fault":
        raise ParameterError(
            f"{where}: faults are set as fault.{parts[1]}.FIELD (kind, width, ...), not {name!r}"
        )
    try:
        leaf = get_path(rig, name)
    except ParameterError as e:
        specials = list(SPECIAL_NAMES) + [f"fault.{f}" for f in FAULT_FIELDS]
        close = difflib.get_close_matches(name, specials, n=2)
        hint = f"; or a sweep name: {', '.join(close)}" if close else ""
        raise ParameterError(f"{where}: {e}{hint}") from None
    if not sweep:  # [set] takes anything set_path does (it checks the value)
        return _Axis(name, "param", "any")
    if not isinstance(leaf, jax.Array):
        raise ParameterError(
            f"{where}: {name} is not a swept quantity (static: it sets the program's shapes, or "
            "is not a single parameter); fix it in [set] instead"
        )
    kind = leaf.dtype.kind
    return _Axis(name, "param", {"f": "float", "b": "bool"}.get(kind, "int"))


def _check_by_kind(random: dict, axes: dict, fixed: dict, grid: dict) -> None:
    """A ``by_kind`` override needs its bearing's kind in the spec, and each kind it names
    among those the spec can give (else it would never apply: a typo, or a stale spec)."""
    for name, d in random.items():
        if BY_KIND not in d:
            continue
        block = name.split(".")[1]
        kname = f"fault.{block}.kind"
        if kname in fixed:
            possible = {fixed[kname]}
        elif kname in grid:
            possible = set(grid[kname])
        elif kname in random:
            possible = set(random[kname]["values"])
        else:
            raise ParameterError(
                f"[random] {name}: {BY_KIND} needs {kname} in [set], [grid] or [random] "
                "(the bearing's fault kind per sample)"
            )
        for kind in d[BY_KIND]:
            if kind not in possible:
                raise ParameterError(
                    f"[random] {name}: {BY_KIND}.{kind} never applies: {kname} takes "
                    f"{', '.join(sorted(possible))}"
                )


def _check_profile_names(axes: dict) -> None:
    """``ramp_time`` needs ``speed_end``; ``speed_end`` replaces the profile's knots,
    which may then not be given as paths too."""
    if "ramp_time" in axes and "speed_end" not in axes:
        raise ParameterError("ramp_time needs speed_end (the speed the ramp reaches) [Hz]")
    knots = [k for k in ("operating.speed.times", "operating.speed.factors") if k in axes]
    if "speed_end" in axes and knots:
        raise ParameterError(f"speed_end sets the speed profile's knots: drop {', '.join(knots)}")


def _scalar(axis: _Axis, v, where: str):
    """A single value of ``axis``'s type, checked."""
    t = axis.type
    ok = {
        "float": isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v),
        "int": isinstance(v, int) and not isinstance(v, bool),
        "bool": isinstance(v, bool),
        "kind": isinstance(v, str) and v in KINDS,
    }[t]
    if not ok:
        raise ParameterError(f"{where}: {axis.name} takes {_TYPE_WORDS[t]}, got {v!r}")
    return float(v) if t == "float" else v


def _distribution(axis: _Axis, d, where: str) -> dict:
    """A checked, normalised distribution table (with its ``by_kind`` overrides, each
    a complete checked distribution: see `BY_KIND`)."""
    if isinstance(d, dict) and BY_KIND in d:
        if axis.target != "fault" or axis.type == "kind":
            raise ParameterError(
                f"{where}: {BY_KIND} is for a fault field of one bearing (fault.FIELD or "
                f"fault.BLOCK.FIELD other than kind: width, depth, ...), not {axis.name}"
            )
        over = d[BY_KIND]
        if not isinstance(over, dict) or not over:
            raise ParameterError(
                f"{where}: {BY_KIND} must be a table KIND = {{ low = ..., high = ... }}, "
                f"got {over!r}"
            )
        base = {k: v for k, v in d.items() if k != BY_KIND}
        out = _distribution(axis, base, where)
        kinds = {}
        for kind in sorted(over):
            dk = over[kind]
            at = f"{where} {BY_KIND}.{kind}"
            if kind not in KINDS or kind == "none":
                raise ParameterError(
                    f"{at}: not a fault kind; kinds: {', '.join(KIND_NAMES[1:])}"
                    + _suggest(str(kind), KIND_NAMES[1:])
                    + " (a healthy sample has no fault fields)"
                )
            if not isinstance(dk, dict) or not dk:
                raise ParameterError(
                    f"{at}: expected a table of distribution keys such as "
                    f"{{ low = 0, high = 1 }}, got {dk!r}"
                )
            if BY_KIND in dk:
                raise ParameterError(f"{at}: {BY_KIND} does not nest")
            # a table without `dist` overrides keys of the base distribution; one with
            # `dist` is a distribution of its own
            full = dk if "dist" in dk else {**base, **dk}
            kinds[kind] = _distribution(axis, full, at)
        return {**out, BY_KIND: kinds}
    if not isinstance(d, dict) or "dist" not in d:
        raise ParameterError(
            f'{where}: expected a table such as {{ dist = "uniform", low = 0, high = 1 }}, '
            f"got {d!r}"
        )
    dist = d["dist"]
    if dist not in DISTRIBUTIONS:
        raise ParameterError(
            f"{where}: unknown distribution {dist!r}; use one of {', '.join(DISTRIBUTIONS)}"
            + _suggest(str(dist), DISTRIBUTIONS)
        )
    required, optional = DISTRIBUTIONS[dist]
    keys = set(d) - {"dist"}
    if required - keys:
        raise ParameterError(f"{where}: {dist} needs {', '.join(sorted(required - keys))}")
    if keys - required - optional:
        raise ParameterError(
            f"{where}: {dist} takes {', '.join(sorted(required | optional))}, not "
            f"{', '.join(sorted(keys - required - optional))}"
        )
    if axis.type in _DISCRETE and dist not in _DISCRETE[axis.type]:
        raise ParameterError(
            f"{where}: {axis.name} takes {_TYPE_WORDS[axis.type]}: use "
            f"{' or '.join(sorted(_DISCRETE[axis.type]))}, not {dist}"
        )
    num = _Axis(axis.name, axis.target, "float")
    out = {"dist": dist}
    if dist == "choice":
        values = d["values"]
        if not isinstance(values, list) or not values:
            raise ParameterError(f"{where}: choice needs a non-empty list of values")
        out["values"] = [_scalar(axis, v, where) for v in values]
        if "p" in d:
            p = d["p"]
            if not isinstance(p, list) or len(p) != len(values):
                raise ParameterError(f"{where}: p must be a list as long as values ({len(values)})")
            p = [_scalar(num, x, f"{where} p") for x in p]
            if min(p) < 0 or abs(sum(p) - 1.0) > 1e-6:
                raise ParameterError(f"{where}: p must be >= 0 and sum to 1, got {p}")
            out["p"] = p
        return out
    if dist == "integers":
        low, high = (
            _scalar(_Axis(axis.name, axis.target, "int"), d[k], where) for k in ("low", "high")
        )
        if low >= high:
            raise ParameterError(
                f"{where}: empty range: low={low} >= high={high} (high is excluded)"
            )
        if high - low > 2**53:
            raise ParameterError(f"{where}: integers range wider than 2**53")
        return {**out, "low": low, "high": high}
    vals = {k: _scalar(num, d[k], f"{where} {k}") for k in sorted(keys)}
    if dist == "normal":
        if vals["std"] <= 0:
            raise ParameterError(f"{where}: normal needs std > 0, got {vals['std']}")
        low, high = vals.get("low", -math.inf), vals.get("high", math.inf)
        if low >= high:
            raise ParameterError(f"{where}: empty range: low={low} >= high={high}")
        mass = scipy.special.ndtr((high - vals["mean"]) / vals["std"]) - scipy.special.ndtr(
            (low - vals["mean"]) / vals["std"]
        )
        if mass < 1e-12:
            raise ParameterError(f"{where}: [low, high] holds no probability of this normal")
    else:
        if vals["low"] >= vals["high"]:
            raise ParameterError(
                f"{where}: empty range: low={vals['low']:g} >= high={vals['high']:g}"
            )
        if dist == "loguniform" and vals["low"] <= 0:
            raise ParameterError(f"{where}: loguniform needs low > 0, got {vals['low']:g}")
    return {**out, **vals}


# -------------------------------------------------------------------------- example

_EXAMPLE = """\
# jaxgear dataset spec (TOML). Build it with
#   jaxgear dataset spec.toml --out faults.zarr [--workers N] [--chunk N]
# and read it with jaxgear.open_dataset("faults.zarr"). SI units throughout.
# Sample i takes grid point i mod (grid size) and the i-th draw of each random
# quantity, so it depends on this file and i only (jaxgear.generate_sample).

[dataset]
rig = "unsw"              # built-in rig: unsw (34-DOF gearbox), cwru or mfpt
n_samples = 64            # signals (default: the grid size); 8 grid points x 8
duration = 1.0            # recorded seconds per signal, after settling
fs = 48000.0              # output sample rate [Hz]; anti-alias filtered at 0.45 fs
dt = 3.5e-6               # largest integration step [s] (the convergence study's)
settle = 0.02             # seconds simulated from static equilibrium, then discarded
channels = ["out_a.res_y"]  # DOFs stored (jaxgear dofs --rig unsw); default: the sensor
seed = 0                  # seed of every random draw below (and of the default seeds)
chunk = 16                # samples per chunk: one vmapped call, one Zarr chunk
dtype = "float64"         # stored signal dtype: float64 or float32
on_failure = "error"      # a failed solve stops the run ("error") or is stored as
                          # NaN with ok = false ("flag")
bearings = { out_a = "koyo1205" }  # catalogue bearing per block (jaxgear params)

[set]                     # fixed values: any parameter path, or a name below
noise_std = 0.05          # white measurement noise std [m/s^2] (default 0)
"blocks.out_a.slip_fraction" = 0.015   # any dotted path of `jaxgear params --rig unsw`

[grid]                    # cartesian product, in this order (the last varies fastest)
"fault.kind" = ["none", "outer", "inner", "ball"]  # fault of the sensor's bearing
"fault.width" = [0.2e-3, 0.5e-3]                   # slot width 2x [m], < ball diameter
# "fault.in_a.kind" = ["none", "inner"]            # fault.BLOCK.FIELD: another bearing

[random]                  # independent draws per sample
speed = { dist = "uniform", low = 8.0, high = 12.0 }  # = operating.shaft_hz [Hz]
load = { dist = "normal", mean = 200.0, std = 30.0, low = 120.0, high = 280.0 }  # torque, N m
"blocks.out_a.res_k" = { dist = "loguniform", low = 6e9, high = 1.2e10 }  # [N/m]
slip_seed = { dist = "integers", low = 0, high = 1000000 }  # default: 0..2**31-1
# noise_seed = { dist = "integers", low = 0, high = 1000 }  # default: as slip_seed
# speed_end = { dist = "uniform", low = 6.0, high = 14.0 }  # a run-up or coast-down:
#                           # speed -> speed_end [Hz], linear over the record
# ramp_time = { dist = "uniform", low = 0.2, high = 1.0 }  # [s] ramp length, then held
#                           # (needs speed_end; default: the duration)
# sine_depth = { dist = "uniform", low = 0.0, high = 0.1 }  # fluctuation: speed (1 +
# sine_hz = { dist = "uniform", low = 0.5, high = 2.0 }     # sine_depth sin(2 pi sine_hz
#                           # t + sine_phase)); sine_phase [rad]; combines with speed_end
# "fault.ball" = { dist = "choice", values = [0, 3, 6], p = [0.5, 0.25, 0.25] }
# "fault.depth" = { dist = "loguniform", low = 1e-6, high = 5e-4, by_kind = { ball = {high=1e-5} } }
#                           # by_kind: a fault kind's own range (here the ball's); keys
#                           # override the base's, or give a dist of its own
#
# Other fault fields (fault.FIELD or fault.BLOCK.FIELD): depth [m] (0.5 mm),
# angle [rad] (unset: an outer-race fault sits at the centre of the load zone;
# CWRU's 3 / 6 / 12 o'clock are 0 / -1.5708 / 1.5708: jaxgear.clock_angle),
# ball (0), edge (0.2), equal_depths (false), seed (an extended fault's roughness;
# default: the sample's slip_seed). Distributions: uniform, loguniform, normal
# (mean, std, optional low/high truncation), choice (values, optional p), integers.
"""


#: Named example specs (``jaxgear dataset --example NAME``): files in ``jaxgear/data``.
EXAMPLES = {"cwru-sim2real": "cwru_sim2real.toml"}


def example_spec(name: str | None = None) -> str:
    """A documented example spec (``jaxgear dataset --example``); it validates as is.

    ``name``: one of `EXAMPLES` (e.g. ``"cwru-sim2real"``, the training set of
    ``benchmarks/sim2real.py``); default the general example above."""
    if name is None:
        return _EXAMPLE
    if name not in EXAMPLES:
        raise ParameterError(
            f"no example spec named {name!r}; choose one of {', '.join(EXAMPLES)} "
            "(or none for the general example)"
        )
    from importlib.resources import files

    return files("jaxgear").joinpath("data", EXAMPLES[name]).read_text(encoding="utf-8")


def _as_spec(spec) -> tuple[DatasetSpec, str | None]:
    """A `DatasetSpec` from itself, TOML text, a spec file or a dataset store (then
    also the store's path)."""
    if isinstance(spec, DatasetSpec):
        return spec, None
    if isinstance(spec, (str, os.PathLike)):
        p = os.fspath(spec)
        if "\n" not in p and os.path.isdir(p):
            from ._store import _store_attrs  # the store's own spec

            return _parse_cached(_store_attrs(p)["spec"]), p
        if "\n" not in p and os.path.isfile(p):
            return load_spec(p), None
        if "=" in p or "[" in p:
            return _parse_cached(p), None
        raise ParameterError(f"no dataset spec or store at {p!r}")
    raise ParameterError(f"expected a DatasetSpec, TOML text or a path, got {type(spec).__name__}")


@functools.lru_cache(maxsize=8)
def _parse_cached(text: str) -> DatasetSpec:
    return parse_spec(text)
