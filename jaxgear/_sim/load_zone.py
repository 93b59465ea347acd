"""The load zone of a bearing: where an outer-race fault meets the most loaded balls."""

from __future__ import annotations

import jax.numpy as jnp

from .._model.components import PedestalBlock
from .._model.rig import Rig, dof_index


def load_zone_direction(rig: Rig, q, block: str):
    """Direction [rad] of bearing ``block``'s shaft-to-housing displacement in the
    static state ``q``: the centre of its load zone. Traceable (jit, vmap, grad)."""
    index = dof_index(rig)
    (sx, px), (sy, py) = PedestalBlock.contact_dofs(block)
    return jnp.arctan2(q[index[sy]] - q[index[py]], q[index[sx]] - q[index[px]])


def static_load_share(rig: Rig, q, block: str, angle):
    """Static load of a ball of bearing ``block`` at ``angle`` [rad] in the static state
    ``q``, as a share of the most loaded ball's (a ball at the load zone's centre): eq (3)
    without a fault, ``d = (dx cos(angle) + dy sin(angle)) cos(alpha) - c``, loaded as
    ``d_+^n``. 0 outside the load zone, 1 at its centre. Traceable."""
    index = dof_index(rig)
    (sx, px), (sy, py) = PedestalBlock.contact_dofs(block)
    dx, dy = q[index[sx]] - q[index[px]], q[index[sy]] - q[index[py]]
    g = rig.blocks[block].geometry
    cos_a = jnp.cos(g.contact_angle)
    d = (dx * jnp.cos(angle) + dy * jnp.sin(angle)) * cos_a - g.clearance
    d_max = jnp.hypot(dx, dy) * cos_a - g.clearance
    ratio = jnp.maximum(d, 0.0) / jnp.where(d_max > 0, d_max, 1.0)
    return jnp.where(d_max > 0, ratio**g.exponent, 0.0)
