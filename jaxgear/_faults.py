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

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from ._errors import ParameterError
from ._geometry import BearingGeometry, check_value
from ._slip import catmull_rom

KINDS = {"none": 0, "outer": 1, "inner": 2, "ball": 3, "extended_outer": 4, "extended_inner": 5}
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


def fault(
    kind: str = "none",
    width: float = 0.0,
    *,
    depth: float | None = None,
    angle: float | None = None,
    ball: int = 0,
    edge: float = 0.2,
    equal_depths: bool = False,
    seed: int = 0,
    roughness_knots: int | None = None,
) -> LocalizedFault:
    """Build one localized fault.

    Args:
        kind: ``none``, ``outer``, ``inner`` or ``ball``.
        width: slot width 2x [m].
        depth: physical slot depth [m] (default 0.5 mm, the seed's notch); for an
            extended fault the peak roughness depth (default 5 um [A]).
        angle: see `LocalizedFault`; default -pi/2 (bottom) for the outer race, 0
            otherwise.
        ball, edge, equal_depths: see `LocalizedFault`.
        seed: seed of an extended fault's roughness profile.
        roughness_knots: knots of the roughness profile (default `ROUGHNESS_KNOTS` for
            extended faults, 0 otherwise); give every fault of a vmapped batch the same.
    """
    if kind not in KINDS:
        raise ParameterError(f"unknown fault kind {kind!r}; use one of {', '.join(KINDS)}")
    if depth is None:
        depth = 5e-6 if kind.startswith("extended") else 0.5e-3
    check_value("fault width", width, nonneg=True)
    check_value("fault depth", depth, nonneg=True)
    check_value("fault edge", edge, positive=True)
    if not 0 < edge <= 1:
        raise ParameterError(f"fault edge must be in (0, 1], got {edge}")
    if angle is None:
        angle = -np.pi / 2 if kind in ("outer", "extended_outer") else 0.0
    extended = kind.startswith("extended")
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
    if np.any((kind < 0) | (kind > 5)):
        raise ParameterError(f"{where}.kind must be 0..5 ({', '.join(KINDS)}), got {kind}")
    check_value(f"{where}.width", width, nonneg=True)
    check_value(f"{where}.depth", f.depth, nonneg=True)
    db = float(np.asarray(g.d_ball))
    extended = kind >= 4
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
    """Angle wrapped to [-pi, pi)."""
    return jnp.mod(a + jnp.pi, 2.0 * jnp.pi) - jnp.pi


def _sag(r, x):
    """Sagitta r - sqrt(r^2 - x^2) of a chord 2x on a circle of radius r (eqs 8-10)."""
    return r - jnp.sqrt(jnp.maximum(r**2 - x**2, 0.0))


def profile(u, half_width, edge):
    """Gradual depth profile in [0, 1] at angle ``u`` from the fault centre.

    Flat at 1 for |u| < h(1 - edge), raised-cosine taper to 0 at |u| = h.
    """
    pos = half_width > 0
    h = jnp.where(pos, half_width, 1.0)  # NaN-safe for a healthy (width 0) fault
    r = jnp.clip((h - jnp.abs(u)) / (edge * h), 0.0, 1.0)
    return jnp.where(pos, 0.5 - 0.5 * jnp.cos(jnp.pi * r), 0.0)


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


def contact_loss(
    f: LocalizedFault, g: BearingGeometry, phi, shaft_angle, spin_angle
) -> Float[Array, " balls"]:
    """Loss of contact beta_j C_d of each ball, summed over faults [m] (eqs 3, 7).

    Args:
        phi: ball angles [rad], shape (n_balls,).
        shaft_angle: inner-race rotation omega_s t [rad].
        spin_angle: ball spin rotation omega_spin t [rad] (eq 6 without phi_do).
    """
    d_in, d_out = fault_depths(f, g)
    x = 0.5 * f.width
    w_out = x / g.r_outer  # half of eq (11)'s angular width
    w_in = x / g.r_inner
    eq = f.equal_depths
    # rolling element: the ablation gives the inner contact the outer depth and width
    d_in_ball = eq * d_out + (1.0 - eq) * d_in
    w_in_ball = eq * w_out + (1.0 - eq) * w_in

    def one(kind, ball, angle, edge, d_in, d_out, w_in, w_out, w_in_ball, d_in_ball):
        # race faults: outer fixed in space, inner turning with the shaft
        inner = kind == 2
        race_angle = angle + jnp.where(inner, shaft_angle, 0.0)
        race_depth = jnp.where(kind == 1, d_out, jnp.where(inner, d_in, 0.0))
        race_w = jnp.where(inner, w_in, w_out)
        race = race_depth * profile(_wrap(phi - race_angle), race_w, edge)
        # eq (7): outer contact for 0 < phi_s < dphi_do, inner for pi < phi_s < pi+dphi_di
        phi_s = spin_angle + angle
        spall = d_out * profile(_wrap(phi_s - w_out), w_out, edge) + d_in_ball * profile(
            _wrap(phi_s - jnp.pi - w_in_ball), w_in_ball, edge
        )
        on_ball = jnp.arange(g.n_balls) == ball
        return race + jnp.where(on_ball & (kind == 3), spall, 0.0)

    losses = jax.vmap(one)(
        f.kind, f.ball, f.angle, f.edge, d_in, d_out, w_in, w_out, w_in_ball, d_in_ball
    )
    if f.roughness.shape[-1] >= 4:  # static: only trees that hold an extended fault
        losses = losses + jax.vmap(
            lambda kind, angle, edge, width, depth, rough: _extended(
                kind, angle, edge, width, depth, rough, g, phi, shaft_angle
            )
        )(f.kind, f.angle, f.edge, f.width, f.depth, f.roughness)
    return jnp.sum(losses, axis=0)


def _extended(kind, angle, edge, width, depth, rough, g, phi, shaft_angle):
    """Loss of contact over a rough arc of the outer (kind 4) or inner (kind 5) race.

    The depth is ``depth`` times a C1 Catmull-Rom interpolation of the seeded
    roughness knots across the arc, times the usual gradual profile at its ends.
    """
    inner = kind == 5
    radius = jnp.where(inner, g.r_inner, g.r_outer)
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
