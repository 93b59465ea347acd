"""Which parameters train, and the unconstrained coordinates they train in.

Every trained quantity is a positive stiffness or damping, so a fit moves
``theta = log(value / reference)``: positivity holds by construction, one learning
rate suits stiffnesses of 1e9 N/m and dampings of 1e2 N s/m alike, and a step in
``theta`` is a relative change. Box bounds (a search range, not physics) clip
``theta``.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from jaxgear._errors import ParameterError
from jaxgear._params import UNITS, fittable_paths, get_path
from jaxgear._rig import Rig

#: Default search box: a factor of 100 either side of the starting value.
DEFAULT_RANGE = 100.0


def _where(path: str):
    parts = path.split(".")

    def where(tree):
        node = tree
        for p in parts:
            node = node[p] if isinstance(node, dict) else getattr(node, p)
        return node

    return where


def kind_of(path: str) -> str:
    """'stiffness', 'damping' or 'other', from the parameter's field name."""
    field = path.rsplit(".", 1)[-1]
    if field in ("k", "res_k") or field.startswith("ped_k") or field == "kb":
        return "stiffness"
    if field in ("c", "res_c", "bear_c") or field.startswith("ped_c"):
        return "damping"
    return "other"


@dataclasses.dataclass(frozen=True, eq=False)  # hashed by identity: static in jit
class ParamSpace:
    """Trained parameters of a rig, in log coordinates about reference values.

    Attributes:
        paths: dotted parameter paths (see ``jaxgear params``), one per coordinate.
        reference: value at theta = 0 (the starting rig's values) [SI].
        lower, upper: search box [SI] (clipped in theta).
    """

    paths: tuple[str, ...]
    reference: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @property
    def size(self) -> int:
        return len(self.paths)

    def values(self, theta) -> np.ndarray:
        """Physical values [SI] at theta."""
        return self.reference * np.exp(np.asarray(theta))

    def theta(self, values) -> np.ndarray:
        """Coordinates of physical values."""
        return np.log(np.asarray(values, dtype=float) / self.reference)

    def clip(self, theta):
        lo, hi = np.log(self.lower / self.reference), np.log(self.upper / self.reference)
        return jnp.clip(theta, lo, hi)

    def apply(self, rig: Rig, theta, reference=None) -> Rig:
        """The rig with the trained values set from theta (traceable: jit/grad it).

        ``reference`` (default ``self.reference``) may be a traced array, so one
        compiled program serves any starting point.
        """
        ref = self.reference if reference is None else reference
        vals = jnp.asarray(ref) * jnp.exp(theta)
        for i, p in enumerate(self.paths):
            old = _where(p)(rig)
            rig = eqx.tree_at(_where(p), rig, jnp.broadcast_to(vals[i], jnp.shape(old)))
        return rig

    def units(self) -> list[str]:
        return [UNITS.get(p.rsplit(".", 1)[-1], "-") for p in self.paths]


def param_space(
    rig: Rig,
    paths=None,
    *,
    bounds: dict[str, tuple[float, float]] | None = None,
) -> ParamSpace:
    """The trained parameters of ``rig`` (default: `jaxgear._params.fittable_paths`).

    Args:
        paths: dotted paths; each must name a positive scalar of the rig.
        bounds: optional {path: (low, high)} search box [SI]; the default box is a
            factor `DEFAULT_RANGE` either side of the starting value.

    Raises:
        ParameterError: unknown or duplicate path, non-scalar or non-positive value,
            or a bound that does not contain the starting value.
    """
    paths = tuple(fittable_paths(rig) if paths is None else paths)
    if not paths:
        raise ParameterError("no parameters to fit")
    if len(set(paths)) != len(paths):
        raise ParameterError(f"parameter listed twice in {', '.join(paths)}")
    ref = []
    for p in paths:
        v = np.asarray(get_path(rig, p))  # raises a named error for unknown paths
        if not np.issubdtype(v.dtype, np.floating):
            raise ParameterError(f"{p} is not a real-valued parameter")
        if v.size != 1 and not np.all(v == v.ravel()[0]):
            raise ParameterError(f"{p} holds {v.size} different values; fit a scalar")
        v = float(v.ravel()[0])
        if not (np.isfinite(v) and v > 0):
            raise ParameterError(f"{p} = {v!r}: only positive parameters can be fitted")
        ref.append(v)
    ref = np.asarray(ref)
    lo, hi = ref / DEFAULT_RANGE, ref * DEFAULT_RANGE
    for p, (a, b) in (bounds or {}).items():
        if p not in paths:
            raise ParameterError(f"bounds given for {p!r}, which is not fitted")
        i = paths.index(p)
        if not (0 < a < b) or not (a <= ref[i] <= b):
            raise ParameterError(f"bounds for {p}: need 0 < low <= start {ref[i]:g} <= high")
        lo[i], hi[i] = a, b
    return ParamSpace(paths, ref, lo, hi)
