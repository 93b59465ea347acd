"""Rig assembly: the DOF table and M, K, C from a rig's components, and its forces.

A `Rig` is an equinox pytree: structure (which components, DOF names, sensor) is
static, every number is a runtime array. `dof_table` and `assemble` turn the component
graph into a DOF table and matrices; ``_model.py`` adds the nonlinear contacts.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._errors import ParameterError
from .._physics.faults import validate_fault
from .._physics.geometry import check_value, validate_geometry
from .._physics.mesh import GearMesh
from .._physics.sensor import validate_background, validate_mode
from .._physics.speed import SpeedProfile, constant_profile, validate_profile
from .components import Dof, PedestalBlock, PointMass, Spring


def _arr(x):
    return jnp.asarray(x, dtype=float)


def _sorted(d: dict) -> dict:
    """Components by name in sorted order: the canonical order of a rig's DOFs and
    blocks. JAX flattens dicts in sorted key order, so every tree operation
    (`with_fault`, `eqx.tree_at`, vmap) gives back this same order."""
    return dict(sorted(d.items()))


class Operating(eqx.Module):
    """Operating point.

    Attributes:
        shaft_hz: reference shaft speed [Hz]; with a varying ``speed`` profile, the
            speed its factors multiply (the speed at its first knot).
        gravity: gravitational acceleration along -y [m/s^2].
        cage_angle0: cage angle phi_0 at t = 0 [rad] (eq 4).
        load_torque: torque of the load on the output shaft [N m] (gear rigs).
        force_psd: one-sided PSD of the broadband random force at each bearing
            [N^2/Hz] (`jaxgear._excitation`; [A], off by default).
        force_band: its bandwidth [Hz] (static; 0, the default, removes it).
        speed: the speed over time as a multiple of shaft_hz (`SpeedProfile`;
            constant by default). Last field, so that TOML keeps ``[operating]`` whole.
    """

    shaft_hz: Float[Array, ""] = eqx.field(converter=_arr)
    gravity: Float[Array, ""] = eqx.field(converter=_arr, default=9.81)
    cage_angle0: Float[Array, ""] = eqx.field(converter=_arr, default=0.0)
    load_torque: Float[Array, ""] = eqx.field(converter=_arr, default=0.0)
    force_psd: Float[Array, ""] = eqx.field(converter=_arr, default=0.0)
    force_band: float = eqx.field(static=True, default=0.0)
    speed: SpeedProfile = eqx.field(default_factory=constant_profile)


class Rig(eqx.Module):
    """A rig: bearing-pedestal blocks, extra masses, linear links, operating point.

    Attributes:
        name: rig name (static).
        blocks: bearing-pedestal blocks by name.
        masses: extra DOFs by name (e.g. torsional inertias).
        links: linear spring-dampers between any DOFs, by name.
        operating: `Operating`.
        sensor: DOF whose acceleration is the primary output (static).
        meshes: gear meshes by name (`GearMesh`).
        torque_dofs: (DOF, factor) pairs: a constant torque factor * load_torque acts
            on each (motor drive and load), static.
    """

    name: str = eqx.field(static=True)
    blocks: dict[str, PedestalBlock] = eqx.field(converter=_sorted)
    masses: dict[str, PointMass] = eqx.field(converter=_sorted)
    links: dict[str, Spring] = eqx.field(converter=_sorted)
    operating: Operating
    sensor: str = eqx.field(static=True)
    meshes: dict[str, GearMesh] = eqx.field(default_factory=dict, converter=_sorted)
    torque_dofs: tuple[tuple[str, float], ...] = eqx.field(static=True, default=())


def dof_table(rig: Rig) -> list[Dof]:
    """The rig's DOFs in state order: blocks, then extra masses, each by sorted name
    (the same before and after any tree operation)."""
    dofs = [d for name, b in rig.blocks.items() for d in b.dofs(name)]
    dofs += [m.dof for m in rig.masses.values()]
    return dofs


def dof_index(rig: Rig) -> dict[str, int]:
    return {d.name: i for i, d in enumerate(dof_table(rig))}


def all_springs(rig: Rig) -> list[Spring]:
    springs = [s for name, b in rig.blocks.items() for s in b.springs(name)]
    return springs + list(rig.links.values())


class LinearSystem(eqx.Module):
    """Assembled linear part: M (diagonal), K, C and constant forces."""

    mass: Float[Array, " dof"]
    k: Float[Array, "dof dof"]
    c: Float[Array, "dof dof"]
    f_static: Float[Array, " dof"]


def assemble(rig: Rig) -> LinearSystem:
    """Mass vector, K and C matrices and constant loads (gravity included)."""
    table, index = dof_table(rig), dof_index(rig)
    n = len(table)
    mass = jnp.stack(
        [jnp.asarray(m, dtype=float) for b in rig.blocks.values() for m in b.masses()]
        + [m.mass for m in rig.masses.values()]
    )
    load = jnp.stack(
        [jnp.asarray(f, dtype=float) for b in rig.blocks.values() for f in b.loads()]
        + [m.load for m in rig.masses.values()]
    )
    vertical = jnp.array([d.vertical for d in table], dtype=float)
    # each spring's element matrix [[1, -1], [-1, 1]] between a and b (b = ground: [[1]])
    # is b b^T with b = e_a - e_b: K = B^T diag(k) B with B a constant of the structure
    # (one product instead of a scatter per spring: XLA compiles it in a fraction)
    springs = all_springs(rig)
    inc = np.zeros((len(springs), n))
    for i, s in enumerate(springs):
        inc[i, index[s.a]] = 1.0
        if s.b is not None:
            inc[i, index[s.b]] = -1.0
    inc = jnp.asarray(inc)
    kv = jnp.stack([jnp.asarray(s.k, dtype=float) for s in springs])
    cv = jnp.stack([jnp.asarray(s.c, dtype=float) for s in springs])
    k = inc.T @ (kv[:, None] * inc)
    c = inc.T @ (cv[:, None] * inc)
    f_static = load - mass * vertical * rig.operating.gravity
    for dof, factor in rig.torque_dofs:
        f_static = f_static.at[index[dof]].add(factor * rig.operating.load_torque)
    return LinearSystem(mass=mass, k=k, c=c, f_static=f_static)


def validate_rig(rig: Rig) -> None:
    """Check every concrete parameter; raises `ParameterError` naming it."""
    names = [d.name for d in dof_table(rig)]
    if len(set(names)) != len(names):
        raise ParameterError("duplicate DOF names in rig")
    if rig.sensor not in names:
        raise ParameterError(f"sensor {rig.sensor!r} is not a DOF of rig {rig.name!r}")
    check_value("operating.shaft_hz", rig.operating.shaft_hz, positive=True)
    validate_profile(rig.operating.speed)
    if rig.meshes:  # unloaded, the gears' relative rotation is indeterminate; the mesh
        # force acts on one flank (mesh_force_at), so a reversed torque separates the teeth
        check_value("operating.load_torque (a geared rig needs a load on its meshes' "
                    "driven flank: the other flank is not modelled)",
                    rig.operating.load_torque, positive=True)  # fmt: skip
    check_value("operating.gravity", rig.operating.gravity)
    check_value("operating.force_psd", rig.operating.force_psd, nonneg=True)
    band = rig.operating.force_band
    if not (isinstance(band, (int, float)) and math.isfinite(band) and band >= 0):
        raise ParameterError(f"operating.force_band must be >= 0 [Hz], got {band!r}")
    for name, b in rig.blocks.items():
        validate_geometry(b.geometry)
        validate_fault(b.fault, b.geometry, f"blocks.{name}.fault")
        for field in ("shaft_mass", "ped_mass", "res_mass", "sharpness", "res_k"):
            check_value(f"blocks.{name}.{field}", getattr(b, field), positive=True)
        for field in ("ped_kx", "ped_ky", "ped_cx", "ped_cy", "res_c", "bear_c"):
            check_value(f"blocks.{name}.{field}", getattr(b, field), nonneg=True)
        check_value(f"blocks.{name}.slip_fraction", b.slip_fraction, nonneg=True)
        check_value(f"blocks.{name}.speed_ratio", b.speed_ratio, positive=True)
        for mode_name, mode in b.modes.items():
            validate_mode(f"blocks.{name}.modes.{mode_name}", mode)
        for term_name, term in b.background.items():
            validate_background(f"blocks.{name}.background.{term_name}", term)
    for name, m in rig.masses.items():
        check_value(f"masses.{name}.mass", m.mass, positive=True)
    for name, s in rig.links.items():
        if s.a not in names or (s.b is not None and s.b not in names):
            raise ParameterError(f"links.{name} joins unknown DOFs {s.a!r}, {s.b!r}")
        check_value(f"links.{name}.k", s.k, nonneg=True)
        check_value(f"links.{name}.c", s.c, nonneg=True)
    _check_finite_leaves(rig)


def _check_finite_leaves(rig: Rig) -> None:
    """Every concrete floating-point parameter of ``rig`` is finite, also those the
    checks above do not name (a static load, a preload; or one this rig does not use,
    which would be written to its outputs as a NaN)."""
    import jax

    for path, leaf in jax.tree_util.tree_flatten_with_path(rig)[0]:
        try:
            v = np.asarray(leaf)
        except Exception:  # a tracer under jit/vmap: validation happens before tracing
            continue
        if v.dtype.kind in "fc" and not np.all(np.isfinite(v)):
            name = ".".join(str(getattr(k, "name", getattr(k, "key", k))) for k in path)
            raise ParameterError(f"{name} must be finite, got {v}")


def resonance_hz(block: PedestalBlock):
    """Natural frequency of a block's sprung mass on a rigid pedestal [Hz]."""
    return jnp.sqrt(block.res_k / block.res_mass) / (2.0 * jnp.pi)


def sensor_block(rig: Rig) -> str:
    """Name of the bearing block that carries the sensor."""
    name = rig.sensor.split(".")[0]
    if name not in rig.blocks:
        raise ParameterError(f"sensor {rig.sensor!r} is not on a bearing block")
    return name


def with_speed(rig: Rig, shaft_hz, profile: SpeedProfile) -> Rig:
    """A copy of ``rig`` at reference speed ``shaft_hz`` [Hz] with speed ``profile``
    (the pair the profile constructors return: ``with_speed(rig, *ramp(5, 15, 2))``)."""
    op = eqx.tree_at(lambda o: (o.shaft_hz, o.speed), rig.operating, (_arr(shaft_hz), profile))
    return eqx.tree_at(lambda r: r.operating, rig, op)
