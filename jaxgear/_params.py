"""Parameter trees as dotted paths and TOML: read, write, override.

A path such as ``blocks.de.geometry.kb`` walks dict keys and module fields of a
`Rig`. `to_toml` prints every settable value with its unit and provenance tag
([S] stated, [D] derived, [A] assumed: see ../shared/reference/MODEL.md);
`load_config` and `set_path` take the same paths back.
"""

from __future__ import annotations

import dataclasses
import difflib
import tomllib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._errors import ParameterError
from ._model.rig import Rig
from ._physics.faults import KIND_TABLE, LocalizedFault
from ._physics.geometry import PROVENANCE as GEOMETRY_PROVENANCE
from ._physics.mesh import GearMesh
from ._physics.sensor import BackgroundTerm, SensorMode, validate_background, validate_mode
from .rigs._registry import DEFAULT_RIG, RIGS
from .rigs._registry import rig as builtin_rig

UNITS = {
    "n_balls": "count per row",
    "rows": "count",
    "d_ball": "m",
    "d_pitch": "m",
    "contact_angle": "rad",
    "clearance": "m (negative: preload)",
    "kb": "N/m^n",
    "exponent": "-",
    "shaft_mass": "kg",
    "ped_mass": "kg",
    "res_mass": "kg",
    "mass": "kg or kg m^2",
    "ped_kx": "N/m",
    "ped_ky": "N/m",
    "res_k": "N/m",
    "k": "N/m or N m/rad",
    "ped_cx": "N s/m",
    "ped_cy": "N s/m",
    "res_c": "N s/m",
    "bear_c": "N s/m",
    "c": "N s/m or N m s/rad",
    "slip_fraction": "fraction of ball spacing",
    "sharpness": "1/m",
    "load_x": "N",
    "load_y": "N",
    "load": "N or N m",
    "speed_ratio": "-",
    "kind": ", ".join(f"{k.code} {k.name.replace('_', ' ')}" for k in KIND_TABLE.values()),
    "width": "m (slot width 2x)",
    "depth": "m (physical slot depth)",
    "angle": "rad",
    "ball": "index",
    "edge": "fraction of half-width",
    "equal_depths": "0 or 1",
    "shaft_hz": "Hz",
    "gravity": "m/s^2",
    "cage_angle0": "rad",
    "load_torque": "N m",
    "force_psd": "N^2/Hz (one-sided, per bearing and axis)",
    "force_band": "Hz (0: no random excitation)",
    "damping": "N s/m",
    "ste_amplitude": "m (static transmission error at the mesh frequency)",
    "fault_tooth": "pinion tooth index",
    "spall_depth": "m (tooth profile deviation)",
    "spall_start": "fraction of the path of contact",
    "spall_end": "fraction of the path of contact",
    "crack_ratio": "fraction of the tooth pair stiffness lost",
    "freq_hz": "Hz (sensor mode natural frequency; background term centre)",
    "times": "s (speed profile knots, record time)",
    "factors": "- (speed / shaft_hz at the knots)",
    "sine_depth": "- (relative speed fluctuation)",
    "sine_hz": "Hz (speed fluctuation frequency)",
    "sine_phase": "rad",
    "zeta": "- (damping ratio of a sensor mode or a background term's band)",
    "psd": "(m/s^2)^2/Hz (background term's one-sided PSD at its centre)",
    "gain": "- (sensor mode gain)",
}

#: Bearing-block fields that parameter identification trains by default.
FITTABLE = ("ped_kx", "ped_ky", "ped_cx", "ped_cy", "res_k", "res_c", "bear_c")
#: Sensor-mode fields trained by default, for every mode a rig has.
MODE_FITTABLE = ("freq_hz", "zeta", "gain")
#: Background-term fields trained by default, for every term a rig has.
BACKGROUND_FITTABLE = ("freq_hz", "zeta", "psd")


