"""Broadband random excitation at the bearings (off by default).

The seed's model is excited only by the ball passes, the mesh and the faults, so a
healthy bearing's simulated spectrum falls by 100 dB or more between 500 Hz and 10
kHz, while a real machine's stays within some 30 dB: surface roughness, lubricant,
and every source the model leaves out excite the structure broadly. Output-only
(operational) modal identification assumes exactly such an unmeasured, white
input, and so does `identification`: with it, the structural resonances show in the
spectrum at the level the measurement shows them.

Model [A]: at each bearing block, an independent random force in x and in y acts
between shaft and pedestal (equal and opposite), with a flat one-sided spectral
density ``force_psd`` [N^2/Hz] up to ``force_band`` [Hz]. It is a Catmull-Rom
spline through Gaussian knots spaced ``h = 1 / (4 force_band)``: the knots'
standard deviation ``sqrt(force_psd / (2 h))`` gives the PSD ``force_psd`` at low
frequency (the spline's unit-area kernel), falling off above ``force_band``
(tests/test_identification.py::test_excitation_force_spectrum_is_flat_to_its_band
measures the shape). ``force_band = 0`` (the default)
removes it from the program altogether.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .slip import catmull_rom

#: Knots per shortest period of the band (h = 1 / (KNOTS_PER_PERIOD force_band)).
KNOTS_PER_PERIOD = 4


class Excitation(eqx.Module):
    """Knots of the random bearing forces of one run.

    Attributes:
        knots: standard-normal knots, shape (knots, blocks, 2); knot i sits at
            t = (i - 1) h.
        spacing: knot spacing h [s] (static).
        scale: knot standard deviation [N].
    """

    knots: Float[Array, "knots blocks 2"]
    scale: Float[Array, ""]
    spacing: float = eqx.field(static=True)


def draw_excitation(key, force_psd, force_band: float, t_end: float, n_blocks: int):
    """Knots for a run of length ``t_end`` [s], or None if ``force_band`` is 0."""
    if force_band <= 0:
        return None
    h = 1.0 / (KNOTS_PER_PERIOD * force_band)
    n = int(math.ceil(t_end / h)) + 4
    knots = jax.random.normal(key, (n, n_blocks, 2))
    return Excitation(knots=knots, scale=jnp.sqrt(force_psd / (2.0 * h)), spacing=h)


def excitation_force(exc: Excitation, t) -> Float[Array, "blocks 2"]:
    """Force [N] on each block's shaft (x, y) at time t; the pedestal takes minus it."""
    u = t / exc.spacing + 1.0
    kf = jnp.clip(jnp.floor(u), 1.0, exc.knots.shape[0] - 3.0)
    s = u - kf
    p = jax.lax.dynamic_slice_in_dim(exc.knots, kf.astype(int) - 1, 4)
    return exc.scale * catmull_rom(p[0], p[1], p[2], p[3], s)
