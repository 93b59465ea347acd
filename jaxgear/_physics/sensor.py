"""The structural path from a bearing housing to its accelerometer: linear modes.

The seed's model has one resonance per bearing (the sprung mass ``res_y`` on the
pedestal); a real housing and its mounting have several between the bearing and the
sensor (CWRU's drive-end record peaks near 4.1 and 8.5 kHz and at 300-500 Hz). Each
`SensorMode` k is a single-degree-of-freedom oscillator (natural frequency
``w_k = 2 pi freq_hz``, damping ratio ``zeta``) whose base is the pedestal; the sensor
reads the seed's sprung mass plus, for each mode, its damping force per unit mass
``2 zeta_k w_k dz_k/dt`` (z_k the mode's motion relative to the pedestal) scaled by the
modal gain ``g_k``:

    A_s(w) = A_r(w) + sum_k H_k(w) A_p(w),
    H_k(w) = g_k 2 i zeta_k w_k w / (w_k^2 - w^2 + 2 i zeta_k w_k w).

``H_k`` is a resonance of peak ``g_k`` at ``w_k`` (real there), half-power bandwidth
``2 zeta_k w_k``, vanishing far below and far above: each mode adds one peak to the
sensor spectrum and leaves the rest as the seed's model makes it. It is linear and
depends on parameters only, so it is applied to the recorded pedestal acceleration as a
filter (`modal_response`) rather than integrated with the contacts: causal (a
zero-padded FFT convolution from rest) and differentiable in every mode's ``freq_hz``,
``zeta`` and ``gain``. A phenomenological path: every value is [A] (assumed), to be
identified from a measured spectrum.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._errors import ParameterError
from .geometry import check_value


def _arr(x):
    return jnp.asarray(x, dtype=float)


class SensorMode(eqx.Module):
    """One structural mode between a bearing's pedestal and its accelerometer.

    Attributes:
        freq_hz: natural frequency [Hz].
        zeta: damping ratio [-], in (0, 1).
        gain: modal gain [-]: the share of the mode's relative acceleration that the
            sensor reads (signed).
    """

    freq_hz: Float[Array, ""] = eqx.field(converter=_arr)
    zeta: Float[Array, ""] = eqx.field(converter=_arr, default=0.02)
    gain: Float[Array, ""] = eqx.field(converter=_arr, default=0.1)


def validate_mode(name: str, mode: SensorMode, fs_limit: float | None = None) -> None:
    """Raise `ParameterError` for a mode that cannot be a structural resonance."""
    check_value(f"{name}.freq_hz", mode.freq_hz, positive=True)
    check_value(f"{name}.gain", mode.gain)
    z = float(mode.zeta)
    if not (math.isfinite(z) and 0.0 < z < 1.0):
        raise ParameterError(f"{name}.zeta must be in (0, 1), got {z!r}")
    if fs_limit is not None and float(mode.freq_hz) >= fs_limit:
        raise ParameterError(
            f"{name}.freq_hz = {float(mode.freq_hz):g} Hz is above {fs_limit:g} Hz, "
            "where the integration step resolves it"
        )


def mode_frf(freq, freq_hz, zeta, gain):
    """``H_k`` of one mode at frequencies ``freq`` [Hz] (complex)."""
    w = 2.0 * jnp.pi * jnp.asarray(freq)
    wk = 2.0 * jnp.pi * freq_hz
    a, b = wk**2 - w**2, 2.0 * zeta * wk * w  # H = g i b / (a + i b)
    scale = gain / (a**2 + b**2)
    return jax.lax.complex(scale * b * b, scale * a * b)


def modal_response(a_p: Float[Array, " n"], dt, modes: dict[str, SensorMode]):
    """Sum of the modes' sensor contributions [m/s^2] to a pedestal acceleration
    ``a_p`` sampled every ``dt`` [s], from rest at its first sample (linear convolution:
    the FFT is zero-padded to twice the length, so nothing wraps around)."""
    n = a_p.shape[0]
    m = 2 * n
    freq = jnp.fft.rfftfreq(m, d=1.0) / dt  # [Hz]; d in steps keeps the grid exact
    h = sum(mode_frf(freq, md.freq_hz, md.zeta, md.gain) for md in modes.values())
    return jnp.fft.irfft(jnp.fft.rfft(a_p, n=m) * h, n=m)[:n]


# -- the background: vibration that reaches the sensor without passing the bearing --
#
# A real accelerometer also reads what the bearing model leaves out: the motor, the
# dynamometer, the coupling, the bench. On CWRU record 97 the sensor modes alone cannot
# make the record's 0.5-1 kHz power (their drive, the pedestal, is 24 dB below the
# sensor there: `benchmarks/background_modes_feasibility.py`). A `BackgroundTerm` is
# such a source in its simplest stationary form: white Gaussian noise through a
# band-pass resonance, added at the sensor, independent of the bearing and of the
# other terms. Its one-sided PSD is
#
#     S_j(f) = psd_j b^2 / (a^2 + b^2),   a = f_j^2 - f^2,   b = 2 zeta_j f_j f,
#
# (|H_k|^2 of `mode_frf` at unit gain): ``psd_j`` at ``f_j``, half-power bandwidth
# ``2 zeta_j f_j``. Phenomenological: every value is [A] (assumed), to be identified from
# a measured spectrum (`identification.fit_modes`).


class BackgroundTerm(eqx.Module):
    """One band-limited random source read by a bearing block's accelerometer.

    Attributes:
        freq_hz: centre frequency [Hz].
        zeta: damping ratio of its band-pass shape [-], in (0, 1): half-power bandwidth
            ``2 zeta freq_hz``.
        psd: one-sided PSD at the centre [(m/s^2)^2/Hz], >= 0.
    """

    freq_hz: Float[Array, ""] = eqx.field(converter=_arr)
    zeta: Float[Array, ""] = eqx.field(converter=_arr, default=0.05)
    psd: Float[Array, ""] = eqx.field(converter=_arr, default=0.0)


def validate_background(name: str, term: BackgroundTerm) -> None:
    """Raise `ParameterError` for a background term that cannot be a random source."""
    check_value(f"{name}.freq_hz", term.freq_hz, positive=True)
    check_value(f"{name}.psd", term.psd, nonneg=True)
    check_value(f"{name}.zeta", term.zeta, positive=True, lt=("1", 1.0))


def background_shape(freq, freq_hz, zeta):
    """``b^2 / (a^2 + b^2)`` of one term at frequencies ``freq`` [Hz]: 1 at the centre,
    falling off as a resonance's ``|H|^2`` on both sides."""
    f = jnp.asarray(freq)
    a, b = freq_hz**2 - f**2, 2.0 * zeta * freq_hz * f
    return b**2 / (a**2 + b**2)  # freq_hz > 0: never 0 / 0


