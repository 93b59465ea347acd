"""The dataset's optional dependencies (zarr, xarray, dask's distributed): imported when
first needed, with the install line in the error when missing (``jaxgear[dataset]``)."""

from __future__ import annotations

import importlib

from .._errors import JaxgearError


def require(module: str):
    """``module`` imported, or a `JaxgearError` that says how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise JaxgearError(
            f"datasets need {module.split('.')[0]}, which is not installed: "
            "pip install 'jaxgear[dataset]'"
        ) from None