def fittable_paths(rig: Rig) -> tuple[str, ...]:
    """The default identifiable parameters of a rig, as dotted paths.

    Every bearing block's pedestal and resonator stiffness and damping (`FITTABLE`)
    and, where the rig has them, the casing modes' stiffness and damping to ground,
    every sensor mode's frequency, damping and gain (`MODE_FITTABLE`), every
    background term's centre, damping and level (`BACKGROUND_FITTABLE`), and the level
    of the random bearing excitation when it is on.
    """
    paths = [f"blocks.{b}.{f}" for b in rig.blocks for f in FITTABLE]
    if rig.operating.force_band > 0:
        paths.append("operating.force_psd")
    for name in rig.links:
        if name.startswith("casing_") and name.endswith("_ground"):
            paths += [f"links.{name}.k", f"links.{name}.c"]
    for b, block in rig.blocks.items():
        for m in block.modes:
            paths += [f"blocks.{b}.modes.{m}.{f}" for f in MODE_FITTABLE]
        for t, term in block.background.items():
            if float(np.asarray(term.psd)) > 0:  # a silent term has no spectrum to fit
                paths += [f"blocks.{b}.background.{t}.{f}" for f in BACKGROUND_FITTABLE]
    return tuple(paths)


_SKIP = {"name", "a", "b", "dof", "sensor", "table", "torque_dofs"}  # topology, derived data
# gear geometry fixes the tabulated mesh stiffness: changing it means a new rig
_GEAR_STATIC = {
    "z1",
    "z2",
    "module",
    "pressure_angle",
    "width",
    "pinion_rot",
    "gear_rot",
    "pinion_y",
    "gear_y",
}


def _children(node):
    if isinstance(node, dict):
        return list(node.items())
    if isinstance(node, eqx.Module):
        skip = _GEAR_STATIC if isinstance(node, GearMesh) else set()
        return [
            (f.name, getattr(node, f.name)) for f in dataclasses.fields(node) if f.name not in skip
        ]
    return None


def flatten(tree, *, settable: bool = True) -> list[tuple[str, object]]:
    """All (path, value) pairs of a parameter tree (or of nested plain dicts, as read
    from TOML), in tree order. ``settable``: leave out topology and derived data
    (`_SKIP`), as every user-facing listing does."""
    out = []

    def walk(node, prefix):
        kids = _children(node)
        if kids is None:
            out.append((prefix, node))
            return
        for k, v in kids:
            if not (settable and k in _SKIP):
                walk(v, f"{prefix}.{k}" if prefix else k)

    walk(tree, "")
    return out


def _child(node, key: str):
    """One step along a dotted path: a dict entry or a field."""
    return node[key] if isinstance(node, dict) else getattr(node, key)


def path_getter(path: str):
    """The function ``tree -> value at path``: the ``where`` of ``eqx.tree_at`` for a
    dotted path (``eqx.tree_at(path_getter(p), rig, new)``, tracers kept)."""
    parts = path.split(".")

    def where(tree):
        for part in parts:
            tree = _child(tree, part)
        return tree

    return where


