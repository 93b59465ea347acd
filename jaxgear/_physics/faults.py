"""Localized bearing faults: outer race, inner race and rolling element (seed eqs 3-11).

A fault is a slot of width 2x along the rolling direction. The loss of contact it
causes (beta_j C_d in eq 3) is the depth to which a ball drops into the slot, limited
by curvature (eqs 8-10): a ball between two convex surfaces (ball on inner race)
drops C_dr + C_di, a ball in the concave outer race C_dr - C_do. The same geometry
holds whether the slot is on the race or on the ball, so race faults use it too; the
physical slot depth ``depth`` caps it. Angular widths follow eq (11).

Over its angular width each fault has a gradual depth profile (flat centre,
raised-cosine edges over a fraction ``edge`` of the half-width), so contact is lost
and regained smoothly (seed s2). Kind, size and position are runtime arrays: a
healthy run is a faulty run of width 0 (or kind 0), and one compiled program serves
every fault type.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from .._errors import ParameterError
from .geometry import BearingGeometry, check_value
from .slip import catmull_rom

INCH = 25.4e-3  # m


@dataclasses.dataclass(frozen=True)
class FaultKind:
    """One fault kind: the one place its code, race and defaults are written.

    Attributes:
        code: the integer stored in `LocalizedFault.kind` (a runtime value: one
            compiled program serves every kind).
        name: the name `fault`, the CLI (``--fault``) and dataset specs take.
        race: where the fault sits: ``"outer"``, ``"inner"``, ``"ball"`` (rolling
            element) or ``""`` (none).
        extended: a rough arc of the race (Sawalhi & Randall Part II), not a slot.
        width: default slot width 2x [m] (localized kinds), the `DEFAULT_FAULT_WIDTH`
            of the CLI and of dataset specs; 0 for extended kinds, see ``arc``.
        arc: extended kinds: default arc as a fraction of the race circumference [-].
        depth: default physical depth [m] (extended: peak roughness depth).
        source: where the defaults come from.
    """

    code: int
    name: str
    race: str
    extended: bool
    width: float
    arc: float
    depth: float
    source: str

    def default_width(self, geometry: BearingGeometry | None = None) -> float:
        """Default width [m]: the slot width, or for an extended kind ``arc`` of the
        race circumference of ``geometry`` (required then)."""
        if not self.extended:
            return self.width
        if geometry is None:
            raise ParameterError(f"the default width of {self.name!r} needs the bearing geometry")
        r = geometry.r_inner if self.race == "inner" else geometry.r_outer
        return float(2 * np.pi * float(np.asarray(r)) * self.arc)


_CWRU = "[S] CWRU's 0.007 in EDM size; depth [A] the seed's notch"
_SEED = "[S] the seed's 0.5 mm notch (s5)"
_ROUGH = "[A] 1/8 of the race circumference, 5 um peak roughness"
# fmt: off
#: Every fault kind, by name. Units: width and depth [m], arc [-] (fraction of the race).
KIND_TABLE: dict[str, FaultKind] = {k.name: k for k in (
    #        code name              race     extended width         arc    depth   source
    FaultKind(0,  "none",           "",      False,   0.0,          0.0,   0.5e-3, "healthy"),
    FaultKind(1,  "outer",          "outer", False,   0.007 * INCH, 0.0,   0.5e-3, _CWRU),
    FaultKind(2,  "inner",          "inner", False,   0.007 * INCH, 0.0,   0.5e-3, _CWRU),
    FaultKind(3,  "ball",           "ball",  False,   0.5e-3,       0.0,   0.5e-3, _SEED),
    FaultKind(4,  "extended_outer", "outer", True,    0.0,          1 / 8, 5e-6,   _ROUGH),
    FaultKind(5,  "extended_inner", "inner", True,    0.0,          1 / 8, 5e-6,   _ROUGH),
)}
# fmt: on
#: Fault kind name -> code (`LocalizedFault.kind`).
KINDS = {k.name: k.code for k in KIND_TABLE.values()}
#: Fault kind code -> its `FaultKind` row.
KIND_BY_CODE = {k.code: k for k in KIND_TABLE.values()}
#: Default taper of a fault's edges: the fraction of the half-width over which the
#: depth falls to zero [-] ([A] numerical smoothness, `fault(edge=)`).
DEFAULT_EDGE = 0.2

#: Default slot width 2x [m] by localized fault kind, from `KIND_TABLE`: race
#: faults take CWRU's 0.007 in EDM size; the rolling-element fault takes the seed's
#: 0.5 mm notch (s5), the paper's case. (Extended kinds: `FaultKind.default_width`.)
DEFAULT_FAULT_WIDTH = {k.name: k.width for k in KIND_TABLE.values() if k.width > 0}
#: Codes of the extended (rough-arc) kinds.
EXTENDED_CODES = tuple(k.code for k in KIND_TABLE.values() if k.extended)
#: Knots of the random roughness profile of an extended fault.
ROUGHNESS_KNOTS = 512  # ~24 um apart over 1/8 of a UNSW inner race: asperity scale


def _farr(x):
    return jnp.atleast_1d(jnp.asarray(x, dtype=float))


def _iarr(x):
    return jnp.atleast_1d(jnp.asarray(x, dtype=int))


class LocalizedFault(eqx.Module):
    """One or more localized faults on one bearing (leading axis: fault index).

    Attributes:
        kind: 0 none, 1 outer race, 2 inner race, 3 rolling element, 4 extended outer
            race, 5 extended inner race (Sawalhi & Randall Part II: a rough arc).
        width: slot width 2x along the rolling direction [m]; 0 is healthy. For an
            extended fault, the arc length of the rough region along the race.
        depth: physical slot depth [m]; the effective loss of contact is
            min(curvature-limited drop of eqs 8-10, depth).
        angle: outer race: fault angle in space [rad] (from +x towards +y; -pi/2 is
            the bottom, the centre of a gravity load zone); inner race: fault angle
            on the inner race at t = 0; rolling element: spall spin angle phi_do at
            t = 0 (eq 6).
        ball: index k of the spalled ball (rolling-element fault).
        edge: fraction of the half-width over which the depth tapers, in (0, 1].
        equal_depths: 1 to give a ball spall the same depth and width on both races
            (the ablation of seed s5.2); 0 for the curvature-dependent eqs 7-11.
        roughness: relative depth in [0, 1] at `ROUGHNESS_KNOTS` points along an
            extended fault's arc, drawn from a seed (shape (faults, knots); knots = 0
            when no fault of the tree is extended, so healthy runs pay nothing).
    """

    kind: Int[Array, " faults"] = eqx.field(converter=_iarr)
    width: Float[Array, " faults"] = eqx.field(converter=_farr)
    depth: Float[Array, " faults"] = eqx.field(converter=_farr)
    angle: Float[Array, " faults"] = eqx.field(converter=_farr)
    ball: Int[Array, " faults"] = eqx.field(converter=_iarr)
    edge: Float[Array, " faults"] = eqx.field(converter=_farr)
    equal_depths: Float[Array, " faults"] = eqx.field(converter=_farr)
    roughness: Float[Array, "faults knots"] = eqx.field(
        converter=lambda x: jnp.asarray(x, dtype=float), default_factory=lambda: jnp.zeros((1, 0))
    )


def clock_angle(hour: float) -> float:
    """The outer-race fault angle [rad] of a clock position, CWRU's convention for its
    outer-race faults: 6 o'clock is the bottom (-pi/2, the centre of a gravity-loaded
    bearing's load zone), 3 o'clock the +x side (0), 12 o'clock the top (pi/2, opposite
    the load zone); angle = pi/2 - hour * pi/6 wrapped to [-pi, pi), as
    `LocalizedFault.angle` counts it (from +x towards +y).

    Args:
        hour: the clock position, a number in [0, 12] (fractions allowed: 4.5).
    """
    ok = isinstance(hour, (int, float, np.integer, np.floating)) and not isinstance(hour, bool)
    if not (ok and math.isfinite(hour) and 0 <= hour <= 12):
        raise ParameterError(f"a fault clock position is an hour in [0, 12], got {hour!r}")
    angle = np.pi / 2 - float(hour) * np.pi / 6
    return float((angle + np.pi) % (2 * np.pi) - np.pi)  # in [-pi, pi)


def clock_hour(angle: float) -> float:
    """The clock position of an outer-race fault angle [rad], `clock_angle`'s inverse:
    an hour in (0, 12], the top read as 12 (CWRU's "12"), not 0."""
    hour = float((3 - float(angle) * 6 / np.pi) % 12)
    return hour if hour > 0 else 12.0


def fault(
    kind: str = "none",
    width: float = 0.0,
    *,
    depth: float | None = None,
    angle: float | None = None,
    ball: int = 0,
    edge: float = DEFAULT_EDGE,
    equal_depths: bool = False,
    seed: int = 0,
    roughness_knots: int | None = None,
) -> LocalizedFault:
    """Build one localized fault (or a healthy one: kind ``none`` or width 0).

    Args:
        kind: a name of `KIND_TABLE`: ``none``, ``outer``, ``inner``, ``ball``,
            ``extended_outer`` or ``extended_inner`` (a rough arc of the race).
        width: slot width 2x [m] (extended: arc length of the rough region); the
            defaults by kind are in `KIND_TABLE` (``jaxgear.DEFAULT_FAULT_WIDTH``).
        depth: physical slot depth [m]; default by kind from `KIND_TABLE` (0.5 mm,
            the seed's notch; extended: peak roughness depth 5 um [A]).
        angle: see `LocalizedFault`; default -pi/2 (bottom) for the outer race, 0
            otherwise.
        ball, edge, equal_depths: see `LocalizedFault`.
        seed: seed of an extended fault's roughness profile.
        roughness_knots: knots of the roughness profile (default `ROUGHNESS_KNOTS` for
            extended faults, 0 otherwise); give every fault of a vmapped batch the same.
    """
    if kind not in KIND_TABLE:
        raise ParameterError(f"unknown fault kind {kind!r}; use one of {', '.join(KINDS)}")
    spec = KIND_TABLE[kind]
    if depth is None:
        depth = spec.depth
    check_value("fault width", width, nonneg=True)
    check_value("fault depth", depth, nonneg=True)
    check_value("fault edge", edge, positive=True)
    if not 0 < edge <= 1:
        raise ParameterError(f"fault edge must be in (0, 1], got {edge}")
    if angle is None:
        angle = -np.pi / 2 if spec.race == "outer" else 0.0
    extended = spec.extended
    if roughness_knots is None:
        roughness_knots = ROUGHNESS_KNOTS if extended else 0
    rough = np.random.default_rng(seed).uniform(0.0, 1.0, (1, int(roughness_knots)))
    return LocalizedFault(
        kind=KINDS[kind] if width > 0 else 0,
        width=width if kind != "none" else 0.0,
        depth=depth,
        angle=angle,
        ball=ball,
        edge=edge,
        equal_depths=float(equal_depths),
        roughness=rough,
    )


def validate_fault(f: LocalizedFault, g: BearingGeometry, where: str = "fault") -> None:
    """Check a fault against the bearing it sits on (concrete values only)."""
    try:
        kind, width = np.asarray(f.kind), np.asarray(f.width, dtype=float)
        ball = np.asarray(f.ball)
    except Exception:
        return
    top = max(KINDS.values())
    if np.any((kind < 0) | (kind > top)):
        raise ParameterError(f"{where}.kind must be 0..{top} ({', '.join(KINDS)}), got {kind}")
    check_value(f"{where}.width", width, nonneg=True)
    check_value(f"{where}.depth", f.depth, nonneg=True)
    db = float(np.asarray(g.d_ball))
    extended = np.isin(kind, EXTENDED_CODES)
    if np.any(extended) and np.asarray(f.roughness).shape[-1] < 4:
        raise ParameterError(f"{where}: an extended fault needs roughness knots (>= 4)")
    if np.any(extended & (width >= np.pi * float(np.asarray(g.r_inner)))):
        raise ParameterError(f"{where}.width: an extended fault must cover less than half the race")
    if np.any(~extended & (width >= db)):
        raise ParameterError(
            f"{where}.width={width.max():.4g} m must be narrower than the ball (d_ball={db:.4g} m)"
        )
    if np.any((ball < 0) | (ball >= g.n_balls)):
        raise ParameterError(f"{where}.ball must be in 0..{g.n_balls - 1}, got {ball}")
    edge = np.asarray(f.edge, dtype=float)
    if np.any((edge <= 0) | (edge > 1)):
        raise ParameterError(f"{where}.edge must be in (0, 1], got {edge}")


def _wrap(a):
    """Angle wrapped to [-pi, pi] (round, not mod: a few times cheaper on the CPU)."""
    return a - (2.0 * jnp.pi) * jnp.round(a * (0.5 / jnp.pi))


def _sag(r, x):
    """Sagitta r - sqrt(r^2 - x^2) of a chord 2x on a circle of radius r (eqs 8-10)."""
    return r - jnp.sqrt(jnp.maximum(r**2 - x**2, 0.0))


#: Taylor coefficients of sin(y)/y in powers of y^2, to y^20: for 0 <= y <= pi/2 the
#: truncation error is below (pi/2)^23/23! ~ 1e-18, below double-precision rounding.
_SIN_TAYLOR = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(11))


