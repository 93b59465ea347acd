"""Spur-gear mesh element: time-varying, load-dependent stiffness and tooth faults.

The mesh stiffness k_m(theta, W) is tabulated by the potential-energy method
(``_mesh_stiffness.py``) over one mesh period and a grid of transmitted loads, and
evaluated with a periodic cubic spline in angle (coefficients from
``scipy.interpolate.CubicSpline``, evaluated in JAX) and linear interpolation in
log-load, as the original's look-up table with cubic-spline interpolation (seed s4).

Mesh deflection along the line of action (y):
``delta = rb1 theta1 - rb2 theta2 + y1 - y2 - e(theta)``, with e the static
transmission error input. Force F = k_m d_+(delta) + c_m delta' H(delta), smooth
(loss of contact allowed); the pinion gets -F along y and torque -rb1 F, the gear +F
and +rb2 F (Endo & Sawalhi, MODEL.md s2).

Tooth faults on pinion tooth ``fault_tooth``: a spall lowers that tooth's profile by
``spall_depth`` over a fraction [spall_start, spall_end] of its path of contact (its
pair loses that much deflection); a root crack removes ``crack_ratio`` of that
tooth pair's stiffness over its whole mesh cycle. Both are runtime values.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import scipy.interpolate
from jaxtyping import Array, Float

from .contact import smooth_positive_eps
from .faults import profile
from .mesh_stiffness import contact_ratio, gear_geometry, mesh_table, pair_stiffness


def _arr(x):
    return jnp.asarray(x, dtype=float)


class MeshTable(eqx.Module):
    """Spline coefficients of k_m over mesh angle, per load, and one pair's stiffness."""

    coef: Float[Array, "loads 4 angles"]  # periodic cubic pieces, highest power first
    log_loads: Float[Array, " loads"]
    pair_s: Float[Array, " s"]  # path positions [m]
    pair_k: Float[Array, "loads s"]  # one pair's stiffness [N/m]
    step: float = eqx.field(static=True)  # angle grid step [rad]
    n_angle: int = eqx.field(static=True)


def build_table(z1, z2, module, pressure_angle, width, loads) -> MeshTable:
    """Tabulate and fit the mesh stiffness (numpy/scipy, once; cached by geometry)."""
    theta, total, eps = mesh_table(z1, z2, module, pressure_angle, width, tuple(loads))
    period = 2 * math.pi / z1
    grid = np.append(theta, period)
    coef = []
    for row in total:
        cs = scipy.interpolate.CubicSpline(grid, np.append(row, row[0]), bc_type="periodic")
        coef.append(cs.c)  # shape (4, n_angle)
    pb = 2 * math.pi * gear_geometry(z1, module, pressure_angle)["r_base"] / z1
    s = np.linspace(0.0, eps * pb, 33)
    pair = [
        [pair_stiffness(si, w / 1.5, z1, z2, module, pressure_angle, width) for si in s]
        for w in loads
    ]
    return MeshTable(
        coef=jnp.asarray(np.array(coef)),
        log_loads=jnp.asarray(np.log(np.asarray(loads, dtype=float))),
        pair_s=jnp.asarray(s),
        pair_k=jnp.asarray(np.array(pair)),
        step=period / len(theta),
        n_angle=len(theta),
    )


def _load_weights(table: MeshTable, load):
    """Linear interpolation weights in log-load, clamped to the table."""
    x = jnp.clip(jnp.log(jnp.maximum(load, 1.0)), table.log_loads[0], table.log_loads[-1])
    i = jnp.clip(jnp.searchsorted(table.log_loads, x) - 1, 0, table.log_loads.shape[0] - 2)
    w = (x - table.log_loads[i]) / (table.log_loads[i + 1] - table.log_loads[i])
    return i, w