def background_psd(freq, terms: dict[str, BackgroundTerm]):
    """The one-sided PSD [(m/s^2)^2/Hz] the ``terms`` add at frequencies ``freq`` [Hz]."""
    f = jnp.asarray(freq)
    f = f if jnp.issubdtype(f.dtype, jnp.floating) else f.astype(float)
    return sum(
        (t.psd * background_shape(f, t.freq_hz, t.zeta) for t in terms.values()),
        jnp.zeros_like(f),
    )


def background_noise(
    key, n: int, fs, terms: dict[str, BackgroundTerm], dtype=None, response=None
):
    """``n`` samples at ``fs`` [Hz] of the terms' summed background [m/s^2] (``dtype``:
    default JAX's float): unit white Gaussian noise shaped in the frequency domain, so
    its expected periodogram is `background_psd` on the FFT grid's interior bins (a
    stationary source: a circular filter, no start transient), times ``response ** 2``
    if given (an amplitude response on that grid, ``n // 2 + 1`` values: the
    simulator passes its anti-alias filter's, `jaxgear.decimation_response`). The terms
    are independent, so one draw of their summed PSD is their sum in distribution."""
    w = jax.random.normal(key, (n,), dtype=dtype or float)  # one-sided PSD 2 / fs
    freq = jnp.fft.rfftfreq(n, d=1.0).astype(w.dtype) * fs
    terms = jax.tree.map(lambda x: jnp.asarray(x, w.dtype), terms)
    power = background_psd(freq, terms) * (fs / 2.0)
    on = power > 0  # 0 at DC: the double where keeps the gradient of sqrt finite there
    gain = jnp.where(on, jnp.sqrt(jnp.where(on, power, 1.0)), 0.0)
    if response is not None:
        gain = gain * jnp.asarray(response, w.dtype)
    spec = jnp.fft.rfft(w)
    return jnp.fft.irfft(spec * gain.astype(spec.dtype), n=n)
