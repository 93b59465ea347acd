"""Simulation: static equilibrium, the vector field, and the diffrax integration.

The whole run (equilibrium, integration, anti-alias filtering, decimation) is one
jitted program. Only the requested sensor accelerations are saved, once per step;
they are low-pass filtered (windowed-sinc FIR, -6 dB at 0.45 fs) and decimated to
the output rate, as an accelerometer's data acquisition would.
"""

from __future__ import annotations

import dataclasses
import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float

from ._errors import ParameterError, SimulationError
from ._excitation import draw_excitation, excitation_force
from ._rig import (
    LinearSystem,
    Rig,
    assemble,
    bearing_forces,
    dof_index,
    mesh_forces,
    validate_rig,
)
from ._slip import SlipPattern, draw_slip
from ._solver import RK4

#: Default integration step [s], chosen by the convergence study (docs/convergence.md).
DEFAULT_DT = 2.0e-6
#: Default settling time discarded before recording [s].
DEFAULT_SETTLE = 0.02
#: Half-length of the anti-alias FIR in output samples.
FIR_HALF = 32


@dataclasses.dataclass(frozen=True)
class Plan:
    """Static (compile-time) shape of a simulation: step counts and channels."""

    n_settle: int  # integration steps discarded before recording
    n_sub: int  # integration steps per output sample
    n_out: int  # output samples
    channels: tuple[str, ...]  # DOFs whose acceleration is saved
    dt: float = 0.0  # integration step [s] the counts were made for

    @property
    def n_pad(self) -> int:
        """Steps of FIR half-length simulated beyond each end of the record."""
        return 0 if self.n_sub == 1 else FIR_HALF * self.n_sub

    @property
    def n_steps(self) -> int:
        return self.n_settle + self.n_sub * self.n_out + self.n_pad


