"""Sensor noise: the one white-noise draw that `simulate` and datasets add."""

from __future__ import annotations

import jax
import numpy as np


def sensor_noise(seed: int, n: int, channels: int, std: float) -> np.ndarray:
    """White Gaussian noise of standard deviation ``std`` [m/s^2], shape (n, channels),
    from the key ``seed``: a signal and a dataset sample with the same noise seed get
    the same numbers. Computed on the host, in float64."""
    with jax.enable_x64(True):
        z = jax.random.normal(jax.random.key(seed), (n, channels), dtype=np.float64)
    return std * np.asarray(z)
