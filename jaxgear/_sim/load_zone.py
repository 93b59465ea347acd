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