def _unknown(path: str, tree) -> ParameterError:
    known = [p for p, _ in flatten(tree)]
    close = difflib.get_close_matches(path, known, n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return ParameterError(f"unknown parameter path {path!r}{hint}")


def get_path(tree, path: str):
    """The value at a dotted path."""
    node = tree
    for part in path.split("."):
        kids = _children(node)
        if kids is None or part not in dict(kids) or part in _SKIP:
            raise _unknown(path, tree)
        node = dict(kids)[part]
    return node


def _coerce(path: str, old, value):
    if isinstance(old, jax.Array) and isinstance(value, jax.Array):
        # a JAX value (a tracer under jit/vmap/grad included): shape-checked, kept traced
        if value.ndim > old.ndim:
            raise ParameterError(
                f"{path}: expected shape {tuple(old.shape)}, got {tuple(value.shape)}"
            )
        return jnp.broadcast_to(value.astype(old.dtype), old.shape)
    if isinstance(old, jax.Array):
        try:
            new = np.asarray(value, dtype=old.dtype)
            if new.ndim > old.ndim:  # a scalar parameter given a list, or a list of lists
                raise ValueError
            return np.broadcast_to(new, old.shape).copy() if old.ndim else new
        except (TypeError, ValueError):
            raise ParameterError(
                f"{path}: expected a number{'' if old.ndim == 0 else ' or list'} of "
                f"shape {tuple(old.shape)}, got {value!r}"
            ) from None
    if isinstance(old, bool) or not isinstance(old, (int, float)):
        raise ParameterError(f"{path} is not settable")
    try:
        new = type(old)(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{path}: expected {type(old).__name__}, got {value!r}") from None
    if isinstance(old, int) and new != value:
        raise ParameterError(f"{path}: expected an integer, got {value!r}")
    return new


def set_path(tree, path: str, value):
    """A copy of ``tree`` with the value at ``path`` replaced (validated)."""
    get_path(tree, path)  # raises a named error for an unknown path

    def rec(node, parts):
        key, rest = parts[0], parts[1:]
        child = _child(node, key)
        new = rec(child, rest) if rest else _coerce(path, child, value)
        if isinstance(node, dict):
            return {**node, key: new}
        return dataclasses.replace(node, **{key: new})

    return rec(tree, path.split("."))


def parse_assignment(text: str) -> tuple[str, object]:
    """Parse ``PATH=VALUE`` (VALUE in TOML syntax: 1e9, [0.1, 0.2], true)."""
    if "=" not in text:
        raise ParameterError(f"--set expects PATH=VALUE, got {text!r}")
    path, raw = (s.strip() for s in text.split("=", 1))
    if not path or not raw:
        raise ParameterError(f"--set expects PATH=VALUE, got {text!r}")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        raise ParameterError(f"--set {path}: cannot parse value {raw!r}") from None
    return path, value


def provenance(rig: Rig, path: str) -> str:
    field = path.rsplit(".", 1)[-1]
    entry = RIGS.get(rig.name)
    table = entry.provenance if entry is not None else {}
    if path in table:
        return table[path]
    if ".geometry." in path:
        return GEOMETRY_PROVENANCE.get(field, "[A]")
    if ".fault." in path:
        return "user fault specification (default: healthy)"
    if ".modes." in path:
        return "[A] structural mode of the sensor path (fitted or user-given)"
    if ".background." in path:
        return "[A] background source at the sensor (fitted or user-given)"
    if path.startswith("meshes.") and field in (
        "spall_depth",
        "crack_ratio",
        "fault_tooth",
        "spall_start",
        "spall_end",
        "ste_amplitude",
    ):
        return "user gear-fault / transmission-error input (default: none)"
    return "[A]"


def _fmt(value) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    arr = np.asarray(value)
    if arr.ndim:
        return "[" + ", ".join(_fmt(v) for v in arr.tolist()) + "]"
    v = arr.item()
    return repr(v) if isinstance(v, (int, float)) else f'"{v}"'


def to_toml(rig: Rig, *, only=None) -> str:
    """The parameter tree as TOML, each value commented with unit and provenance.

    Args:
        only: dotted paths to keep (e.g. `fittable_paths(rig)`); default all.
    """
    lines = [
        f"# jaxgear parameters, rig {rig.name!r}; SI units. Tags: [S] stated in a source,",
        "# [D] derived from [S], [A] assumed (see ../shared/reference/MODEL.md).",
        f"# sensor DOF: {rig.sensor}",
        f'rig = "{rig.name}"',
    ]
    table = None
    for path, value in flatten(rig):
        head, _, field = path.rpartition(".")
        if only is not None and path not in only:
            continue
        if head != table:
            lines += ["", f"[{head}]"]
            table = head
        unit = UNITS.get(field, "-")
        lines.append(f"{field} = {_fmt(value)}  # {unit}; {provenance(rig, path)}")
    return "\n".join(lines) + "\n"


def with_modes(rig: Rig, block: str, modes: dict[str, SensorMode]) -> Rig:
    """A copy of ``rig`` whose bearing ``block`` has the sensor ``modes`` (by name;
    they replace the block's modes; ``{}`` removes them)."""
    if block not in rig.blocks:
        raise ParameterError(f"no bearing block {block!r}; blocks: {', '.join(rig.blocks)}")
    for name, mode in modes.items():
        validate_mode(f"blocks.{block}.modes.{name}", mode)
    return eqx.tree_at(lambda r: r.blocks[block].modes, rig, dict(sorted(modes.items())))


def with_background(rig: Rig, block: str, terms: dict[str, BackgroundTerm]) -> Rig:
    """A copy of ``rig`` whose bearing ``block`` has the background ``terms`` at its
    sensor (by name; they replace the block's terms; ``{}`` removes them)."""
    if block not in rig.blocks:
        raise ParameterError(f"no bearing block {block!r}; blocks: {', '.join(rig.blocks)}")
    for name, term in terms.items():
        if not isinstance(term, BackgroundTerm):
            raise ParameterError(
                f"blocks.{block}.background.{name} must be a jaxgear.BackgroundTerm, got "
                f"{type(term).__name__}"
            )
        validate_background(f"blocks.{block}.background.{name}", term)
    return eqx.tree_at(lambda r: r.blocks[block].background, rig, dict(sorted(terms.items())))


#: The named sets of a block that a config can add to (structure: a name decides the
#: parameter paths): field -> (placeholder entry, setter).
_NAMED_SETS = {
    "modes": (lambda: SensorMode(freq_hz=1.0), with_modes),
    "background": (lambda: BackgroundTerm(freq_hz=1.0), with_background),
}


def _add_modes(rig: Rig, data: dict) -> Rig:
    """The sensor modes and background terms a config names that ``rig`` lacks, added
    (a mode is structure: its name decides the parameter paths; its values are then set
    as any other). A config whose modes of a block share no name with ``rig``'s is
    another mode set (a refit, e.g. ``m01..m12`` over a rig's ``m1..m3``): it replaces
    them; one that names some of them edits those and adds the rest. Background terms
    follow the same rule."""
    for block, table in (data.get("blocks") or {}).items():
        for field, (placeholder, setter) in _NAMED_SETS.items():
            new = (table.get(field) or {}) if isinstance(table, dict) else {}
            if block not in rig.blocks or not isinstance(new, dict) or not new:
                continue  # set_path reports the unknown path
            have = getattr(rig.blocks[block], field)
            missing = {n: placeholder() for n in new if n not in have}
            if missing:
                kept = have if set(new) & set(have) else {}
                rig = setter(rig, block, {**kept, **missing})
    return rig


def load_config(text: str, base: Rig | None = None) -> Rig:
    """A rig from TOML text (``to_toml`` format): the named rig (default ``unsw``, as
    everywhere else) with its values set."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"config is not valid TOML: {e}") from None
    name = data.pop("rig", None)
    same = base is not None and name in (None, base.name)
    rig = base if same else builtin_rig(name or DEFAULT_RIG)
    rig = _add_modes(rig, data)
    for path, value in flatten(data, settable=False):  # set_path rejects what is not settable
        rig = set_path(rig, path, value)
    return rig


def with_fault(rig: Rig, block: str, fault: LocalizedFault) -> Rig:
    """A copy of ``rig`` whose bearing ``block`` carries ``fault`` (a `LocalizedFault`,
    from `jaxgear.fault`)."""
    if block not in rig.blocks:
        raise ParameterError(f"no bearing block {block!r}; blocks: {', '.join(rig.blocks)}")
    if not isinstance(fault, LocalizedFault):
        raise ParameterError(
            f"fault must be a LocalizedFault, e.g. jaxgear.fault('outer', 0.18e-3); got "
            f"{type(fault).__name__} {fault!r}"
        )
    return eqx.tree_at(lambda r: r.blocks[block].fault, rig, fault)


def to_dict(tree) -> dict:
    """The parameter tree as nested plain-Python dicts (JSON-serialisable)."""
    out: dict = {}
    for path, value in flatten(tree):
        node = out
        *heads, last = path.split(".")
        for h in heads:
            node = node.setdefault(h, {})
        arr = np.asarray(value)
        node[last] = arr.tolist() if arr.ndim else arr.item()
    return out
