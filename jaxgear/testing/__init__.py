"""Test oracle: an independent NumPy/SciPy implementation of jaxgear's equations of motion.

This module is for checking jaxgear, not for simulating with it. It shares no
numerical code with the JAX path (only a `Rig`'s structure and values, the slip and
excitation random numbers and the gear-mesh table, so both see the same experiment):

- `reference_model` reads a `Rig` once into NumPy arrays and returns a
  `ReferenceModel` whose ``rhs`` is the vector field, vectorised over every rolling
  element of every bearing;
- `reference_equilibrium` is its static equilibrium (healthy bearings);
- `reference_solve` integrates it with ``scipy.integrate.solve_ivp`` (DOP853 by
  default) on jaxgear's sampling grid and decimates with the same anti-alias filter,
  `fir_taps`, so its `ReferenceResult` compares with `jaxgear.simulate` sample for
  sample.

It is slow (SciPy, one right-hand side at a time) and stable in its names, not in its
speed. The implementation lives in ``jaxgear/_reference.py`` (its docstring lists
the small, documented differences from the JAX code, all below 1e-12 relative).
"""

from .reference import ReferenceModel as ReferenceModel
from .reference import ReferenceResult as ReferenceResult
from .reference import fir_taps as fir_taps
from .reference import reference_equilibrium as reference_equilibrium
from .reference import reference_model as reference_model
from .reference import reference_solve as reference_solve

__all__ = [
    "ReferenceModel",
    "ReferenceResult",
    "fir_taps",
    "reference_equilibrium",
    "reference_model",
    "reference_solve",
]
