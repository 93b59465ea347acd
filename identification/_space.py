"""Which parameters train, and the unconstrained coordinates they train in.

Every trained quantity is a positive stiffness, damping, level or size (a fault's
slot width ``blocks.B.fault.width``), or a sensor mode's gain, whose sign is structure
(a mode that adds power, or takes it away through its cross term with the seed's
resonator), so a fit moves ``theta = log(value / reference)``: positivity (the
reference's sign) holds by construction, one learning
rate suits stiffnesses of 1e9 N/m and dampings of 1e2 N s/m alike, and a step in
``theta`` is a relative change. Box bounds (a search range, not physics) clip
``theta``.

**Several records** (`param_space` of a list of rigs, one per record): a path is
shared by every record whose rig has it positive (a fault width only by the fault
records; stiffness and damping by all); ``PATH@k`` restricts it to record k (0-based),
e.g. ``operating.force_psd@1`` for the excitation level of record 1 alone.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from jaxgear import UNITS, ParameterError, Rig, fittable_paths, get_path, path_getter

#: Default search box: a factor of 100 either side of the starting value.
DEFAULT_RANGE = 100.0
#: Largest damping ratio of a fitted sensor mode (a resonance, not a plateau).
ZETA_CAP = 0.5
#: Smallest damping ratio of a fitted sensor mode [A]: lightly damped housings are
#: 0.5-2 %; at 0.005 a 4 kHz mode rings 8 ms, well inside a 0.1 s record.
ZETA_FLOOR = 0.005


def split_record(path: str) -> tuple[str, int | None]:
    """'blocks.de.res_k@1' -> ('blocks.de.res_k', 1); no suffix: (path, None)."""
    base, at, rec = path.partition("@")
    if not at:
        return path, None
    try:
        k = int(rec)
    except ValueError:
        raise ParameterError(
            f"{path!r}: the record after '@' must be an index (0, 1, ...)"
        ) from None
    if k < 0:
        raise ParameterError(f"{path!r}: record index must be >= 0")
    return base, k


def kind_of(path: str) -> str:
    """'stiffness', 'damping', 'size' (fault width or depth) or 'other', from the
    parameter's field name."""
    field = split_record(path)[0].rsplit(".", 1)[-1]
    if field in ("k", "res_k") or field.startswith("ped_k") or field == "kb":
        return "stiffness"
    if field in ("c", "res_c", "bear_c") or field.startswith("ped_c"):
        return "damping"
    if field in ("width", "depth"):
        return "size"
    return "other"