def _taper(r):
    """Raised cosine from 0 (r = 0) to 1 (r = 1), for r in [0, 1].

    Evaluated as sin^2(pi r / 2) = (1 - cos(pi r)) / 2 with sin by its Taylor series
    (11 multiply-adds, exactly 0 at r = 0): the fault profiles take it for every ball
    at every evaluation, and a library cosine costs several times more.
    """
    y = (0.5 * jnp.pi) * r
    y2 = y * y
    acc = _SIN_TAYLOR[-1]
    for c in _SIN_TAYLOR[-2::-1]:
        acc = acc * y2 + c
    s = y * acc
    return s * s


def _taper_rate(half_width, edge):
    """1 / (edge h): the slope of the taper coordinate; 0 for a healthy (width 0) fault."""
    pos = half_width > 0
    return jnp.where(pos, 1.0 / (edge * jnp.where(pos, half_width, 1.0)), 0.0)


def profile(u, half_width, edge):
    """Gradual depth profile in [0, 1] at angle ``u`` from the fault centre.

    Flat at 1 for |u| < h(1 - edge), raised-cosine taper to 0 at |u| = h; 0 everywhere
    for h = 0 (NaN-safe).
    """
    return _profile(u, half_width, _taper_rate(half_width, edge))


def _profile(u, half_width, rate):
    """`profile` with its taper rate (`_taper_rate`) precomputed."""
    return _taper(jnp.clip((half_width - jnp.abs(u)) * rate, 0.0, 1.0))


