"""Simulation: static equilibrium, the vector field, and the diffrax integration.

The whole run (equilibrium, integration, anti-alias filtering, decimation) is one
jitted program. Only the requested sensor accelerations are saved, once per step;
they are low-pass filtered (windowed-sinc FIR, -6 dB at 0.45 fs) and decimated to
the output rate, as an accelerometer's data acquisition would. A block's background
(`BackgroundTerm`) is drawn at the output rate through the same filter's response
(`decimation_response`), since the acquisition filters the whole signal.
"""

from __future__ import annotations

import dataclasses
import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._errors import ParameterError, SimulationError
from .._model.compiled import Model, build_model
from .._model.rig import Rig, dof_index, validate_rig
from .._model.statics import equilibrium as equilibrium  # the Newton statics, in one place
from .._physics.excitation import draw_excitation
from .._physics.slip import SlipPattern, draw_slip
from .._physics.speed import shaft_angle, tacho_times
from .sensor_path import BACKGROUND_STREAM, add_background, read_channels, saved_dofs
from .solver import RK4

#: Default integration step [s], from the UNSW convergence study (docs/convergence_unsw.json:
#: 6 steps per 48 kHz sample keep the PSD within 0.03 dB and every SES line within 0.01 dB
#: of a dt/4 truth; the criterion is 0.1 dB / 0.5 dB).
DEFAULT_DT = 3.5e-6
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


def vector_field(t, y, model: Model):
    """Equations of motion M a = F_static - K q - C v - G^T g(t, q, v) (pure):
    returns (v, a) for the state y = (q, v) at time t [s]."""
    q, v = y
    return v, model.accel(t, q, v)


def _stepped_field(tau, y, args):
    """`vector_field` in step units: time is an integer count of steps (exact in float32
    too) and each step has length 1. The count runs from -n_steps up to 0, t = (tau +
    n_steps) dt: diffrax merges the steps that end within 100 ULPs of its end time
    into one, and 100 ULPs of 0 is nothing, where 100 ULPs of 3e5 in float32 is 3 steps
    (a 1 s run then lost its last samples to inf)."""
    model, dt, n_steps = args
    q, v = y
    return dt * v, dt * model.accel((tau + n_steps) * dt, q, v)


def draw_slips(rig: Rig, key) -> dict[str, SlipPattern]:
    """Slip patterns of every bearing from one key (blocks in the rig's sorted order)."""
    keys = jax.random.split(key, len(rig.blocks))
    return {
        name: draw_slip(k, b.geometry.n_balls) for (name, b), k in zip(rig.blocks.items(), keys)
    }


def static_equilibrium(rig: Rig, slips=None):
    """Static displacement of ``rig`` [m] and a success flag (see `equilibrium`).

    ``slips`` (`draw_slips`) default to those of key 0; they move the balls only
    slightly, so the equilibrium barely depends on them.
    """
    slips = draw_slips(rig, jax.random.key(0)) if slips is None else slips
    return equilibrium(build_model(rig, slips))


def _lowpass_taps(n_sub: int) -> np.ndarray:
    """Blackman-windowed sinc, -6 dB at 0.45 of the output rate, unit DC gain."""
    n = 2 * FIR_HALF * n_sub + 1
    m = np.arange(n) - (n - 1) / 2
    fc = 0.45 / n_sub  # cycles per integration step
    h = 2 * fc * np.sinc(2 * fc * m) * np.blackman(n)
    return h / h.sum()


def decimation_response(freq, fs: float, n_sub: int) -> np.ndarray:
    """The anti-alias filter's amplitude response |H(f)| at ``freq`` [Hz] for output
    rate ``fs`` [Hz] and ``n_sub`` integration steps per output sample (1: none, all
    ones). The filter is linear-phase and applied to the integration-rate signal, so
    at an output frequency its response is that of the taps at ``f / (fs n_sub)``
    cycles per step. A background at the sensor (`BackgroundTerm`) is seen through
    it as well: a data acquisition filters the accelerometer's whole signal."""
    f = np.asarray(freq, dtype=float)
    if n_sub == 1:
        return np.ones_like(f)
    h = _lowpass_taps(n_sub)
    half = (h.size - 1) // 2  # symmetric taps: H = h0 + 2 sum h_m cos(2 pi m f / (fs n_sub))
    m = np.arange(1, half + 1)
    x = f.reshape(-1) / (fs * n_sub)
    out = np.empty_like(x)
    for i in range(0, x.size, 4096):  # chunks: a long record's grid times the taps
        phase = 2 * np.pi * np.outer(x[i : i + 4096], m)
        out[i : i + 4096] = h[half] + 2.0 * np.cos(phase) @ h[half + 1 :]
    return np.abs(out).reshape(f.shape)


