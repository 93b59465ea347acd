"""Hertzian ball contact over all rolling elements (seed eqs 1-3), smooth and NaN-safe.

The hard contact switch gamma_j of eq (2) is replaced by a smooth ramp,
``d_+ = (d + sqrt(d^2 + eps^2)) / 2`` with ``eps = 1 / sharpness``: a transition
about eps metres wide, an error eps/2 at d = 0, and an algebraic tail eps^2/(4|d|)
below onset. As sharpness grows d_+ -> max(d, 0) and the force converges to the
hard-switch force; the value and gradient stay finite at, below and above onset.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .geometry import BearingGeometry


def smooth_positive(d, sharpness):
    """Smooth max(d, 0) with transition width 1/sharpness [m]."""
    return smooth_positive_eps(d, 1.0 / sharpness)


def smooth_positive_eps(d, eps):
    """`smooth_positive` with the transition width eps = 1/sharpness [m] given."""
    r = jnp.sqrt(d * d + eps * eps)
    # below onset use the algebraically equal form without cancellation
    return jnp.where(d >= 0, 0.5 * (d + r), 0.5 * eps * eps / (r - d))


def safe_power(x, n: float):
    """x**n for x >= 0 with a finite gradient at x = 0 (double-where pattern)."""
    pos = x > 0
    x_safe = jnp.where(pos, x, 1.0)
    # x sqrt(x) is exact for balls and cheaper than a general power
    power = x_safe * jnp.sqrt(x_safe) if isinstance(n, float) and n == 1.5 else x_safe**n
    return jnp.where(pos, power, 0.0)


def ball_angles(g: BearingGeometry, cage_angle, slip):
    """Angular positions phi_j of the rolling elements (eq 4) and their cos, sin.

    Args:
        cage_angle: cage angle omega_c t + phi_0 [rad].
        slip: per-ball slip angle [rad], shape (n_balls,).

    Returns:
        (phi, cos(phi), sin(phi)), each of shape (n_balls,).
    """
    base = 2.0 * np.pi * np.arange(g.n_balls) / g.n_balls
    cos_phi, sin_phi = rotate_balls(np.cos(base), np.sin(base), cage_angle, slip)
    return base + cage_angle + slip, cos_phi, sin_phi


def rotate_balls(cos_base, sin_base, cage_angle, slip):
    """cos and sin of base + cage_angle + slip, broadcast over the ball axis (last).

    One sincos of the cage angle per bearing, angle addition for each ball, and a
    Taylor series for the slip, which is small (a few % of the ball spacing; error <
    s^7/5040). ``cage_angle`` has the shape of the leading axes.
    """
    ct, st = jnp.cos(cage_angle), jnp.sin(cage_angle)
    ct, st = jnp.expand_dims(ct, -1), jnp.expand_dims(st, -1)
    ca, sa = cos_base * ct - sin_base * st, sin_base * ct + cos_base * st
    s2 = slip * slip
    cs = 1.0 - s2 / 2.0 * (1.0 - s2 / 12.0 * (1.0 - s2 / 30.0))
    ss = slip * (1.0 - s2 / 6.0 * (1.0 - s2 / 20.0))
    return ca * cs - sa * ss, sa * cs + ca * ss


def contact_deflection(g: BearingGeometry, dx, dy, cos_phi, sin_phi, loss):
    """Contact compression d_j of eq (3) [m], shape (n_balls,).

    Args:
        dx, dy: inner-race (shaft) displacement relative to the outer race
            (pedestal), x_s - x_p and y_s - y_p [m].
        cos_phi, sin_phi: of the ball angles, shape (n_balls,).
        loss: loss of contact beta_j C_d from faults [m], shape (n_balls,).
    """
    radial = dx * cos_phi + dy * sin_phi
    return radial * jnp.cos(g.contact_angle) - g.clearance - loss


def contact_loads(g: BearingGeometry, d, sharpness=None) -> Float[Array, " balls"]:
    """Load per angular position, rows * kb * d_+^n [N] (eq 1 with smooth eq 2).

    ``sharpness=None`` gives the hard switch of eq (2), max(d, 0).
    """
    dp = jnp.maximum(d, 0.0) if sharpness is None else smooth_positive(d, sharpness)
    return g.rows * g.kb * safe_power(dp, g.exponent)


def ball_forces(dx, dy, cos_phi, sin_phi, loss, cos_alpha, clearance, load_factor, exponent, eps):
    """Force (f_x, f_y) on the outer race of eq (1), for arrays of bearings [N].

    The array form of `bearing_force` that the simulation's time loop uses: every
    argument broadcasts against the ball axis (last); parameter-only factors come in
    precomputed. ``load_factor`` = rows kb cos(alpha) (0 on padded balls), ``eps`` =
    1 / sharpness [m] (None: the hard switch of eq (2)).
    """
    d = (dx * cos_phi + dy * sin_phi) * cos_alpha - clearance - loss  # eq (3)
    dp = jnp.maximum(d, 0.0) if eps is None else smooth_positive_eps(d, eps)
    qr = load_factor * safe_power(dp, exponent)
    return jnp.sum(qr * cos_phi, axis=-1), jnp.sum(qr * sin_phi, axis=-1)


def bearing_force(g: BearingGeometry, dx, dy, cos_phi, sin_phi, loss, sharpness=None):
    """Force (f_x, f_y) of eq (1) that the balls exert on the outer race [N].

    The shaft receives the opposite force. ``sharpness`` [1/m] sets the smooth
    contact switch; None gives the hard switch of eq (2).
    """
    cos_a = jnp.cos(g.contact_angle)
    eps = None if sharpness is None else 1.0 / sharpness
    return ball_forces(
        dx, dy, cos_phi, sin_phi, loss, cos_a, g.clearance, g.rows * g.kb * cos_a, g.exponent, eps
    )