def fault_depths(f: LocalizedFault, g: BearingGeometry):
    """Loss of contact at the inner- and outer-race contacts, eqs (8)-(10) [m].

    Returns:
        (depth_inner, depth_outer): C_dr + C_di and C_dr - C_do, each capped at the
        physical slot depth; shape (faults,).
    """
    x = 0.5 * f.width
    c_dr = _sag(0.5 * g.d_ball, x)
    c_di = _sag(g.r_inner, x)
    c_do = _sag(g.r_outer, x)
    return jnp.minimum(c_dr + c_di, f.depth), jnp.minimum(c_dr - c_do, f.depth)


class FaultArrays(eqx.Module):
    """The faults of one or more bearings in the form the time loop reads them.

    Everything that depends only on parameters (curvature-limited depths, angular
    widths, which contact and which ball a fault acts on) is computed once per run by
    `fault_arrays`; `fault_loss` then does only the time-dependent work. Leading axis:
    fault index; ``on_ball`` is (faults, balls).
    """

    angle: Float[Array, " faults"]
    edge: Float[Array, " faults"]
    inner: Float[Array, " faults"]  # 1 for an inner-race fault (turns with the shaft)
    race_depth: Float[Array, " faults"]  # outer/inner race: loss at the slot centre [m]
    race_w: Float[Array, " faults"]  # its angular half-width [rad]
    race_rate: Float[Array, " faults"]  # its taper rate (`_taper_rate`)
    spall_out: Float[Array, " faults"]  # ball spall: depth at the outer contact [m]
    spall_in: Float[Array, " faults"]  # ball spall: depth at the inner contact [m]
    w_out: Float[Array, " faults"]  # ball spall: angular half-width, outer contact
    w_in: Float[Array, " faults"]  # ball spall: angular half-width, inner contact
    rate_out: Float[Array, " faults"]  # their taper rates
    rate_in: Float[Array, " faults"]
    on_ball: Float[Array, "faults balls"]  # 1 on the spalled ball of a ball fault
    # extended (Part II) faults; None when no fault of the run has roughness knots
    ext: tuple | None = None  # (kind, width, depth, r_inner, r_outer, roughness)