def response_on_rfft_grid(n: int, n_sub: int) -> np.ndarray:
    """`decimation_response` on the FFT grid of ``n`` output samples (``n // 2 + 1``
    values, the grid `background_noise` shapes on), by one zero-padded FFT of the taps:
    the same values as the direct sum, at a long record's length in a small fraction of
    its time."""
    if n_sub == 1:
        return np.ones(n // 2 + 1)
    h = _lowpass_taps(n_sub)
    if n * n_sub < h.size:  # a record shorter than the filter: the FFT would crop the taps
        return decimation_response(np.fft.rfftfreq(n, 1.0), 1.0, n_sub)
    return np.abs(np.fft.rfft(h, n * n_sub)[: n // 2 + 1])


def decimate(x: Float[Array, " n"], n_sub: int) -> Float[Array, " m"]:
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
    slips = draw_slips(rig, slip_key)
    index = dof_index(rig)
    # the channels, and the pedestals that drive their blocks' sensor modes
    sel = np.array([index[c] for c in saved_dofs(rig, plan.channels)])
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
    # the speed profile's record time 0 is the first output sample, after settling
    model = build_model(rig, slips, exc, t_start=plan.n_settle * jnp.asarray(dt))
    q0, eq_ok = equilibrium(model)
    dt = jnp.asarray(dt, dtype=q0.dtype)

    def save(tau, y, args):
        q, v = y
        return args[0].accel_of((tau + args[2]) * args[1], q, v, sel)

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_stepped_field),
        RK4(),
        t0=-float(plan.n_steps),
        t1=0.0,
        dt0=1.0,
        y0=(q0, jnp.zeros_like(q0)),
        args=(model, dt, float(plan.n_steps)),
        stepsize_controller=diffrax.ConstantStepSize(),
        saveat=diffrax.SaveAt(steps=True, fn=save),
        max_steps=plan.n_steps,
        throw=False,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
    )
    # saved values are at step ends: row i is t = (i + 1) dt
    ys = read_channels(rig, plan.channels, sol.ys, dt)  # + sensor modes, from rest
    acc = ys[plan.n_settle - plan.n_pad - 1 : plan.n_steps - 1]
    out = jax.vmap(lambda x: decimate(x, plan.n_sub), in_axes=1, out_axes=1)(acc)
    # the blocks' background at the output rate: its own draws (slips: the key; the
    # bearing force: fold_in 1; a fit's record k: fold_in k, so a small tag would repeat
    # another record's stream); drawn through the anti-alias filter's response, as
    # the impacts were filtered above
    if any(blk.background for blk in rig.blocks.values()):
        out = add_background(
            rig, plan.channels, out, 1.0 / (dt * plan.n_sub),
            jax.random.fold_in(slip_key, BACKGROUND_STREAM),
            response=response_on_rfft_grid(out.shape[0], plan.n_sub),
        )
    ok = eq_ok & (sol.result == diffrax.RESULTS.successful) & jnp.all(jnp.isfinite(out))
    return out, ok


#: Float precisions `simulate` offers, by name.
PRECISIONS = {"float64": jnp.float64, "float32": jnp.float32}


def check_precision(precision: str) -> None:
    """Raise `ParameterError` unless ``precision`` is one of `PRECISIONS`."""
    if precision not in PRECISIONS:
        raise ParameterError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")


def cast_rig(rig: Rig, dtype) -> Rig:
    """``rig`` with every floating-point parameter cast to ``dtype`` (and integers to
    int32 with float32, as JAX without x64 has them)."""
    int_dtype = jnp.int64 if jnp.dtype(dtype) == jnp.float64 else jnp.int32

    def cast(x):
        if isinstance(x, jax.Array) and jnp.issubdtype(x.dtype, jnp.floating):
            return x.astype(dtype)
        if isinstance(x, jax.Array) and jnp.issubdtype(x.dtype, jnp.integer):
            return x.astype(int_dtype)
        return x

    return jax.tree.map(cast, rig)


#: ``trajectory`` compiled once per (rig structure, plan); values never retrace.
run = eqx.filter_jit(trajectory)


class Signal(eqx.Module):
    """A simulated recording.

    Attributes:
        accel: primary sensor acceleration [m/s^2], shape (n,).
        fs: sample rate [Hz].
        channels: acceleration of every requested DOF [m/s^2], by DOF name.
        meta: parameters, fault, seeds and solver settings (JSON-serialisable).
        shaft_angle: the reference shaft's angle at each sample [rad] (zero at the
            start of settling; the angle the inner race and its faults turn through),
            shape (n,) (batches: (batch, n)).
        tacho: once-per-revolution tacho pulse times [s] on the `t` axis (where
            shaft_angle is a multiple of 2 pi); batches: a tuple, one per member.
    """

    accel: np.ndarray
    fs: float
    channels: dict
    meta: dict
    shaft_angle: np.ndarray | None = None
    tacho: np.ndarray | tuple | None = None

    @property
    def t(self) -> np.ndarray:
        """Sample times [s], from the end of the settling time."""
        return np.arange(self.accel.shape[0]) / self.fs


def tacho_channel(rig: Rig, n_out: int, fs: float, t_start: float):
    """(shaft angle [rad] at each of ``n_out`` samples, tacho pulse times [s]) of a
    record that starts at model time ``t_start`` [s], from the closed-form integral
    of the rig's speed profile (float64, whatever the run's precision)."""
    with jax.enable_x64(True):
        p = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), rig.operating.speed)
        hz = float(rig.operating.shaft_hz)
        t = t_start + np.arange(n_out) / fs
        theta = np.asarray(shaft_angle(hz, p, t, t_start), dtype=np.float64)
        pulses = tacho_times(hz, p, t_start, t_start + n_out / fs, t_start)
    return theta, np.asarray(pulses, dtype=np.float64)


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
    precision: str = "float64",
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
        precision: ``"float64"`` (default, validated against the NumPy reference) or
            ``"float32"`` (about 2x faster on a GPU; its PSD and fault-line error
            against float64 is measured by ``benchmarks/perf_precision.py``). Runs
            inside ``jax.enable_x64`` of that precision; JAX's global setting is left
            alone.

    Raises:
        ParameterError: bad input (named).
        SimulationError: the solve failed or gave non-finite values.
    """
    check_precision(precision)
    validate_rig(rig)
    index = dof_index(rig)
    for c in channels:
        if c not in index:
            raise ParameterError(f"unknown channel {c!r}; DOFs: {', '.join(index)}")
    if not (math.isfinite(noise_std) and noise_std >= 0):
        raise ParameterError(f"noise_std must be >= 0, got {noise_std!r}")
    chans = (rig.sensor,) + tuple(c for c in channels if c != rig.sensor)
    plan, dt_used = make_plan(duration, fs, dt=dt, settle=settle, channels=chans)
    with jax.enable_x64(precision == "float64"):
        r = cast_rig(rig, PRECISIONS[precision])
        acc, ok = run(r, jax.random.key(seed), jnp.asarray(dt_used, PRECISIONS[precision]), plan)
        acc = np.asarray(acc, dtype=np.float64)
    if not bool(ok):
        raise SimulationError(
            "simulation failed or produced non-finite values: the step "
            f"dt={dt_used:.3g} s is probably too large for the contact stiffness, or a "
            "contact is too stiff for it (lower dt or the contact sharpness, check kb)"
        )
    if noise_std > 0:
        from .noise import sensor_noise

        noise_key = seed + 1 if noise_seed is None else noise_seed
        acc = acc + sensor_noise(noise_key, *acc.shape, noise_std)
    meta = {
        "rig": rig.name,
        "seed": seed,
        "noise_std": noise_std,
        "noise_seed": noise_seed if noise_seed is not None else seed + 1,
        "duration": duration,
        "fs": fs,
        "dt": dt_used,
        "settle": plan.n_settle * dt_used,
        "solver": "RK4 fixed step (diffrax custom solver, time in integer steps)",
        "sensor": rig.sensor,
        "precision": precision,
    }
    theta, pulses = tacho_channel(rig, plan.n_out, fs, plan.n_settle * dt_used)
    return Signal(
        accel=acc[:, 0],
        fs=float(fs),
        channels={c: acc[:, i] for i, c in enumerate(chans)},
        meta=meta,
        shaft_angle=theta,
        tacho=pulses,
    )


def load_zone_angle(rig: Rig, block: str) -> float:
    """Direction [rad] of a bearing's static shaft-to-housing displacement: the centre
    of its load zone, where an outer-race fault is met by the most heavily loaded balls."""
    from .load_zone import load_zone_direction

    q, _ = static_equilibrium(rig)
    return float(load_zone_direction(rig, q, block))


def static_load_share(rig: Rig, block: str, angle: float) -> float:
    """Static load of a ball of bearing ``block`` at ``angle`` [rad] (as
    `LocalizedFault.angle` counts it; `jaxgear.clock_angle` for CWRU's clock hours), as a
    share of the most loaded ball's: 1 at the centre of the load zone, 0 outside it. An
    outer-race fault where it is 0 meets no loaded ball and makes no impacts."""
    from .load_zone import static_load_share as share

    q, _ = static_equilibrium(rig)
    return float(share(rig, q, block, angle))