def make_plan(
    duration: float,
    fs: float,
    *,
    dt: float = DEFAULT_DT,
    settle: float = DEFAULT_SETTLE,
    channels: tuple[str, ...],
) -> tuple[Plan, float]:
    """Step counts for a run; returns (plan, dt actually used [s]).

    The step is shrunk (never grown) so that an integer number of steps spans
    each output sample. Raises `ParameterError` on bad sizes or an output rate
    above the integration rate.
    """
    for name, v in (("duration", duration), ("fs", fs), ("dt", dt)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ParameterError(f"{name} must be a positive finite number, got {v!r}")
    if not (math.isfinite(settle) and settle >= 0):
        raise ParameterError(f"settle must be >= 0, got {settle!r}")
    if fs * dt > 1.0 + 1e-9:
        raise ParameterError(
            f"output rate fs={fs:g} Hz is above the integration rate 1/dt={1 / dt:g} Hz"
        )
    n_sub = max(1, math.ceil(1.0 / (fs * dt) - 1e-9))
    n_out = int(round(duration * fs))
    if n_out < 2:
        raise ParameterError(f"duration={duration} s gives fewer than 2 samples at fs={fs} Hz")
    dt_used = 1.0 / (fs * n_sub)
    # the filter needs FIR_HALF samples before the record: settling covers them
    # (and one step more: the first saved value is the end of step 1)
    n_settle = max(int(round(settle / dt_used)), FIR_HALF * n_sub + 1 if n_sub > 1 else 1)
    return Plan(n_settle, n_sub, n_out, tuple(channels), dt_used), dt_used


def vector_field(t, y, args):
    """Equations of motion M a = F_static - K q - C v + F_bearing(t, q) + F_mesh
    (+ the random bearing excitation, when ``args`` carries it) (pure)."""
    q, v = y
    rig, slips, lin, index = args[:4]
    f = lin.f_static - lin.k @ q - lin.c @ v + bearing_forces(rig, t, q, slips, index)
    if rig.meshes:
        f = f + mesh_forces(rig, t, q, v, index)
    if len(args) > 4 and args[4] is not None:
        fe = excitation_force(args[4], t)
        for j, name in enumerate(rig.blocks):
            for a, ax in enumerate("xy"):
                f = f.at[index[f"{name}.shaft_{ax}"]].add(fe[j, a])
                f = f.at[index[f"{name}.ped_{ax}"]].add(-fe[j, a])
    return v, f / lin.mass


def draw_slips(rig: Rig, key) -> dict[str, SlipPattern]:
    """Slip patterns of every bearing from one key."""
    keys = jax.random.split(key, len(rig.blocks))
    return {
        name: draw_slip(k, b.geometry.n_balls) for (name, b), k in zip(rig.blocks.items(), keys)
    }


def static_equilibrium(rig: Rig, slips, lin: LinearSystem | None = None):
    """Static displacement q with K q - F_bearing(0, q) - F_mesh(0, q) = F_static [m].

    Faults, bearing and gear, are left out (the state before the first fault is met).
    Newton's method (optimistix) from the linear solution with the bearings
    replaced by stiff springs; differentiable by the implicit function theorem.

    Returns:
        (q, ok): equilibrium and a success flag.
    """
    lin = assemble(rig) if lin is None else lin
    index = dof_index(rig)
    # the state before any fault is met: equilibrium of the healthy bearings (a fault
    # in the load zone at t = 0 makes the contact law only C1, and Newton may stall)
    rig = eqx.tree_at(
        lambda r: [b.fault.width for b in r.blocks.values()],
        rig,
        [jnp.zeros_like(b.fault.width) for b in rig.blocks.values()],
    )
    if rig.meshes:  # likewise the tooth faults (a cracked pair in mesh at t = 0 stalls Newton)
        teeth = lambda r: [x for m in r.meshes.values() for x in (m.spall_depth, m.crack_ratio)]
        rig = eqx.tree_at(teeth, rig, [jnp.zeros_like(x) for x in teeth(rig)])
    k_guess = lin.k
    for name, b in rig.blocks.items():
        # linearised contact: about n/2 balls loaded, 1.5 kb d^0.5 at d ~ 2 um
        kl = 0.75 * b.geometry.n_balls * b.geometry.rows * b.geometry.kb * 2e-6**0.5
        for ax in ("x", "y"):
            i, j = index[f"{name}.shaft_{ax}"], index[f"{name}.ped_{ax}"]
            k_guess = k_guess.at[i, i].add(kl).at[j, j].add(kl)
            k_guess = k_guess.at[i, j].add(-kl).at[j, i].add(-kl)
    for m in rig.meshes.values():
        # linearised mesh at its mean stiffness along delta = rb1 th1 - rb2 th2 + y1 - y2
        rb1, rb2 = m.base_radii
        b = jnp.zeros(lin.mass.shape[0])
        b = b.at[index[m.pinion_rot]].add(rb1).at[index[m.gear_rot]].add(-rb2)
        b = b.at[index[m.pinion_y]].add(1.0).at[index[m.gear_y]].add(-1.0)
        k_guess = k_guess + jnp.mean(m.table.coef[:, 3, :]) * jnp.outer(b, b)
    q0 = jnp.linalg.solve(k_guess, lin.f_static)

    scale = 1.0 / jnp.diag(k_guess)

    def residual(q, _):
        f = lin.f_static - lin.k @ q + bearing_forces(rig, 0.0, q, slips, index)
        if rig.meshes:
            f = f + mesh_forces(rig, 0.0, q, jnp.zeros_like(q), index)
        return f * scale  # force / stiffness: metres, comparable across DOFs

    sol = optx.root_find(
        residual, optx.Newton(rtol=1e-10, atol=1e-16), q0, max_steps=60, throw=False
    )
    return sol.value, sol.result == optx.RESULTS.successful


def _lowpass_taps(n_sub: int) -> np.ndarray:
    """Blackman-windowed sinc, -6 dB at 0.45 of the output rate, unit DC gain."""
    n = 2 * FIR_HALF * n_sub + 1
    m = np.arange(n) - (n - 1) / 2
    fc = 0.45 / n_sub  # cycles per integration step
    h = 2 * fc * np.sinc(2 * fc * m) * np.blackman(n)
    return h / h.sum()


def _decimate(x: Float[Array, " n"], n_sub: int) -> Float[Array, " m"]:
    """Low-pass and keep every n_sub-th sample; x carries the FIR half-length of
    extra samples at both ends, so no output sample sees the record's edge."""
    if n_sub == 1:
        return x
    h = jnp.asarray(_lowpass_taps(n_sub))
    return jax.scipy.signal.fftconvolve(x, h, mode="valid")[::n_sub]


def trajectory(rig: Rig, slip_key, dt, plan: Plan, adjoint=None):
    """Sensor accelerations of one run (pure; jit and vmap it).

    Args:
        rig: parameters (a `Rig` pytree).
        slip_key: PRNG key for ball slip.
        dt: integration step [s].
        plan: static step counts and channels (`make_plan`).
        adjoint: how diffrax differentiates the solve; default
            ``diffrax.RecursiveCheckpointAdjoint()`` (reverse mode: `jax.grad`);
            ``diffrax.ForwardMode()`` for forward mode (`jax.jvp`, `jax.jacfwd`).

    Returns:
        (accel, ok): accelerations [m/s^2], shape (n_out, channels), and a flag that
        is False if equilibrium or the solve failed or produced non-finite values.
    """
    lin = assemble(rig)
    slips = draw_slips(rig, slip_key)
    index = dof_index(rig)
    q0, eq_ok = static_equilibrium(rig, slips, lin)
    sel = np.array([index[c] for c in plan.channels])
    op = rig.operating
    if op.force_band > 0 and plan.dt <= 0:
        raise ParameterError("the random excitation needs a Plan from make_plan (plan.dt)")
    exc = draw_excitation(
        jax.random.fold_in(slip_key, 1),  # slips use the key itself: independent draws
        op.force_psd,
        op.force_band,
        plan.dt * (plan.n_steps + 1),
        len(rig.blocks),
    )
    args = (rig, slips, lin, index, exc)
    contact_dofs = {
        index[f"{name}.{part}_{ax}"]
        for name in rig.blocks
        for part in ("shaft", "ped")
        for ax in "xy"
    }

    def save(t, y, args):
        if contact_dofs.isdisjoint(sel.tolist()):
            # only springs act on these DOFs: skip the bearing contacts
            q, v = y
            f = lin.f_static[sel] - lin.k[sel] @ q - lin.c[sel] @ v
            return f / lin.mass[sel]
        return vector_field(t, y, args)[1][sel]

    ts = dt * jnp.arange(plan.n_steps + 1, dtype=float)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field),
        RK4(),
        t0=ts[0],
        t1=ts[-1],
        dt0=None,
        y0=(q0, jnp.zeros_like(q0)),
        args=args,
        stepsize_controller=diffrax.StepTo(ts=ts),
        saveat=diffrax.SaveAt(steps=True, fn=save),
        max_steps=plan.n_steps,
        throw=False,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
    )
    # saved values are at step ends: row i is t = (i + 1) dt
    acc = sol.ys[plan.n_settle - plan.n_pad - 1 : plan.n_steps - 1]
    out = jax.vmap(lambda x: _decimate(x, plan.n_sub), in_axes=1, out_axes=1)(acc)
    ok = eq_ok & (sol.result == diffrax.RESULTS.successful) & jnp.all(jnp.isfinite(out))
    return out, ok


