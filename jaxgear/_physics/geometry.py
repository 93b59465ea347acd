"""Rolling-element bearing geometry, its validation, and a small catalogue.

All quantities are SI (metres, radians, newtons). The load-deflection factor ``kb``
of eq (1) of Sawalhi & Randall is derived from Hertz theory (Hamrock-Brewe
approximations) where a bearing's maker does not publish it.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._errors import ParameterError


def _arr(x):
    return jnp.asarray(x, dtype=float)


def _concrete(x) -> np.ndarray | None:
    """The numeric value of ``x`` if it is concrete (not a tracer), else None."""
    try:
        return np.asarray(x, dtype=float)
    except Exception:  # a tracer under jit/vmap: validation happens before tracing
        return None


def check_value(name: str, value, *, positive=False, nonneg=False, lt=None, gt=None):
    """Raise `ParameterError` naming ``name`` unless ``value`` is finite and in range."""
    v = _concrete(value)
    if v is None:
        return
    if not np.all(np.isfinite(v)):
        raise ParameterError(f"{name} must be finite, got {v}")
    if positive and not np.all(v > 0):
        raise ParameterError(f"{name} must be > 0, got {v}")
    if nonneg and not np.all(v >= 0):
        raise ParameterError(f"{name} must be >= 0, got {v}")
    if lt is not None and not np.all(v < lt[1]):
        raise ParameterError(f"{name} must be < {lt[0]} ({lt[1]:.6g}), got {v}")
    if gt is not None and not np.all(v > gt[1]):
        raise ParameterError(f"{name} must be > {gt[0]} ({gt[1]:.6g}), got {v}")


class BearingGeometry(eqx.Module):
    """Geometry and load-deflection law of one rolling-element bearing.

    Attributes:
        n_balls: rolling elements per row (static: it sets array shapes).
        rows: number of rows (static). Rows are taken to share angular positions, so
            each angular position carries ``rows`` contacts.
        d_ball: rolling-element diameter D_b [m].
        d_pitch: pitch diameter D_p [m].
        contact_angle: contact angle alpha [rad].
        clearance: radial clearance c of eq (3) [m]; negative values are preload.
        kb: load-deflection factor k_b of eq (1) per contact [N/m^n].
        exponent: load-deflection exponent n (static: it is a contact type, not a
            tunable value): 1.5 for balls, 10/9 for rollers.
        name: catalogue name, for reports only.
    """

    n_balls: int = eqx.field(static=True)
    rows: int = eqx.field(static=True)
    d_ball: Float[Array, ""] = eqx.field(converter=_arr)
    d_pitch: Float[Array, ""] = eqx.field(converter=_arr)
    contact_angle: Float[Array, ""] = eqx.field(converter=_arr)
    clearance: Float[Array, ""] = eqx.field(converter=_arr)
    kb: Float[Array, ""] = eqx.field(converter=_arr)
    exponent: float = eqx.field(static=True, default=1.5)
    name: str = eqx.field(static=True, default="custom")

    def __check_init__(self):
        validate_geometry(self)

    @property
    def r_inner(self):
        """Inner-race contact radius r_i = (D_p - D_b)/2 [m]."""
        return 0.5 * (self.d_pitch - self.d_ball)

    @property
    def r_outer(self):
        """Outer-race contact radius r_o = (D_p + D_b)/2 [m] (eq 10)."""
        return 0.5 * (self.d_pitch + self.d_ball)


def validate_geometry(g: BearingGeometry) -> None:
    """Check a geometry; raises `ParameterError` naming the bad parameter."""
    if not isinstance(g.n_balls, int) or g.n_balls < 3:
        raise ParameterError(f"n_balls must be an integer >= 3, got {g.n_balls!r}")
    if not isinstance(g.rows, int) or g.rows < 1:
        raise ParameterError(f"rows must be an integer >= 1, got {g.rows!r}")
    check_value("d_ball", g.d_ball, positive=True)
    check_value("d_pitch", g.d_pitch, positive=True)
    dp = _concrete(g.d_pitch)
    if dp is not None:
        check_value("d_ball", g.d_ball, lt=("d_pitch", float(dp)))
    check_value("contact_angle", g.contact_angle, nonneg=True, lt=("pi/2", math.pi / 2))
    check_value("clearance", g.clearance)
    check_value("kb", g.kb, positive=True)
    if not (isinstance(g.exponent, float) and 1.0 <= g.exponent <= 2.0):
        raise ParameterError(f"exponent must be a float in [1, 2], got {g.exponent!r}")
    db, n = _concrete(g.d_ball), g.n_balls
    if db is not None and dp is not None and n * db >= math.pi * dp:
        raise ParameterError(
            f"{n} balls of d_ball={float(db):.4g} m do not fit on pitch circle "
            f"d_pitch={float(dp):.4g} m"
        )


def hertz_kb(
    d_ball: float,
    d_pitch: float,
    contact_angle: float = 0.0,
    *,
    f_inner: float = 0.52,
    f_outer: float = 0.52,
    youngs: float = 2.08e11,
    poisson: float = 0.3,
) -> float:
    """Load-deflection factor of one ball between inner and outer race [N/m^1.5].

    Hertz point contact with the Hamrock-Brewe approximations for the ellipticity
    and elliptic integrals (Hamrock & Dowson, *Ball bearing lubrication*, 1981, ch. 3).
    Each contact gives delta = C Q^(2/3); in series the two contacts give
    Q = kb delta^1.5 with kb = (C_i + C_o)^-1.5 (Harris, *Rolling bearing analysis*).

    Args:
        d_ball, d_pitch: ball and pitch diameters [m].
        contact_angle: [rad].
        f_inner, f_outer: groove-radius ratios r_groove / d_ball (0.52 is typical of
            deep-groove bearings; a self-aligning outer race is a sphere, f >> 1).
        youngs, poisson: bearing steel, both contacts.
    """
    e_eff = youngs / (1.0 - poisson**2)  # E' for two bodies of the same steel
    gamma = d_ball * math.cos(contact_angle) / d_pitch

    def compliance(sign: float, f: float) -> float:
        # curvature sums in rolling (x) and transverse (y) planes; sign +1 inner race
        inv_rx = 2.0 / d_ball + sign * 2.0 * gamma / (d_ball * (1.0 - sign * gamma))
        inv_ry = 2.0 / d_ball - 1.0 / (f * d_ball)
        rx, ry = 1.0 / inv_rx, 1.0 / inv_ry
        ratio = max(ry / rx, rx / ry)
        k_ell = 1.0339 * ratio**0.636
        e_int = 1.0003 + 0.5968 / ratio
        f_int = 1.5277 + 0.6023 * math.log(ratio)
        r_eff = 1.0 / (inv_rx + inv_ry)
        # delta = F [ 9/(2 E R) (Q / (pi k E'))^2 ]^(1/3) = C Q^(2/3)
        return f_int * (9.0 / (2.0 * e_int * r_eff) / (math.pi * k_ell * e_eff) ** 2) ** (1.0 / 3.0)

    return (compliance(+1.0, f_inner) + compliance(-1.0, f_outer)) ** -1.5


def _make(name, n, rows, d_ball_mm, d_pitch_mm, alpha_deg, clearance_um, f_outer=0.52):
    d_ball, d_pitch, alpha = d_ball_mm * 1e-3, d_pitch_mm * 1e-3, math.radians(alpha_deg)
    kb = hertz_kb(d_ball, d_pitch, alpha, f_outer=f_outer)
    return BearingGeometry(
        n_balls=n,
        rows=rows,
        d_ball=d_ball,
        d_pitch=d_pitch,
        contact_angle=alpha,
        clearance=clearance_um * 1e-6,
        kb=kb,
        exponent=1.5,
        name=name,
    )


# (n per row, rows, D_b mm, D_p mm, alpha deg, clearance um, outer groove ratio, notes)
_CATALOGUE = {
    # UNSW rig, MODEL.md s1: Koyo 1205 double-row self-aligning; 12 balls/row [D from
    # BPFI 71.1 Hz]; preload -3 um [S seed s5]. Spherical outer race: f_o = r_o/D_b [D].
    "koyo1205": (12, 2, 7.12, 38.5, 0.0, -3.0, (38.5 + 7.12) / 2 / 7.12),
    # CWRU drive end, data README: SKF 6205-2RS; clearance [A].
    "skf6205": (9, 1, 7.94, 39.04, 0.0, 0.0, 0.52),
    # CWRU fan end, MODEL.md s4: SKF 6203-2RS; clearance [A].
    "skf6203": (8, 1, 6.746, 28.50, 0.0, 0.0, 0.52),
    # MFPT NICE bearing, data README: 8 elements, d 0.235 in, D 1.245 in; clearance [A].
    "mfpt": (8, 1, 5.969, 31.623, 0.0, 0.0, 0.52),
}

PROVENANCE = {
    "n_balls": "[S] maker/data README (koyo1205: [D] from BPFI = 71.1 Hz)",
    "rows": "[S] maker",
    "d_ball": "[S] maker/data README",
    "d_pitch": "[S] maker/data README",
    "contact_angle": "[S] maker/data README",
    "clearance": "[S] seed s5 for koyo1205 (-3 um preload); [A] otherwise",
    "kb": "[D] Hertz (Hamrock-Brewe) from geometry with [A] steel E=208 GPa, nu=0.3, "
    "groove ratio 0.52",
    "exponent": "[S] 1.5 for balls (seed eq 1)",
}


def bearing(name: str) -> BearingGeometry:
    """A catalogue bearing: one of ``koyo1205, skf6205, skf6203, mfpt``."""
    try:
        n, rows, db, dp, alpha, c, fo = _CATALOGUE[name]
    except KeyError:
        raise ParameterError(
            f"unknown bearing {name!r}; known: {', '.join(sorted(_CATALOGUE))}"
        ) from None
    return _make(name, n, rows, db, dp, alpha, c, fo)


def catalogue() -> tuple[str, ...]:
    """Names of the catalogue bearings."""
    return tuple(sorted(_CATALOGUE))


def custom_bearing(
    n_balls: int, d_ball_mm: float, d_pitch_mm: float, alpha_deg: float = 0.0, **kw
) -> BearingGeometry:
    """A bearing from its geometry (mm, degrees); kb from Hertz theory ([D] from [A])."""
    check_value("d_ball", d_ball_mm, positive=True)
    check_value("d_pitch", d_pitch_mm, positive=True)
    check_value("d_ball", d_ball_mm, lt=("d_pitch", float(d_pitch_mm)))
    return _make(
        "custom",
        int(n_balls),
        kw.get("rows", 1),
        d_ball_mm,
        d_pitch_mm,
        alpha_deg,
        kw.get("clearance_um", 0.0),
    )