def fault_arrays(f: LocalizedFault, g: BearingGeometry, n_balls: int | None = None) -> FaultArrays:
    """Precompute a bearing's faults (eqs 7-11); ``n_balls`` pads the ball axis."""
    n = g.n_balls if n_balls is None else n_balls
    d_in, d_out = fault_depths(f, g)
    x = 0.5 * f.width
    w_out = x / g.r_outer  # half of eq (11)'s angular width
    w_in = x / g.r_inner
    eq = f.equal_depths
    # rolling element: the ablation gives the inner contact the outer depth and width
    d_in_ball = eq * d_out + (1.0 - eq) * d_in
    w_in_ball = eq * w_out + (1.0 - eq) * w_in
    inner = f.kind == 2
    ball = (f.kind == 3).astype(d_in.dtype)
    race_w = jnp.where(inner, w_in, w_out)
    on_ball = (jnp.arange(n)[None, :] == f.ball[:, None]) & (jnp.arange(n) < g.n_balls)[None, :]
    ext = None
    if f.roughness.shape[-1] >= 4:  # static: only trees that hold an extended fault
        ones = jnp.ones_like(f.width)
        ext = (f.kind, f.width, f.depth, g.r_inner * ones, g.r_outer * ones, f.roughness)
    return FaultArrays(
        angle=f.angle,
        edge=f.edge,
        inner=inner.astype(d_in.dtype),
        race_depth=jnp.where(f.kind == 1, d_out, jnp.where(inner, d_in, 0.0)),
        race_w=race_w,
        race_rate=_taper_rate(race_w, f.edge),
        spall_out=ball * d_out,
        spall_in=ball * d_in_ball,
        w_out=w_out,
        w_in=w_in_ball,
        rate_out=_taper_rate(w_out, f.edge),
        rate_in=_taper_rate(w_in_ball, f.edge),
        on_ball=on_ball.astype(d_in.dtype) * ball[:, None],
        ext=ext,
    )