def _at_load(table: MeshTable, rows, load):
    """``rows`` (leading axis: the table's loads) interpolated at ``load`` [N]."""
    i, w = _load_weights(table, load)
    return (1.0 - w) * rows[i] + w * rows[i + 1]


def _spline(coef, step: float, n_angle: int, angle):
    """The periodic cubic spline with coefficients ``coef`` (4, n_angle) at ``angle``."""
    u = jnp.mod(angle, step * n_angle) / step
    j = jnp.clip(jnp.floor(u).astype(int), 0, n_angle - 1)
    x = (u - j.astype(u.dtype)) * step
    c = coef[:, j]
    return ((c[0] * x + c[1]) * x + c[2]) * x + c[3]


def _uniform_interp(s, length, row):
    """Linear interpolation of ``row`` on the uniform grid 0..length at s; 0 outside."""
    n = row.shape[-1]
    u = s * ((n - 1) / length)
    j = jnp.clip(jnp.floor(u).astype(int), 0, n - 2)
    w = u - j.astype(u.dtype)
    inside = (s >= 0.0) & (s <= length)
    return jnp.where(inside, (1.0 - w) * row[j] + w * row[j + 1], 0.0)


def mesh_stiffness(table: MeshTable, angle, load):
    """k_m [N/m] at pinion angle ``angle`` [rad] (periodic) and mesh load [N]."""
    return _spline(_at_load(table, table.coef, load), table.step, table.n_angle, angle)


def pair_stiffness_at(table: MeshTable, s, load):
    """One tooth pair's stiffness [N/m] at path position s [m] (0 outside contact)."""
    return _uniform_interp(s, table.pair_s[-1], _at_load(table, table.pair_k, load))


class GearMesh(eqx.Module):
    """A spur-gear mesh between pinion and gear DOFs.

    Attributes (static): z1, z2 teeth; DOF names of pinion/gear rotation and
    line-of-action translation. Runtime: damping, sharpness, nominal load, STE and
    tooth-fault parameters (SI).
    """

    z1: int = eqx.field(static=True)
    z2: int = eqx.field(static=True)
    module: float = eqx.field(static=True)
    pressure_angle: float = eqx.field(static=True)
    width: float = eqx.field(static=True)
    pinion_rot: str = eqx.field(static=True)
    gear_rot: str = eqx.field(static=True)
    pinion_y: str = eqx.field(static=True)
    gear_y: str = eqx.field(static=True)
    table: MeshTable
    damping: Float[Array, ""] = eqx.field(converter=_arr)
    sharpness: Float[Array, ""] = eqx.field(converter=_arr, default=1e9)
    ste_amplitude: Float[Array, ""] = eqx.field(converter=_arr, default=0.0)
    fault_tooth: Float[Array, ""] = eqx.field(converter=_arr, default=0.0)
    spall_depth: Float[Array, ""] = eqx.field(converter=_arr, default=0.0)
    spall_start: Float[Array, ""] = eqx.field(converter=_arr, default=0.3)
    spall_end: Float[Array, ""] = eqx.field(converter=_arr, default=0.6)
    crack_ratio: Float[Array, ""] = eqx.field(converter=_arr, default=0.0)

    @property
    def base_radii(self):
        g1 = gear_geometry(self.z1, self.module, self.pressure_angle)
        g2 = gear_geometry(self.z2, self.module, self.pressure_angle)
        return g1["r_base"], g2["r_base"]

    @property
    def contact_ratio(self) -> float:
        return contact_ratio(self.z1, self.z2, self.module, self.pressure_angle)


