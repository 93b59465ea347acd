"""Test configuration: jaxgear's XLA loop setting, float64 and strict dtype promotion
(the library sets none of them on import)."""

import pathlib

import pytest

import jaxgear

# one compiled loop on the CPU (set before JAX's first computation; jaxgear/_xla.py)
jaxgear.use_recommended_xla_flags()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")

REPO = pathlib.Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def data_dir():
    """../shared/data beside the repository; absent data is a failure, never a skip."""
    assert DATA.is_dir(), f"measured data not found at {DATA}"
    return DATA
