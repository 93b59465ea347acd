"""The 34-DOF UNSW spur-gear test rig (MODEL.md s1-3), assembled from components.

Torsional chain (8): motor, input coupling, input flywheel, pinion, gear, output
flywheel, output coupling, load. Gear bodies (4): pinion and gear x, y (y along the
line of action). Four 5-DOF bearing-pedestal blocks with Koyo 1205 bearings (20):
``in_a``/``in_b`` on the input shaft either side of the pinion, ``out_a``/``out_b``
on the output shaft. Casing (2): two modal coordinates, one under each shaft's
pedestals. Every value not in MODEL.md is [A] and listed in `PROVENANCE`.
"""

from __future__ import annotations

import math

from .._model.components import Dof, PointMass, Spring, pedestal_block
from .._model.rig import Operating, Rig
from .._physics.geometry import bearing
from .._physics.mesh import GearMesh, build_table

# gear geometry [A] except the tooth counts [S]
Z = 32
MODULE = 3e-3
PRESSURE_ANGLE = math.radians(20.0)
FACE_WIDTH = 20e-3
TABLE_LOADS = (100.0, 300.0, 1000.0, 3000.0, 10000.0)  # N, transmitted load grid

TORSION = [  # (DOF, inertia kg m^2 [A], meaning)
    ("motor", 0.0213, "motor rotor rotation"),
    ("coupling_in", 0.0010, "input coupling hub rotation"),
    ("flywheel_in", 0.1000, "input flywheel rotation"),
    ("pinion", 0.0013, "pinion rotation"),
    ("gear", 0.0013, "gear rotation"),
    ("flywheel_out", 0.1000, "output flywheel rotation"),
    ("coupling_out", 0.0010, "output coupling hub rotation"),
    ("load", 0.0213, "load (hydraulic motor) rotation"),
]
# torsional springs between consecutive inertias: (a, b, k N m/rad [A], c N m s/rad [A])
SHAFTS = [
    ("motor", "coupling_in", 1.0e4, 2.0),
    ("coupling_in", "flywheel_in", 2.0e3, 1.0),  # flexible coupling
    ("flywheel_in", "pinion", 5.0e4, 2.0),
    ("gear", "flywheel_out", 5.0e4, 2.0),
    ("flywheel_out", "coupling_out", 2.0e3, 1.0),  # flexible coupling
    ("coupling_out", "load", 1.0e4, 2.0),
]


