"""Bearing kinematics: characteristic fault frequencies (seed eq 5; Harris ch. 8).

The outer race is stationary and the inner race turns with the shaft.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .geometry import BearingGeometry


class FaultFrequencies(eqx.Module):
    """Characteristic frequencies [Hz] of a bearing at one shaft speed."""

    shaft: Float[Array, ...]
    ftf: Float[Array, ...]
    bpfo: Float[Array, ...]
    bpfi: Float[Array, ...]
    bsf: Float[Array, ...]

    @property
    def two_bsf(self):
        """2 x BSF: a ball spall strikes both races once per spin revolution."""
        return 2.0 * self.bsf

    def as_dict(self) -> dict[str, float]:
        return {
            "shaft": float(self.shaft),
            "ftf": float(self.ftf),
            "bpfo": float(self.bpfo),
            "bpfi": float(self.bpfi),
            "bsf": float(self.bsf),
            "2xbsf": float(self.two_bsf),
        }


def cage_ratio(g: BearingGeometry):
    """FTF / shaft frequency = (1 - D_b cos(alpha) / D_p) / 2."""
    return 0.5 * (1.0 - g.d_ball * jnp.cos(g.contact_angle) / g.d_pitch)


def spin_ratio(g: BearingGeometry):
    """BSF / shaft frequency (eq 5): D_p / (2 D_b) (1 - (D_b cos(alpha) / D_p)^2)."""
    r = g.d_ball * jnp.cos(g.contact_angle) / g.d_pitch
    return g.d_pitch / (2.0 * g.d_ball) * (1.0 - r**2)


def fault_frequencies(g: BearingGeometry, shaft_hz) -> FaultFrequencies:
    """FTF, BPFO, BPFI and BSF [Hz] for shaft speed ``shaft_hz`` [Hz]."""
    fs = jnp.asarray(shaft_hz, dtype=float)
    ftf = cage_ratio(g) * fs
    return FaultFrequencies(
        shaft=fs,
        ftf=ftf,
        bpfo=g.n_balls * ftf,
        bpfi=g.n_balls * (fs - ftf),
        bsf=spin_ratio(g) * fs,
    )