@dataclasses.dataclass(frozen=True, eq=False)  # hashed by identity: static in jit
class ParamSpace:
    """Trained parameters of a rig, in log coordinates about reference values.

    Attributes:
        paths: dotted parameter paths (see ``jaxgear params``), one per coordinate
            (``PATH@k``: record k's only).
        reference: value at theta = 0 (the starting rig's values) [SI].
        lower, upper: search box [SI] (clipped in theta).
        records: per path, the indices of the records (rigs) it is set in; None for
            a single-rig space (every path in the one rig).
        n_rigs: the number of rigs a several-record space was built on (None: one).
    """

    paths: tuple[str, ...]
    reference: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    records: tuple[tuple[int, ...], ...] | None = None
    n_rigs: int | None = None  # the rigs a several-record space was built on

    @property
    def size(self) -> int:
        return len(self.paths)

    def values(self, theta) -> np.ndarray:
        """Physical values [SI] at theta."""
        return self.reference * np.exp(np.asarray(theta))

    def theta(self, values) -> np.ndarray:
        """Coordinates of physical values."""
        return np.log(np.asarray(values, dtype=float) / self.reference)

    def theta_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The search box in theta (a negative reference's box is mirrored)."""
        a, b = np.log(self.lower / self.reference), np.log(self.upper / self.reference)
        return np.minimum(a, b), np.maximum(a, b)

    def clip(self, theta):
        lo, hi = self.theta_bounds()
        return jnp.clip(theta, lo, hi)

    @property
    def n_records(self) -> int:
        return 1 if self.records is None else 1 + max(max(r) for r in self.records)

    def apply(self, rig: Rig, theta, reference=None, record: int | None = None) -> Rig:
        """The rig with the trained values set from theta (traceable: jit/grad it).

        ``reference`` (default ``self.reference``) may be a traced array, so one
        compiled program serves any starting point. ``record``: the index of the
        record ``rig`` belongs to (several-record spaces): only its paths are set.
        """
        ref = self.reference if reference is None else reference
        vals = jnp.asarray(ref) * jnp.exp(theta)
        for i, p in enumerate(self.paths):
            if self.records is not None and record is not None and record not in self.records[i]:
                continue
            where = path_getter(split_record(p)[0])
            old = where(rig)
            rig = eqx.tree_at(where, rig, jnp.broadcast_to(vals[i], jnp.shape(old)))
        return rig

    def units(self) -> list[str]:
        return [UNITS.get(split_record(p)[0].rsplit(".", 1)[-1], "-") for p in self.paths]


def _named_field(path: str) -> tuple[str, str] | None:
    """(set, field) of a path into a block's named set, ``blocks.B.<set>.NAME.<field>``
    (a sensor mode or a background term); None for any other path."""
    parts = split_record(path)[0].split(".")
    return (parts[2], parts[4]) if len(parts) == 5 and parts[0] == "blocks" else None


def _signed(path: str) -> bool:
    """A sensor mode's gain: fitted at its sign (module docstring)."""
    return _named_field(path) == ("modes", "gain")


def _positive_scalar(rig: Rig, path: str, what: str = "") -> float:
    v = np.asarray(get_path(rig, path))  # raises a named error for unknown paths
    if not np.issubdtype(v.dtype, np.floating):
        raise ParameterError(f"{path} is not a real-valued parameter")
    if v.size != 1 and not np.all(v == v.ravel()[0]):
        raise ParameterError(f"{path} holds {v.size} different values; fit a scalar")
    v = float(v.ravel()[0])
    if _signed(path):
        if not (np.isfinite(v) and v != 0):
            raise ParameterError(f"{path}{what} = {v!r}: a mode's gain is fitted at its "
                                 "sign, so it must be nonzero")  # fmt: skip
        return v
    if not (np.isfinite(v) and v > 0):
        raise ParameterError(f"{path}{what} = {v!r}: only positive parameters can be fitted")
    return v


#: the damping ratios of a block's named sets: a sensor mode's, a background term's
_DAMPING_RATIOS = (("modes", "zeta"), ("background", "zeta"))


def _lower_floor(path: str) -> float:
    """Physical floor of a parameter: a sensor mode's or a background term's damping
    ratio stays at least `ZETA_FLOOR` (lighter, its peak is narrower than a Welch bin and
    rings longer than the simulated record: the fit then trades gain against damping in
    one bin)."""
    return ZETA_FLOOR if _named_field(path) in _DAMPING_RATIOS else 0.0


def _upper_cap(rig: Rig, path: str) -> float:
    """Physical ceiling of a parameter: a fault slot stays narrower than half a ball; a
    sensor mode stays a resonance, a background term a band (damping ratio at most
    `ZETA_CAP`)."""
    parts = path.split(".")
    if len(parts) == 4 and parts[0] == "blocks" and parts[2] == "fault" and parts[3] == "width":
        return 0.5 * float(np.asarray(rig.blocks[parts[1]].geometry.d_ball))
    if _named_field(path) in _DAMPING_RATIOS:
        return ZETA_CAP
    return np.inf


def param_space(
    rig,
    paths=None,
    *,
    bounds: dict[str, tuple[float, float]] | None = None,
) -> ParamSpace:
    """The trained parameters of ``rig`` (default: ``jaxgear.fittable_paths``).

    Args:
        rig: a `Rig`, or a list of rigs, one per record of a several-record fit
            (module docstring: which records a path is shared by). Default paths of
            a list: the first rig's fittable paths, the excitation level per record
            (``operating.force_psd@k``).
        paths: dotted paths; each must name a positive scalar of the rig (a sensor
            mode's gain: a nonzero one, fitted at its sign).
        bounds: optional {path: (low, high)} search box [SI]; the default box is a
            factor `DEFAULT_RANGE` either side of the starting value (a fault width
            at most half the ball diameter).

    Raises:
        ParameterError: unknown or duplicate path, non-scalar or non-positive value,
            values of a shared path that differ between records, or a bound that
            does not contain the starting value.
    """
    rigs = None if isinstance(rig, Rig) else list(rig)
    if rigs is not None and not rigs:
        raise ParameterError("param_space needs at least one rig")
    if paths is None:
        if rigs is None:
            paths = fittable_paths(rig)
        else:
            base = [p for p in fittable_paths(rigs[0]) if p != "operating.force_psd"]
            exc = [
                f"operating.force_psd@{k}" for k, r in enumerate(rigs) if r.operating.force_band > 0
            ]
            paths = base + exc
    paths = tuple(paths)
    if not paths:
        raise ParameterError("no parameters to fit")
    if len(set(paths)) != len(paths):
        raise ParameterError(f"parameter listed twice in {', '.join(paths)}")
    ref, caps, records = [], [], []
    for p in paths:
        base, k = split_record(p)
        if rigs is None:
            if k is not None:
                raise ParameterError(f"{p!r}: a record index needs several records (rigs)")
            ref.append(_positive_scalar(rig, base))
            caps.append(_upper_cap(rig, base))
            continue
        if k is not None:
            if k >= len(rigs):
                raise ParameterError(f"{p!r}: there are only {len(rigs)} records (0-based)")
            ref.append(_positive_scalar(rigs[k], base, f" in record {k}"))
            caps.append(_upper_cap(rigs[k], base))
            records.append((k,))
            continue
        vals = []
        for j, r in enumerate(rigs):
            v = np.asarray(get_path(r, base), dtype=float).ravel()
            if v.size and np.isfinite(v[0]) and (v[0] > 0 or (_signed(base) and v[0] != 0)):
                vals.append((j, _positive_scalar(r, base, f" in record {j}")))
        if not vals:
            _positive_scalar(rigs[0], base, " in record 0")  # raises the named error
        v0 = vals[0][1]
        for j, v in vals:
            if abs(v - v0) > 1e-9 * abs(v0):
                raise ParameterError(
                    f"{base} is {v0:g} in record {vals[0][0]} but {v:g} in record {j}: "
                    f"a shared parameter needs one value; fit {base}@{j} separately"
                )
        ref.append(v0)
        caps.append(min(_upper_cap(rigs[j], base) for j, _ in vals))
        records.append(tuple(j for j, _ in vals))
    ref = np.asarray(ref)
    mag, sign = np.abs(ref), np.sign(ref)
    floors = np.array([_lower_floor(split_record(p)[0]) for p in paths])
    lo = np.maximum(mag / DEFAULT_RANGE, np.minimum(floors, mag))  # magnitudes
    hi = np.minimum(mag * DEFAULT_RANGE, np.maximum(caps, mag))
    lo, hi = np.where(sign > 0, lo, -hi), np.where(sign > 0, hi, -lo)  # signed, lo < hi
    for p, (a, b) in (bounds or {}).items():
        if p not in paths:
            raise ParameterError(f"bounds given for {p!r}, which is not fitted")
        i = paths.index(p)
        if not (a < b and a * ref[i] > 0 and b * ref[i] > 0 and a <= ref[i] <= b):
            raise ParameterError(
                f"bounds for {p}: need low <= start {ref[i]:g} <= high, both of the start's "
                "sign (0 < low for a positive parameter)"
            )
        lo[i], hi[i] = a, b
    if rigs is None:
        return ParamSpace(paths, ref, lo, hi)
    return ParamSpace(paths, ref, lo, hi, tuple(records), len(rigs))