def fault_loss(fa: FaultArrays, phi, shaft_angle, spin_angle) -> Float[Array, "faults balls"]:
    """Loss of contact beta_j C_d of each ball for each fault [m] (eqs 3, 7).

    Args:
        fa: `fault_arrays` of the faults.
        phi: angles of the balls each fault meets [rad], shape (faults, balls).
        shaft_angle: inner-race rotation omega_s t [rad], shape (faults,).
        spin_angle: ball spin rotation omega_spin t [rad] (eq 6 without phi_do),
            shape (faults,).
    """
    # race faults: outer fixed in space, inner turning with the shaft
    race_angle = fa.angle + fa.inner * shaft_angle
    race = fa.race_depth[:, None] * _profile(
        _wrap(phi - race_angle[:, None]), fa.race_w[:, None], fa.race_rate[:, None]
    )
    # eq (7): outer contact for 0 < phi_s < dphi_do, inner for pi < phi_s < pi+dphi_di;
    # a function of time only, put on the spalled ball by a one-hot mask
    phi_s = spin_angle + fa.angle
    spall = fa.spall_out * _profile(_wrap(phi_s - fa.w_out), fa.w_out, fa.rate_out) + (
        fa.spall_in * _profile(_wrap(phi_s - jnp.pi - fa.w_in), fa.w_in, fa.rate_in)
    )
    loss = race + fa.on_ball * spall[:, None]
    if fa.ext is not None:
        kind, width, depth, r_in, r_out, rough = fa.ext
        loss = loss + jax.vmap(_extended)(
            kind, fa.angle, fa.edge, width, depth, rough, r_in, r_out, phi, shaft_angle
        )
    return loss