def unsw_rig() -> Rig:
    """The UNSW gearbox at 10 Hz with the seed's defaults (healthy; add faults with
    `with_fault`). Sensor: the sprung mass of bearing ``out_a`` [A: the test bearing]."""
    geometry = bearing("koyo1205")
    blk = dict(
        shaft_mass=0.5,
        ped_mass=2.0,
        ped_k=5e8,
        ped_zeta=0.05,
        res_mass=1.0,
        res_hz=15000.0,
        res_zeta=0.05,
        bear_c=200.0,
    )
    blocks = {name: pedestal_block(geometry, **blk) for name in ("in_a", "in_b", "out_a", "out_b")}
    masses = {
        name: PointMass(Dof(name, "rad", meaning), inertia) for name, inertia, meaning in TORSION
    }
    gear_mass = math.pi * (MODULE * Z / 2) ** 2 * FACE_WIDTH * 7850.0  # solid steel disc [D]
    for body in ("pinion", "gear"):
        masses[f"{body}_x"] = PointMass(Dof(f"{body}_x", "m", f"{body} body, x"), gear_mass)
        masses[f"{body}_y"] = PointMass(
            Dof(f"{body}_y", "m", f"{body} body, y (line of action)", True), gear_mass
        )
    for i in (1, 2):
        masses[f"casing_{i}"] = PointMass(Dof(f"casing_{i}", "m", f"casing mode {i}", True), 10.0)
    links = {f"torsion_{a}_{b}": Spring(a, b, k, c) for a, b, k, c in SHAFTS}
    # motor speed control: the motor's rotation is held to its nominal by its torque
    # curve; the DOFs are perturbations about the nominal rotation (the integral of the
    # speed profile), so this spring holds the motor to the profile at any speed [A]
    links["motor_control"] = Spring("motor", None, 500.0, 20.0)
    for body, sides in (("pinion", ("in_a", "in_b")), ("gear", ("out_a", "out_b"))):
        for side in sides:
            for ax in ("x", "y"):
                links[f"shaft_{side}_{ax}"] = Spring(
                    f"{body}_{ax}", f"{side}.shaft_{ax}", 1e8, 20.0
                )
    # pedestals (y) stand on the casing modes; each casing mode on the ground
    for i, sides in ((1, ("in_a", "in_b")), (2, ("out_a", "out_b"))):
        for side in sides:
            links[f"casing_{i}_{side}"] = Spring(f"{side}.ped_y", f"casing_{i}", 1e9, 100.0)
        k_c = 10.0 * (2 * math.pi * (1500.0 * i)) ** 2  # modes at 1.5 and 3 kHz [A]
        links[f"casing_{i}_ground"] = Spring(
            f"casing_{i}", None, k_c, 2 * 0.05 * math.sqrt(k_c * 10.0)
        )
    table = build_table(Z, Z, MODULE, PRESSURE_ANGLE, FACE_WIDTH, TABLE_LOADS)
    k_mean = float(table.coef[:, 3, :].mean())
    m_eq = 2 * 0.0013 / (MODULE * Z / 2 * math.cos(PRESSURE_ANGLE)) ** 2 / 2
    mesh = GearMesh(
        z1=Z,
        z2=Z,
        module=MODULE,
        pressure_angle=PRESSURE_ANGLE,
        width=FACE_WIDTH,
        pinion_rot="pinion",
        gear_rot="gear",
        pinion_y="pinion_y",
        gear_y="gear_y",
        table=table,
        damping=2 * 0.05 * math.sqrt(k_mean * m_eq),
    )
    return Rig(
        name="unsw",
        blocks=blocks,
        masses=masses,
        links=links,
        operating=Operating(shaft_hz=10.0, load_torque=200.0),
        sensor="out_a.res_y",
        meshes={"mesh": mesh},
        torque_dofs=(("motor", 1.0), ("load", -1.0)),
    )


def _provenance() -> dict[str, str]:
    p = {
        "operating.shaft_hz": "[S] 10 Hz (MODEL.md s1)",
        "operating.load_torque": "[A] load torque",
        "operating.gravity": "[S] standard gravity",
        "operating.cage_angle0": "[A]",
        "operating.force_psd": "[A] broadband bearing excitation, off by default",
        "operating.force_band": "[A] its bandwidth; 0 = off (default)",
        "operating.speed.times": "[A] constant speed by default (knot times, s)",
        "operating.speed.factors": "[A] constant speed by default (speed / shaft_hz = 1)",
        "operating.speed.sine_depth": "[A] no speed fluctuation by default",
        "operating.speed.sine_hz": "[A] no speed fluctuation by default",
        "operating.speed.sine_phase": "[A] no speed fluctuation by default",
    }
    for name in ("in_a", "in_b", "out_a", "out_b"):
        b = f"blocks.{name}"
        p.update(
            {
                f"{b}.res_mass": "[A] 1 kg (MODEL.md s1)",
                f"{b}.res_k": "[D] 8.88e9 N/m from f_r = 15 kHz [S seed s5.1] and [A] m_r",
                f"{b}.res_c": "[D] 9.42e3 N s/m from [A] 5 % damping (MODEL.md s1)",
                f"{b}.slip_fraction": "[A] 1-2 % of ball spacing (MODEL.md s2)",
                f"{b}.sharpness": "[A] numerical: contact switch width ~ 1/sharpness",
                f"{b}.speed_ratio": "[S] 1:1 gear ratio (MODEL.md s1)",
            }
        )
    p["meshes.mesh.damping"] = "[D] 5 % [A] of critical for the mean mesh stiffness"
    return p


PROVENANCE = _provenance()
