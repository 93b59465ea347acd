"""Spur-gear mesh stiffness from the gear geometry: the potential-energy method.

One tooth pair's compliance is the sum of, for each gear, bending, shear and axial
compression of the tooth as a non-uniform cantilever on its base circle (Yang & Lin,
J. Mech. Trans. Autom. Des. 109 (1987); Tian, MSc thesis, U. Alberta 2004, eqs for
k_b, k_s, k_a), the fillet-foundation deflection (Sainsot, Velex & Duverger, J. Mech.
Des. 126 (2004) 748-752), and the load-dependent Hertzian contact of two cylinders
(Yang & Sun, J. Mech. Trans. Autom. Des. 107 (1985): k_h = E^0.9 L^0.8 F^0.1 / 1.275).
The mesh stiffness is the sum over the pairs in contact along the path of contact,
tabulated over one mesh period and a grid of transmitted loads (numpy, once per
geometry; cached). Profile shift is zero; the tooth below the base circle is ignored.
"""

from __future__ import annotations

import functools
import math

import numpy as np


def _inv(a):
    return math.tan(a) - a


@functools.lru_cache(maxsize=32)
def gear_geometry(z: int, module: float, pressure_angle: float):
    """Radii [m] and base half-tooth angle alpha_2 [rad] of a standard spur gear."""
    r = module * z / 2
    return {
        "r_pitch": r,
        "r_base": r * math.cos(pressure_angle),
        "r_tip": r + module,
        "r_root": r - 1.25 * module,
        "alpha2": math.pi / (2 * z) + _inv(pressure_angle),
    }


def contact_ratio(z1: int, z2: int, module: float, pressure_angle: float) -> float:
    """Transverse contact ratio of a standard spur pair."""
    g1, g2 = gear_geometry(z1, module, pressure_angle), gear_geometry(z2, module, pressure_angle)
    length = (
        math.sqrt(g1["r_tip"] ** 2 - g1["r_base"] ** 2)
        + math.sqrt(g2["r_tip"] ** 2 - g2["r_base"] ** 2)
        - (g1["r_pitch"] + g2["r_pitch"]) * math.sin(pressure_angle)
    )
    return length / (math.pi * module * math.cos(pressure_angle))


_GL_X, _GL_W = np.polynomial.legendre.leggauss(64)

# Sainsot et al. (2004) polynomial coefficients X = A/theta^2 + B h^2 + C h/theta + D/theta
# + E h + F, for L*, M*, P*, Q*
_SAINSOT = {
    "L": (-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045),
    "M": (60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086),
    "P": (-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236),
    "Q": (-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904),
}


def tooth_compliance(
    alpha1: float, g: dict, width: float, youngs: float, poisson: float, bore_ratio: float = 0.4
) -> dict[str, float]:
    """Bending, shear, axial and fillet compliances [m/N] of one tooth loaded at alpha_1.

    alpha_1 is the angle between the load line and the normal to the tooth centreline
    (roll angle of the contact point minus alpha_2).
    """
    a2 = g["alpha2"]
    # Gauss-Legendre on alpha in [-alpha1, alpha2]
    a = 0.5 * (a2 + alpha1) * _GL_X + 0.5 * (a2 - alpha1)
    w = 0.5 * (a2 + alpha1) * _GL_W
    lever = np.sin(a) + (a2 - a) * np.cos(a)
    base = (a2 - a) * np.cos(a)
    c1, s1 = math.cos(alpha1), math.sin(alpha1)
    el = youngs * width
    bend = np.sum(
        w * 3 * (1 + c1 * ((a2 - a) * np.sin(a) - np.cos(a))) ** 2 * base / (2 * el * lever**3)
    )
    shear = np.sum(w * 1.2 * (1 + poisson) * base * c1**2 / (el * lever))
    axial = np.sum(w * base * s1**2 / (2 * el * lever))
    # fillet foundation, with the root circle as fillet circle and theta_f = alpha2
    rf, theta_f = g["r_root"], a2
    h = rf / (bore_ratio * rf) if bore_ratio > 0 else 1.0 / 0.4
    coef = {
        k: (A / theta_f**2 + B * h**2 + C * h / theta_f + D / theta_f + E * h + F)
        for k, (A, B, C, D, E, F) in _SAINSOT.items()
    }
    u_f = g["r_base"] / c1 - rf * math.cos(theta_f)  # load-line crossing above the root
    s_f = 2 * rf * theta_f
    fillet = (
        c1**2
        / el
        * (
            coef["L"] * (u_f / s_f) ** 2
            + coef["M"] * u_f / s_f
            + coef["P"] * (1 + coef["Q"] * math.tan(alpha1) ** 2)
        )
    )
    return {"bending": bend, "shear": shear, "axial": axial, "fillet": fillet}


def pair_stiffness(
    s: float,
    load: float,
    z1: int,
    z2: int,
    module: float,
    pressure_angle: float,
    width: float,
    youngs: float = 2.06e11,
    poisson: float = 0.3,
) -> float:
    """Stiffness [N/m] of one tooth pair at distance s [m] along the active path of
    contact (0 at the start of contact, the gear's tip), under tooth load ``load`` [N]."""
    g1, g2 = gear_geometry(z1, module, pressure_angle), gear_geometry(z2, module, pressure_angle)
    span = (g1["r_pitch"] + g2["r_pitch"]) * math.sin(pressure_angle)  # between tangent points
    start = span - math.sqrt(g2["r_tip"] ** 2 - g2["r_base"] ** 2)
    roll1 = (start + s) / g1["r_base"]
    roll2 = (span - start - s) / g2["r_base"]
    comp = 0.0
    for roll, g in ((roll1, g1), (roll2, g2)):
        comp += sum(tooth_compliance(roll - g["alpha2"], g, width, youngs, poisson).values())
    k_hertz = youngs**0.9 * width**0.8 * max(load, 1.0) ** 0.1 / 1.275
    return 1.0 / (comp + 1.0 / k_hertz)


@functools.lru_cache(maxsize=8)
def mesh_table(
    z1: int,
    z2: int,
    module: float,
    pressure_angle: float,
    width: float,
    loads: tuple[float, ...],
    n_angle: int = 64,
):
    """Mesh stiffness [N/m] over one mesh period and a grid of transmitted loads.

    Returns:
        (mesh angle grid [rad of pinion rotation, n_angle points over 2 pi / z1],
         stiffness array (loads, n_angle), pair table (loads, n_angle) of the pair that
         enters contact at angle 0, over its ceil(eps) mesh periods is not needed:
         pair stiffness is periodic in the tooth's own contact cycle).
    """
    eps = contact_ratio(z1, z2, module, pressure_angle)
    g1 = gear_geometry(z1, module, pressure_angle)
    pb = 2 * math.pi * g1["r_base"] / z1  # base pitch
    theta = np.arange(n_angle) * (2 * math.pi / z1) / n_angle
    total = np.zeros((len(loads), n_angle))
    for i, load in enumerate(loads):
        for j, th in enumerate(theta):
            s0 = g1["r_base"] * th  # position of the newest pair on the path
            pairs = [s0 + k * pb for k in range(int(math.ceil(eps)) + 1)]
            active = [s for s in pairs if s <= eps * pb]
            # load shared in proportion to stiffness (first pass: equal share)
            k_each = [
                pair_stiffness(s, load / len(active), z1, z2, module, pressure_angle, width)
                for s in active
            ]
            total[i, j] = sum(k_each)
    return theta, total, eps
