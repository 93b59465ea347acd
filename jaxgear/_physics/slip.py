"""Random ball slip that varies smoothly in time (seed eq 4).

Eq (4) jitters each ball position by ``(0.5 - rand) * phi_slip``. Re-drawing that
jitter at discrete instants moves the balls in jumps, and a jump in a loaded ball's
position is an impulse that a healthy bearing does not make. Here the same uniform
jitter is drawn at knots every half cage revolution and interpolated with a C1
Catmull-Rom spline in the cage angle, so successive passes of a ball over a fault
land at independent offsets while every ball moves smoothly. The knot sequence is
periodic with `N_KNOTS` knots (``N_KNOTS / 2`` cage revolutions), which keeps its
shape static whatever the duration; the pattern repeats after that many
revolutions (64, i.e. 16 s at the UNSW rig's 4 Hz cage speed).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

N_KNOTS = 128
KNOTS_PER_REV = 2


class SlipPattern(eqx.Module):
    """Uniform jitter in [-0.5, 0.5) at each knot of each ball (eq 4's 0.5 - rand)."""

    knots: Float[Array, "knots balls"]


@functools.partial(jax.jit, static_argnums=1)
def draw_slip(key, n_balls: int) -> SlipPattern:
    """Draw a slip pattern; the same key gives the same pattern, bit for bit (jitted:
    one program per ball count where `draw_slips` runs eagerly)."""
    return SlipPattern(knots=jax.random.uniform(key, (N_KNOTS, n_balls)) - 0.5)


def padded_knots(pattern: SlipPattern) -> Float[Array, "knots+3 balls"]:
    """The periodic knot sequence with one knot before and two after, so that the
    four knots around any interval are one contiguous slice (made once per run)."""
    k = pattern.knots
    return jnp.concatenate([k[-1:], k, k[:2]])


def slip_from_padded(padded, scale, cage_angle) -> Float[Array, " balls"]:
    """Slip of each ball [rad] at cage angle ``cage_angle`` from `padded_knots`.

    Args:
        scale: phi_slip of eq (4) in radians, fraction * 2 pi / n_balls.
    """
    n_knots = padded.shape[0] - 3
    u = cage_angle * (KNOTS_PER_REV / (2.0 * jnp.pi))
    k = jnp.floor(u)
    s = u - k  # position between knots, in [0, 1)
    k = jnp.mod(k.astype(int), n_knots)
    p = jax.lax.dynamic_slice_in_dim(padded, k, 4)  # knots k-1 .. k+2
    return scale * catmull_rom(p[0], p[1], p[2], p[3], s)


def slip_angles(pattern: SlipPattern, fraction, cage_angle) -> Float[Array, " balls"]:
    """Slip of each ball [rad] at cage angle ``cage_angle`` [rad].

    Args:
        fraction: phi_slip of eq (4) as a fraction of the ball spacing (1-2 % [A]).
    """
    n = pattern.knots.shape[1]
    return slip_from_padded(padded_knots(pattern), fraction * (2.0 * jnp.pi / n), cage_angle)


def catmull_rom(p0, p1, p2, p3, s):
    """Catmull-Rom spline between knots p1 and p2 at s in [0, 1): C1, through the knots."""
    return 0.5 * (
        2.0 * p1
        + (p2 - p0) * s
        + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * s**2
        + (3.0 * p1 - p0 - 3.0 * p2 + p3) * s**3
    )
