"""Batches: many rigs of one structure, one compiled program (`jax.vmap` of `trajectory`).

`stack_rigs` puts rigs that differ only in values (fault kind, size and position,
stiffness, speed, load...) on a leading batch axis; faults are padded to a common
shape first (healthy fault slots, roughness knots), so a healthy rig, a ball fault
and an extended race fault stack together. `simulate_batch` runs the stack with one
slip seed per member. For your own vmapped programs (gradients, other outputs) use
`trajectory` directly: it is pure, and ``jax.vmap`` over a stacked rig compiles once.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError, SimulationError
from .._model.rig import Rig, validate_rig
from .._physics.faults import LocalizedFault
from .simulate import (
    DEFAULT_DT,
    DEFAULT_SETTLE,
    PRECISIONS,
    Signal,
    cast_rig,
    check_precision,
    make_plan,
    tacho_channel,
    trajectory,
)


def _pad_fault(f: LocalizedFault, slots: int, knots: int, where: str) -> LocalizedFault:
    """``f`` with healthy fault slots appended up to ``slots`` and its roughness padded
    with zeros up to ``knots`` (only faults that are not extended may be padded: an
    extended fault's profile depends on its knot count)."""
    n, k = f.kind.shape[0], f.roughness.shape[-1]
    if k < knots and np.any(np.asarray(f.kind) >= 4):
        raise ParameterError(
            f"{where}: an extended fault with {k} roughness knots cannot stack with one of "
            f"{knots}; give every extended fault of a batch the same roughness_knots"
        )
    pad = slots - n

    def grow(x, fill):
        return jnp.concatenate([x, jnp.full((pad,) + x.shape[1:], fill, x.dtype)])

    rough = jnp.pad(f.roughness, ((0, 0), (0, knots - k)))
    return LocalizedFault(
        kind=grow(f.kind, 0),
        width=grow(f.width, 0.0),
        depth=grow(f.depth, 0.0),
        angle=grow(f.angle, 0.0),
        ball=grow(f.ball, 0),
        edge=grow(f.edge, 1.0),
        equal_depths=grow(f.equal_depths, 0.0),
        roughness=grow(rough, 0.0),
    )


def stack_rigs(rigs: Sequence[Rig]) -> Rig:
    """Stack rigs of one structure along a new leading axis (for `jax.vmap`).

    Faults are padded first: each block gets as many fault slots (healthy ones added)
    and roughness knots as the most of any rig. Everything else must match in
    structure (same blocks, bearings' ball counts, meshes, sensor); raises
    `ParameterError` otherwise.
    """
    rigs = list(rigs)
    if not rigs:
        raise ParameterError("stack_rigs needs at least one rig")
    names = list(rigs[0].blocks)
    if any(list(r.blocks) != names for r in rigs):
        raise ParameterError("stack_rigs: the rigs have different bearing blocks")
    padded = list(rigs)
    for name in names:
        faults = [r.blocks[name].fault for r in rigs]
        slots = max(f.kind.shape[0] for f in faults)
        knots = max(f.roughness.shape[-1] for f in faults)
        new = [_pad_fault(f, slots, knots, f"blocks.{name}.fault") for f in faults]
        padded = [
            eqx.tree_at(lambda r, name=name: r.blocks[name].fault, r, f)
            for r, f in zip(padded, new)
        ]
    structures = {jax.tree.structure(r) for r in padded}
    if len(structures) > 1:
        raise ParameterError(
            "stack_rigs: the rigs differ in structure (components, ball counts, sensor or "
            "static settings), not only in values"
        )
    shapes = {tuple(np.shape(x) for x in jax.tree.leaves(r)) for r in padded}
    if len(shapes) > 1:
        raise ParameterError("stack_rigs: the rigs' parameters differ in shape")
    return jax.tree.map(lambda *x: jnp.stack(x), *padded)


@eqx.filter_jit
def _batch_run(rigs, keys, dt, plan):
    return jax.vmap(trajectory, in_axes=(0, 0, None, None))(rigs, keys, dt, plan)


def simulate_batch(
    rigs: Sequence[Rig] | Rig,
    *,
    seeds: Sequence[int] | int = 0,
    duration: float = 1.0,
    fs: float = 48000.0,
    dt: float = DEFAULT_DT,
    settle: float = DEFAULT_SETTLE,
    channels: tuple[str, ...] = (),
    precision: str = "float64",
) -> Signal:
    """Simulate many rigs of one structure in one compiled, vmapped program.

    Args:
        rigs: a sequence of rigs (stacked with `stack_rigs`) or an already stacked rig.
        seeds: one slip seed per rig, or one seed for all.
        duration, fs, dt, settle, channels, precision: as in `simulate`.

    Returns:
        A `Signal` whose ``accel`` has shape (batch, samples) and whose ``channels``
        arrays have shape (batch, samples).

    Raises:
        ParameterError: bad input; SimulationError: a member's solve failed (named).
    """
    check_precision(precision)
    stacked = rigs if isinstance(rigs, Rig) else stack_rigs(rigs)
    n = int(jax.tree.leaves(stacked)[0].shape[0])
    first = jax.tree.map(lambda x: x[0], stacked)
    for i in range(n):
        validate_rig(jax.tree.map(lambda x, i=i: x[i], stacked))
    seeds = [int(seeds)] * n if np.ndim(seeds) == 0 else [int(s) for s in seeds]
    if len(seeds) != n:
        raise ParameterError(f"got {len(seeds)} seeds for {n} rigs")
    chans = (first.sensor,) + tuple(c for c in channels if c != first.sensor)
    plan, dt_used = make_plan(duration, fs, dt=dt, settle=settle, channels=chans)
    with jax.enable_x64(precision == "float64"):
        r = cast_rig(stacked, PRECISIONS[precision])
        keys = jnp.stack([jax.random.key(s) for s in seeds])
        acc, ok = _batch_run(r, keys, jnp.asarray(dt_used, PRECISIONS[precision]), plan)
        acc, ok = np.asarray(acc, dtype=np.float64), np.asarray(ok)
    if not ok.all():
        raise SimulationError(
            f"simulation failed or produced non-finite values for batch member(s) "
            f"{np.flatnonzero(~ok).tolist()} (see `simulate` for the usual causes)"
        )
    meta = {
        "rig": first.name,
        "batch": n,
        "seeds": seeds,
        "duration": duration,
        "fs": fs,
        "dt": dt_used,
        "settle": plan.n_settle * dt_used,
        "sensor": first.sensor,
        "precision": precision,
    }
    tach = [
        tacho_channel(jax.tree.map(lambda x, i=i: x[i], stacked), plan.n_out, fs,
                      plan.n_settle * dt_used)
        for i in range(n)
    ]
    return Signal(
        accel=acc[:, :, 0],
        fs=float(fs),
        channels={c: acc[:, :, i] for i, c in enumerate(chans)},
        meta=meta,
        shaft_angle=np.stack([a for a, _ in tach]),
        tacho=tuple(p for _, p in tach),
    )
