"""Components a rig is assembled from: DOFs, springs, masses, bearing-pedestal blocks.

Every component names the degrees of freedom it touches. A rig (see ``_rig.py``) is a
collection of components; its DOF table and its mass, stiffness and damping matrices
are assembled from them, so a different layout is a change of data, not of code.
"""

from __future__ import annotations

from typing import ClassVar, NamedTuple

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._physics.faults import LocalizedFault, fault
from .._physics.geometry import BearingGeometry
from .._physics.sensor import BackgroundTerm, SensorMode


def _arr(x):
    return jnp.asarray(x, dtype=float)


class Dof(NamedTuple):
    """One degree of freedom: name, unit, meaning, and whether its weight loads the model.

    ``vertical``: a translation along +y (up) whose weight m g acts along -y through the
    model's springs and contacts. Rotor DOFs (shafts, gears, rotors) have it. A bearing
    housing (pedestal) and its sprung mass do not: a housing is aligned with the shaft
    at assembly, under its own weight, so its weight goes to ground through its mount
    and only the rotor's weight and the external loads pass through the bearing. With
    the housing's weight on its mount spring instead, the static load sharing would
    depend on the mount's stiffness, which is a dynamic (fitted) quantity: a soft
    fitted mount (CWRU drive end, 2e6 N/m) let the housing hang on the rotor and put
    the load zone at 12 o'clock, where an outer-race fault at 6 o'clock then made no
    fault line at all.
    """

    name: str
    unit: str
    meaning: str
    vertical: bool = False  # weight m g acts along -y through the model (rotor DOFs)


class Spring(eqx.Module):
    """Linear spring-damper between DOF ``a`` and DOF ``b`` (``b=None``: ground),
    relaxed at q = 0 (zero rest length).

    Attributes:
        k: stiffness [N/m or N m/rad].
        c: viscous damping [N s/m or N m s/rad].
        stress_free: class flag, False here; True on `StressFreeSpring`.
    """

    a: str = eqx.field(static=True)
    b: str | None = eqx.field(static=True)
    k: Float[Array, ""] = eqx.field(converter=_arr)
    c: Float[Array, ""] = eqx.field(converter=_arr)
    # a class attribute, not a field: the flag is structure (static), and a field
    # would be listed, written to TOML and read back as a parameter
    stress_free: ClassVar[bool] = False


class StressFreeSpring(Spring):
    """A `Spring` relaxed at the rig's mean static state instead of at q = 0.

    Its rest elongation is the mean of q_a - q_b over the balls' positions in the
    equilibrium without the stress-free springs (`build_model`, ``_model/statics.py``),
    so it carries no static load and only resists motion about that state. A rotor on
    two bearings is statically determinate: its shaft link is stress-free
    (``rigs/_common.py`` `shaft_links`).
    """

    stress_free: ClassVar[bool] = True


class PointMass(eqx.Module):
    """An extra DOF with its mass or inertia, and a constant external force on it."""

    dof: Dof = eqx.field(static=True)
    mass: Float[Array, ""] = eqx.field(converter=_arr)
    load: Float[Array, ""] = eqx.field(converter=_arr, default=0.0)


