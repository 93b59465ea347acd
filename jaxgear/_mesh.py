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

from ._contact import smooth_positive
from ._faults import profile
from ._mesh_stiffness import contact_ratio, gear_geometry, mesh_table, pair_stiffness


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


def mesh_stiffness(table: MeshTable, angle, load):
    """k_m [N/m] at pinion angle ``angle`` [rad] (periodic) and mesh load [N]."""
    u = jnp.mod(angle, table.step * table.n_angle) / table.step
    j = jnp.clip(jnp.floor(u).astype(int), 0, table.n_angle - 1)
    x = (u - j.astype(u.dtype)) * table.step
    c = table.coef[:, :, j]  # (loads, 4)
    k_rows = ((c[:, 0] * x + c[:, 1]) * x + c[:, 2]) * x + c[:, 3]
    i, w = _load_weights(table, load)
    return (1.0 - w) * k_rows[i] + w * k_rows[i + 1]


def pair_stiffness_at(table: MeshTable, s, load):
    """One tooth pair's stiffness [N/m] at path position s [m] (0 outside contact)."""
    i, w = _load_weights(table, load)
    row = (1.0 - w) * table.pair_k[i] + w * table.pair_k[i + 1]
    inside = (s >= 0.0) & (s <= table.pair_s[-1])
    return jnp.where(inside, jnp.interp(s, table.pair_s, row), 0.0)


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


def mesh_force(mesh: GearMesh, angle, delta, delta_dot, load):
    """Line-of-action mesh force [N] at nominal pinion angle ``angle`` [rad]."""
    rb1, _ = mesh.base_radii
    period = 2 * math.pi / mesh.z1
    delta = delta - mesh.ste_amplitude * jnp.sin(mesh.z1 * angle)  # STE input
    d_plus = smooth_positive(delta, mesh.sharpness)
    k = mesh_stiffness(mesh.table, angle, load)
    force = k * d_plus
    # the faulty pinion tooth: which pair (k = 0, 1, 2 from the newest) carries it
    n_mesh = jnp.floor(angle / period)
    s_new = rb1 * (angle - n_mesh * period)
    pb = rb1 * period
    length = mesh.table.pair_s[-1]
    for p in range(int(math.ceil(mesh.contact_ratio)) + 1):
        tooth = jnp.mod(n_mesh - p, mesh.z1)
        on = (tooth == jnp.round(mesh.fault_tooth)).astype(d_plus.dtype)
        s = s_new + p * pb
        kp = pair_stiffness_at(mesh.table, s, load)
        # gradual spall profile over its fraction of the path of contact
        mid, half = (
            0.5 * (mesh.spall_start + mesh.spall_end),
            0.5 * (mesh.spall_end - mesh.spall_start),
        )
        spall = profile(s / length - mid, half, 0.5)
        lost = mesh.crack_ratio * kp * d_plus + kp * (
            d_plus - smooth_positive(delta - mesh.spall_depth * spall, mesh.sharpness)
        )
        force = force - on * lost
    # smooth Heaviside for the damping: d(d_+)/d(delta)
    eps = 1.0 / mesh.sharpness
    gate = 0.5 * (1.0 + delta / jnp.sqrt(delta * delta + eps * eps))
    return force + mesh.damping * delta_dot * gate
