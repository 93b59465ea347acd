"""The accelerometer channels: the seed's sprung mass plus the modes of its block,
plus its block's background.

A channel that is a block's sensor DOF (``B.res_y``) reads, besides that DOF's
acceleration, the block's `SensorMode` s driven by its pedestal acceleration
(``B.ped_y``, saved beside the channels for that purpose), and the block's
`BackgroundTerm` s: seeded noise added at the output rate (`add_background`). Blocks
without modes or background, and every other DOF, are read as they are.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._model.rig import Rig
from .._physics.sensor import background_noise, modal_response


def _block_of_sensor(rig: Rig, channel: str) -> str | None:
    block, _, dof = channel.partition(".")
    if dof == "res_y" and block in rig.blocks and rig.blocks[block].modes:
        return block
    return None


def saved_dofs(rig: Rig, channels: tuple[str, ...]) -> tuple[str, ...]:
    """The DOFs to save during the solve: the channels, then the pedestal DOF of each
    channel whose block has modes (static: decided by the rig's structure)."""
    extra = []
    for c in channels:
        b = _block_of_sensor(rig, c)
        if b is not None and f"{b}.ped_y" not in channels + tuple(extra):
            extra.append(f"{b}.ped_y")
    return tuple(channels) + tuple(extra)


def read_channels(rig: Rig, channels: tuple[str, ...], ys, dt):
    """The channels' sensor readings from the saved accelerations ``ys`` (steps,
    `saved_dofs`), sampled every ``dt`` from rest: modes added, extra columns dropped."""
    if not any(_block_of_sensor(rig, c) for c in channels):
        return ys
    names = saved_dofs(rig, channels)
    cols = []
    for i, c in enumerate(channels):
        b = _block_of_sensor(rig, c)
        col = ys[:, i]
        if b is not None:
            col = col + modal_response(ys[:, names.index(f"{b}.ped_y")], dt, rig.blocks[b].modes)
        cols.append(col)
    return jnp.stack(cols, axis=1)


#: The tag a run's key is folded with for its background draws (`trajectory`): far from
#: the small integers that other streams use (the bearing force 1, a fit's record k).
BACKGROUND_STREAM = 0x62676E64


def add_background(rig: Rig, channels: tuple[str, ...], out, fs, key, response=None):
    """``out`` (samples, channels) at ``fs`` [Hz] with each sensor channel's block
    background added: block ``B``'s noise is drawn from ``fold_in(key, i)``, ``i`` its
    place in the rig's blocks, so each block has its own draw and a rig without
    background is returned unchanged. ``response``: the anti-alias filter's amplitude
    on the draw's FFT grid (`decimation_response`), which the noise is seen through."""
    cols, changed = [], False
    for i, c in enumerate(channels):
        block, _, dof = c.partition(".")
        col = out[:, i]
        if dof == "res_y" and block in rig.blocks and rig.blocks[block].background:
            k = jax.random.fold_in(key, list(rig.blocks).index(block))
            noise = background_noise(
                k, out.shape[0], fs, rig.blocks[block].background, out.dtype, response
            )
            col = col + noise
            changed = True
        cols.append(col)
    return jnp.stack(cols, axis=1) if changed else out