class PedestalBlock(eqx.Module):
    """The 5-DOF bearing-pedestal block (MODEL.md s2; seed Fig. 1).

    DOFs: shaft x_s, y_s (the inner race), pedestal x_p, y_p (the outer race), and a
    sprung mass y_r on the pedestal carrying the high-frequency bearing resonance;
    the accelerometer reads the sprung mass. The ball contacts (eqs 1-3) act between
    shaft and pedestal; the pedestal is held to ground by springs.

    Attributes (all runtime arrays, SI):
        geometry: the bearing, `BearingGeometry`.
        fault: its localized faults, `LocalizedFault`.
        shaft_mass: shaft mass lumped at this bearing [kg].
        ped_mass: pedestal (housing) mass [kg].
        ped_kx, ped_ky, ped_cx, ped_cy: pedestal-to-ground stiffness [N/m] and
            damping [N s/m].
        res_mass, res_k, res_c: sprung mass [kg], its stiffness [N/m] and damping
            [N s/m] to the pedestal.
        bear_c: viscous damping between shaft and pedestal (lubricant film) [N s/m].
        slip_fraction: random slip phi_slip / ball spacing (eq 4).
        sharpness: contact-switch sharpness [1/m] (see ``_contact.py``).
        load_x, load_y: constant external force on the shaft node [N].
        speed_ratio: inner-race speed / rig reference shaft speed.
        modes: structural modes between the pedestal and the accelerometer, by name
            (`SensorMode`, ``_physics/sensor.py``): the sensor on this block's sprung
            mass reads them too. None by default (the seed's single resonance).
        background: random sources this block's accelerometer reads besides the
            bearing, by name (`BackgroundTerm`, ``_physics/sensor.py``): band-limited
            noise added to its sensor channel. Empty by default.
    """

    geometry: BearingGeometry
    fault: LocalizedFault
    shaft_mass: Float[Array, ""] = eqx.field(converter=_arr)
    ped_mass: Float[Array, ""] = eqx.field(converter=_arr)
    ped_kx: Float[Array, ""] = eqx.field(converter=_arr)
    ped_ky: Float[Array, ""] = eqx.field(converter=_arr)
    ped_cx: Float[Array, ""] = eqx.field(converter=_arr)
    ped_cy: Float[Array, ""] = eqx.field(converter=_arr)
    res_mass: Float[Array, ""] = eqx.field(converter=_arr)
    res_k: Float[Array, ""] = eqx.field(converter=_arr)
    res_c: Float[Array, ""] = eqx.field(converter=_arr)
    bear_c: Float[Array, ""] = eqx.field(converter=_arr)
    slip_fraction: Float[Array, ""] = eqx.field(converter=_arr, default=0.015)
    sharpness: Float[Array, ""] = eqx.field(converter=_arr, default=1e9)
    load_x: Float[Array, ""] = eqx.field(converter=_arr, default=0.0)
    load_y: Float[Array, ""] = eqx.field(converter=_arr, default=0.0)
    speed_ratio: Float[Array, ""] = eqx.field(converter=_arr, default=1.0)
    modes: dict[str, SensorMode] = eqx.field(
        default_factory=dict, converter=lambda d: dict(sorted(d.items()))
    )
    background: dict[str, BackgroundTerm] = eqx.field(
        default_factory=dict, converter=lambda d: dict(sorted(d.items()))
    )

    def dofs(self, name: str) -> list[Dof]:
        """The block's DOF table, names prefixed by the block name."""
        return [
            Dof(f"{name}.shaft_x", "m", f"shaft (inner race) at bearing {name}, x"),
            Dof(f"{name}.shaft_y", "m", f"shaft (inner race) at bearing {name}, y", True),
            Dof(f"{name}.ped_x", "m", f"pedestal (outer race) of bearing {name}, x"),
            # the housing's weight and its sprung mass's are carried by the mount: see
            # `Dof.vertical`
            Dof(f"{name}.ped_y", "m", f"pedestal (outer race) of bearing {name}, y"),
            Dof(f"{name}.res_y", "m", f"sprung mass (bearing resonance) on {name}, y"),
        ]

    @staticmethod
    def contact_dofs(name: str) -> tuple[tuple[str, str], tuple[str, str]]:
        """The (shaft, pedestal) DOF names of block ``name`` in x and in y: the two
        sides of its ball contacts, whose difference is the inner race's displacement
        in the outer race (the naming rule of `dofs`, in one place)."""
        return (f"{name}.shaft_x", f"{name}.ped_x"), (f"{name}.shaft_y", f"{name}.ped_y")

    def masses(self) -> list:
        return [self.shaft_mass, self.shaft_mass, self.ped_mass, self.ped_mass, self.res_mass]

    def loads(self) -> list:
        return [self.load_x, self.load_y, 0.0, 0.0, 0.0]

    def springs(self, name: str) -> list[Spring]:
        s, p, r = f"{name}.shaft", f"{name}.ped", f"{name}.res"
        return [
            Spring(f"{p}_x", None, self.ped_kx, self.ped_cx),
            Spring(f"{p}_y", None, self.ped_ky, self.ped_cy),
            Spring(f"{r}_y", f"{p}_y", self.res_k, self.res_c),
            # the ball contacts are stiffness (nonlinear, elsewhere); the film is damping
            Spring(f"{s}_x", f"{p}_x", 0.0, self.bear_c),
            Spring(f"{s}_y", f"{p}_y", 0.0, self.bear_c),
        ]


def pedestal_block(
    geometry: BearingGeometry,
    *,
    shaft_mass: float,
    ped_mass: float,
    ped_k: float,
    ped_zeta: float,
    res_mass: float,
    res_hz: float,
    res_zeta: float,
    bear_c: float,
    the_fault: LocalizedFault | None = None,
    **extra,
) -> PedestalBlock:
    """A block from modal-style inputs: stiffness, natural frequency and damping ratio.

    The pedestal damping is c = 2 zeta sqrt(k m); the sprung mass has
    k_r = m_r (2 pi f_r)^2 and c_r = 2 zeta_r sqrt(k_r m_r).
    """
    res_k = res_mass * (2 * jnp.pi * res_hz) ** 2
    ped_c = 2 * ped_zeta * (ped_k * ped_mass) ** 0.5
    return PedestalBlock(
        geometry=geometry,
        fault=the_fault if the_fault is not None else fault("none"),
        shaft_mass=shaft_mass,
        ped_mass=ped_mass,
        ped_kx=ped_k,
        ped_ky=ped_k,
        ped_cx=ped_c,
        ped_cy=ped_c,
        res_mass=res_mass,
        res_k=res_k,
        res_c=2 * res_zeta * jnp.sqrt(res_k * res_mass),
        bear_c=bear_c,
        **extra,
    )