def contact_loss(
    f: LocalizedFault, g: BearingGeometry, phi, shaft_angle, spin_angle
) -> Float[Array, " balls"]:
    """Loss of contact beta_j C_d of each ball of one bearing, summed over its faults
    [m] (eqs 3, 7).

    Args:
        phi: ball angles [rad], shape (n_balls,).
        shaft_angle: inner-race rotation omega_s t [rad].
        spin_angle: ball spin rotation omega_spin t [rad] (eq 6 without phi_do).
    """
    fa = fault_arrays(f, g)
    nf = f.kind.shape[0]
    ones = jnp.ones(nf)
    phis = jnp.broadcast_to(phi, (nf,) + jnp.shape(phi))
    return jnp.sum(fault_loss(fa, phis, shaft_angle * ones, spin_angle * ones), axis=0)


def _extended(kind, angle, edge, width, depth, rough, r_inner, r_outer, phi, shaft_angle):
    """Loss of contact over a rough arc of the outer (kind 4) or inner (kind 5) race.

    The depth is ``depth`` times a C1 Catmull-Rom interpolation of the seeded
    roughness knots across the arc, times the usual gradual profile at its ends.
    """
    inner = kind == 5
    radius = jnp.where(inner, r_inner, r_outer)
    half = 0.5 * width / radius
    u = _wrap(phi - angle - jnp.where(inner, shaft_angle, 0.0))
    n = rough.shape[0]
    h = jnp.where(half > 0, half, 1.0)
    x = jnp.clip((u + h) / (2.0 * h), 0.0, 1.0) * (n - 1)  # knot coordinate
    k = jnp.clip(jnp.floor(x).astype(int), 0, n - 2)
    t = x - k.astype(x.dtype)
    p = [rough[jnp.clip(k + i, 0, n - 1)] for i in (-1, 0, 1, 2)]
    r = catmull_rom(*p, t)
    loss = depth * jnp.clip(r, 0.0, 1.0) * profile(u, half, edge)
    return jnp.where(kind >= 4, loss, 0.0)


def combine(*faults: LocalizedFault) -> LocalizedFault:
    """Several faults on one bearing, as one `LocalizedFault` with a longer fault axis."""
    if not faults:
        raise ParameterError("combine needs at least one fault")
    knots = max(f.roughness.shape[-1] for f in faults)

    def pad(r):
        return jnp.pad(r, ((0, 0), (0, knots - r.shape[-1])), constant_values=0.0)

    return LocalizedFault(
        **{
            name: jnp.concatenate([getattr(f, name) for f in faults])
            for name in ("kind", "width", "depth", "angle", "ball", "edge", "equal_depths")
        },
        roughness=jnp.concatenate([pad(f.roughness) for f in faults]),
    )