#: ``trajectory`` compiled once per (rig structure, plan); values never retrace.
run = eqx.filter_jit(trajectory)


class Signal(eqx.Module):
    """A simulated recording.

    Attributes:
        accel: primary sensor acceleration [m/s^2], shape (n,).
        fs: sample rate [Hz].
        channels: acceleration of every requested DOF [m/s^2], by DOF name.
        meta: parameters, fault, seeds and solver settings (JSON-serialisable).
    """

    accel: np.ndarray
    fs: float
    channels: dict
    meta: dict

    @property
    def t(self) -> np.ndarray:
        """Sample times [s], from the end of the settling time."""
        return np.arange(self.accel.shape[0]) / self.fs


def simulate(
    rig: Rig,
    *,
    duration: float = 1.0,
    fs: float = 48000.0,
    dt: float = DEFAULT_DT,
    settle: float = DEFAULT_SETTLE,
    seed: int = 0,
    noise_std: float = 0.0,
    noise_seed: int | None = None,
    channels: tuple[str, ...] = (),
) -> Signal:
    """Simulate a rig and return the sensor acceleration.

    Args:
        rig: the rig's parameters (`jaxgear.rig` builds the built-in ones).
        duration: recorded duration [s], after ``settle``.
        fs: output sample rate [Hz]; the sensor is low-pass filtered (-6 dB at
            0.45 fs) before decimation.
        dt: largest integration step [s] (the default comes from the convergence
            study); shrunk so that an integer number of steps spans a sample.
        settle: time simulated from static equilibrium and discarded [s].
        seed: PRNG seed of the ball slip.
        noise_std: standard deviation of added white measurement noise [m/s^2].
        noise_seed: seed of the noise (default: ``seed + 1``).
        channels: extra DOFs whose acceleration is returned in ``Signal.channels``.

    Raises:
        ParameterError: bad input (named).
        SimulationError: the solve failed or gave non-finite values.
    """
    validate_rig(rig)
    index = dof_index(rig)
    for c in channels:
        if c not in index:
            raise ParameterError(f"unknown channel {c!r}; DOFs: {', '.join(index)}")
    if not (math.isfinite(noise_std) and noise_std >= 0):
        raise ParameterError(f"noise_std must be >= 0, got {noise_std!r}")
    chans = (rig.sensor,) + tuple(c for c in channels if c != rig.sensor)
    plan, dt_used = make_plan(duration, fs, dt=dt, settle=settle, channels=chans)
    acc, ok = run(rig, jax.random.key(seed), jnp.asarray(dt_used), plan)
    acc = np.asarray(acc)
    if not bool(ok):
        raise SimulationError(
            "simulation failed or produced non-finite values: the step "
            f"dt={dt_used:.3g} s is probably too large for the contact stiffness, or a "
            "contact is too stiff for it (lower dt or the contact sharpness, check kb)"
        )
    if noise_std > 0:
        key = jax.random.key(seed + 1 if noise_seed is None else noise_seed)
        acc = acc + noise_std * np.asarray(jax.random.normal(key, acc.shape))
    meta = {
        "rig": rig.name,
        "seed": seed,
        "noise_std": noise_std,
        "noise_seed": noise_seed if noise_seed is not None else seed + 1,
        "duration": duration,
        "fs": fs,
        "dt": dt_used,
        "settle": plan.n_settle * dt_used,
        "solver": "RK4 fixed step (diffrax custom solver)",
        "sensor": rig.sensor,
    }
    return Signal(
        accel=acc[:, 0],
        fs=float(fs),
        channels={c: acc[:, i] for i, c in enumerate(chans)},
        meta=meta,
    )


def load_zone_angle(rig: Rig, block: str) -> float:
    """Direction [rad] of a bearing's static shaft-to-housing displacement: the centre
    of its load zone, where an outer-race fault is met by the most heavily loaded balls."""
    q, _ = static_equilibrium(rig, draw_slips(rig, jax.random.key(0)))
    index = dof_index(rig)
    dx = q[index[f"{block}.shaft_x"]] - q[index[f"{block}.ped_x"]]
    dy = q[index[f"{block}.shaft_y"]] - q[index[f"{block}.ped_y"]]
    return float(jnp.arctan2(dy, dx))
