"""Test configuration: float64 and strict dtype promotion (the library sets neither)."""

import pathlib

import jax
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")

REPO = pathlib.Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def data_dir():
    """../shared/data beside the repository; absent data is a failure, never a skip."""
    assert DATA.is_dir(), f"measured data not found at {DATA}"
    return DATA