class MeshConstants(eqx.Module):
    """A mesh at its (constant) load, in the form the time loop reads it: the
    stiffness spline and the tooth-pair stiffness interpolated at the load once, the
    spall profile's centre and half-width, 1/sharpness. Built by `mesh_constants`."""

    coef: Float[Array, "4 angles"]  # k_m spline at the load
    pair_k: Float[Array, " s"]  # one pair's stiffness at the load, on a uniform path grid
    path_length: Float[Array, ""]  # length of one pair's path of contact [m]
    eps: Float[Array, ""]  # 1 / sharpness [m]
    damping: Float[Array, ""]
    ste_amplitude: Float[Array, ""]
    fault_tooth: Float[Array, ""]
    spall_depth: Float[Array, ""]
    spall_mid: Float[Array, ""]
    spall_half: Float[Array, ""]
    crack_ratio: Float[Array, ""]
    step: float = eqx.field(static=True)
    n_angle: int = eqx.field(static=True)
    z1: int = eqx.field(static=True)
    rb1: float = eqx.field(static=True)
    n_pairs: int = eqx.field(static=True)  # tooth pairs that can be in contact at once


def mesh_constants(mesh: GearMesh, load) -> MeshConstants:
    """Precompute ``mesh`` at mesh load ``load`` [N] (constant over a run)."""
    t = mesh.table
    return MeshConstants(
        coef=_at_load(t, t.coef, load),
        pair_k=_at_load(t, t.pair_k, load),
        path_length=t.pair_s[-1],
        eps=1.0 / mesh.sharpness,
        damping=mesh.damping,
        ste_amplitude=mesh.ste_amplitude,
        fault_tooth=jnp.round(mesh.fault_tooth),
        spall_depth=mesh.spall_depth,
        spall_mid=0.5 * (mesh.spall_start + mesh.spall_end),
        spall_half=0.5 * (mesh.spall_end - mesh.spall_start),
        crack_ratio=mesh.crack_ratio,
        step=t.step,
        n_angle=t.n_angle,
        z1=mesh.z1,
        rb1=float(mesh.base_radii[0]),
        n_pairs=int(math.ceil(mesh.contact_ratio)) + 1,
    )


def mesh_force_at(mc: MeshConstants, angle, delta, delta_dot, tooth_faults: bool = True):
    """Line-of-action mesh force [N] at nominal pinion angle ``angle`` [rad].

    ``tooth_faults=False`` (static) leaves the spall and crack out (the static
    equilibrium, before any fault is met).
    """
    period = 2 * math.pi / mc.z1
    delta = delta - mc.ste_amplitude * jnp.sin(mc.z1 * angle)  # STE input
    d_plus = smooth_positive_eps(delta, mc.eps)
    force = _spline(mc.coef, mc.step, mc.n_angle, angle) * d_plus
    if tooth_faults:
        # the faulty pinion tooth: which pair (p = 0, 1, 2 from the newest) carries it
        n_mesh = jnp.floor(angle / period)
        p = jnp.arange(mc.n_pairs).astype(d_plus.dtype)
        s = mc.rb1 * (angle - n_mesh * period) + p * (mc.rb1 * period)
        on = (jnp.mod(n_mesh - p, mc.z1) == mc.fault_tooth).astype(d_plus.dtype)
        kp = _uniform_interp(s, mc.path_length, mc.pair_k)
        # gradual spall profile over its fraction of the path of contact
        spall = profile(s / mc.path_length - mc.spall_mid, mc.spall_half, 0.5)
        lost = mc.crack_ratio * kp * d_plus + kp * (
            d_plus - smooth_positive_eps(delta - mc.spall_depth * spall, mc.eps)
        )
        force = force - jnp.sum(on * lost)
    # smooth Heaviside for the damping: d(d_+)/d(delta)
    gate = 0.5 * (1.0 + delta / jnp.sqrt(delta * delta + mc.eps * mc.eps))
    return force + mc.damping * delta_dot * gate


def mesh_force(mesh: GearMesh, angle, delta, delta_dot, load):
    """Line-of-action mesh force [N] at nominal pinion angle ``angle`` [rad] and mesh
    load ``load`` [N] (the element law; the time loop uses `mesh_force_at`)."""
    return mesh_force_at(mesh_constants(mesh, load), angle, delta, delta_dot)
