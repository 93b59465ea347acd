"""Computed order tracking: angular resampling, order spectra, order-domain envelope.

At a varying speed every shaft-locked line (shaft harmonics, gear mesh, bearing fault
orders) sweeps through frequency, and the spectrum of the record smears it over the
speed range. Resampling the record at equal increments of shaft angle (computed order
tracking, Fyfe & Munck 1997) turns each such line back into a line, at its *order*
(cycles per shaft revolution). The shaft angle comes from

- a tacho (`angle_from_tacho`: once-per-revolution pulse times, interpolated with a
  cubic spline in time),
- a known speed profile (`jaxgear` simulations carry it as ``Signal.shaft_angle``;
  `angle_from_speed` integrates any speed curve), or
- the signal itself (`track_speed`: the ridge of one shaft-locked harmonic, e.g. the
  gear mesh, in a spectrogram; tacho-less tracking).

Anti-aliasing: before resampling, the record is low-passed (FFT domain, raised-cosine
edge) at ``max_order`` times the highest speed, and the angular rate is chosen so that
this cutoff lies below its Nyquist at the lowest speed; no order above the Nyquist
order can fold back. The envelope spectrum in orders (`order_envelope_spectrum`)
band-passes the record in *time* (a structural resonance does not move with speed),
takes the squared envelope and resamples that (Borghesani et al. 2013).

NumPy/SciPy (the resampling grid depends on the data); not for use under jit.
"""

from __future__ import annotations

import numpy as np
import scipy.interpolate
import scipy.signal

from .._errors import ParameterError

#: Default highest order kept [orders] by `order_track` when none is given.
DEFAULT_MAX_ORDER = 50.0


def angle_from_tacho(pulse_times, t, pulses_per_rev: int = 1):
    """Shaft angle [rad] at times ``t`` [s] from tacho pulse times [s].

    Pulse k is at angle 2 pi k / pulses_per_rev (the first pulse at 0); between pulses
    the angle is a cubic spline through them ("not-a-knot"), which is exact for a
    speed that is linear in time up to the spline's error. Outside the pulses the
    spline extrapolates: keep to [first pulse, last pulse] (`order_track` does).
    """
    p = np.asarray(pulse_times, dtype=float).ravel()
    if p.size < 4 or np.any(np.diff(p) <= 0):
        raise ParameterError(f"need >= 4 strictly increasing tacho pulses, got {p.size}")
    theta = 2 * np.pi * np.arange(p.size) / int(pulses_per_rev)
    return scipy.interpolate.CubicSpline(p, theta)(np.asarray(t, dtype=float))


def angle_from_speed(t_speed, speed_hz, t):
    """Shaft angle [rad] at times ``t`` [s], the integral of a speed curve
    ``speed_hz`` [Hz] given at times ``t_speed`` [s] (cubic spline, integrated in closed
    form; zero at ``t_speed[0]``)."""
    s = scipy.interpolate.CubicSpline(np.asarray(t_speed, float), np.asarray(speed_hz, float))
    return 2 * np.pi * s.antiderivative()(np.asarray(t, dtype=float))


def track_speed(
    x,
    fs: float,
    order: float,
    speed_range: tuple[float, float],
    *,
    nperseg: int | None = None,
    max_step: float = 0.05,
):
    """Tacho-less speed estimate: the ridge of the harmonic ``order`` (e.g. the gear
    mesh, z1) in a spectrogram, divided by the order.

    Args:
        x: the record, shape (n,).
        fs: sample rate [Hz].
        order: the tracked harmonic's order [cycles / rev].
        speed_range: (lowest, highest) shaft speed [Hz] to search between.
        nperseg: STFT segment length (default: ~8 periods of the slowest harmonic,
            at least 256 samples).
        max_step: largest relative speed change from one frame to the next [-]; the
            ridge is followed from the frame where it is strongest.

    Returns:
        (t, speed): frame centre times [s] and shaft speed [Hz] (parabolic
        interpolation of the ridge bin).
    """
    x = np.asarray(x, dtype=float)
    lo, hi = map(float, speed_range)
    if not (0 < lo < hi):
        raise ParameterError(f"speed_range must be 0 < low < high [Hz], got {speed_range!r}")
    if nperseg is None:
        nperseg = int(2 ** np.ceil(np.log2(max(256, 8 * fs / (order * lo)))))
    nperseg = min(nperseg, x.size)
    f, t, z = scipy.signal.stft(x, fs, nperseg=nperseg, noverlap=nperseg * 3 // 4)
    mag = np.abs(z)
    band = (f >= order * lo) & (f <= order * hi)
    if band.sum() < 3:
        raise ParameterError("speed_range spans fewer than 3 spectrogram bins: raise nperseg")
    idx = np.flatnonzero(band)
    ridge = np.zeros(t.size, dtype=int)
    start = int(np.argmax(mag[idx].max(axis=0)))
    ridge[start] = idx[np.argmax(mag[idx, start])]
    df = f[1] - f[0]
    for step in (1, -1):  # follow the ridge forwards and backwards from its peak
        k = start + step
        while 0 <= k < t.size:
            prev = ridge[k - step]
            w = max(1, int(np.ceil(max_step * f[prev] / df)))
            cand = idx[(idx >= prev - w) & (idx <= prev + w)]
            ridge[k] = cand[np.argmax(mag[cand, k])] if cand.size else prev
            k += step
    # parabolic interpolation of each frame's peak (log magnitude)
    j = np.clip(ridge, 1, f.size - 2)
    cols = np.arange(t.size)
    a, b, c = (np.log(mag[j + d, cols] + 1e-300) for d in (-1, 0, 1))
    den = a - 2 * b + c
    delta = np.where(np.abs(den) > 0, 0.5 * (a - c) / np.where(den == 0, 1.0, den), 0.0)
    return t, (f[j] + np.clip(delta, -0.5, 0.5) * df) / order


def _lowpass(x, fs: float, f_pass: float, f_stop: float):
    """Zero-phase FFT-domain low-pass: 1 below f_pass, raised-cosine to 0 at f_stop;
    the record is mirrored first so its ends do not wrap into each other."""
    n = x.size
    ext = np.concatenate([x, x[::-1]])
    f = np.abs(np.fft.rfftfreq(2 * n, 1.0 / fs))
    u = np.clip((f - f_pass) / max(f_stop - f_pass, 1e-12), 0.0, 1.0)
    gain = 0.5 * (1.0 + np.cos(np.pi * u))
    return np.fft.irfft(np.fft.rfft(ext) * gain, 2 * n)[:n]


def order_track(
    x,
    fs: float,
    angle,
    *,
    max_order: float = DEFAULT_MAX_ORDER,
    samples_per_rev: int | None = None,
    whole_revs: bool = True,
):
    """Resample ``x`` at equal shaft-angle increments (computed order tracking).

    Args:
        x: the record, shape (n,), sampled at ``fs`` [Hz].
        angle: the shaft angle [rad] at each sample (``Signal.shaft_angle``,
            `angle_from_tacho`, `angle_from_speed`), increasing.
        max_order: highest order kept unattenuated [orders]; the record is low-passed
            at ``max_order`` x the highest speed (raised-cosine edge to 1.25 times
            that) before resampling.
        samples_per_rev: angular sample rate [1 / rev]; default the smallest even
            number at which whatever the filter lets through at the lowest speed folds
            to orders above every order it lets through at the highest (nothing aliases
            onto an order that is kept).
        whole_revs: keep a whole number of revolutions (an order spectrum of the
            result then has bins at multiples of 1 / revs).

    Returns:
        (revs, y, samples_per_rev): the angle of each output sample [rev] (from the
        first sample's angle), the resampled record, and its angular rate.

    Raises:
        ParameterError: an angle that does not increase, or an angular rate too low.
    """
    x, angle = np.asarray(x, dtype=float), np.asarray(angle, dtype=float)
    if x.shape != angle.shape or x.ndim != 1:
        raise ParameterError(f"x and angle must be 1-d of one length, got {x.shape}, {angle.shape}")
    if np.any(np.diff(angle) <= 0):
        raise ParameterError("the shaft angle must increase at every sample (speed > 0)")
    speed = np.gradient(angle, 1.0 / fs) / (2 * np.pi)  # [Hz]
    f_lo, f_hi = float(speed.min()), float(speed.max())
    f_pass, f_stop = max_order * f_hi, 1.25 * max_order * f_hi
    if f_stop >= 0.5 * fs:
        raise ParameterError(
            f"max_order={max_order:g} at the highest speed {f_hi:.4g} Hz needs "
            f"{f_stop:.4g} Hz, above the Nyquist {0.5 * fs:.4g} Hz: lower max_order"
        )
    # at speed f the filtered record holds orders up to f_stop / f, folded about the
    # Nyquist to spr - f_stop / f: above every kept order (f_stop / f_hi) when
    need = f_stop / f_lo + f_stop / f_hi
    spr = int(2 * np.ceil(need / 2)) if samples_per_rev is None else int(samples_per_rev)
    if spr < need:
        raise ParameterError(
            f"samples_per_rev={spr} aliases: max_order={max_order:g} over speeds "
            f"{f_lo:.4g}-{f_hi:.4g} Hz needs >= {need:.4g}"
        )
    y = _lowpass(x - x.mean(), fs, f_pass, f_stop) + x.mean()
    revs_total = (angle[-1] - angle[0]) / (2 * np.pi)
    n_rev = np.floor(revs_total) if whole_revs else revs_total
    m = int(np.floor(n_rev * spr))
    revs = np.arange(m) / spr
    t = np.arange(x.size) / fs
    # the time of each angle sample (the inverse of the monotonic angle), then y there
    t_at = scipy.interpolate.CubicSpline(angle, t)(angle[0] + 2 * np.pi * revs)
    return revs, scipy.interpolate.CubicSpline(t, y)(t_at), spr


def order_spectrum(y, samples_per_rev: int, *, window: str = "hann"):
    """Amplitude spectrum of an angle-domain record over orders.

    Returns:
        (orders [1/rev], amplitude): a sinusoid of amplitude A at order k gives A at
        its bin (window's coherent gain removed).
    """
    y = np.asarray(y, dtype=float)
    w = scipy.signal.get_window(window, y.size, fftbins=True)
    spec = np.abs(np.fft.rfft((y - y.mean()) * w)) * 2.0 / w.sum()
    return np.fft.rfftfreq(y.size, 1.0 / samples_per_rev), spec


def peak_order(orders, spectrum, order: float, tol: float = 0.5):
    """(order, amplitude) of the largest line within ``order +- tol``, refined by a
    parabola through the log magnitudes of its bin and neighbours (a Hann window's
    main lobe is near-Gaussian, so this recovers the line between bins)."""
    orders, s = np.asarray(orders), np.asarray(spectrum)
    near = np.flatnonzero(np.abs(orders - order) <= tol)
    if near.size == 0:
        raise ParameterError(f"no bins within {tol} of order {order}")
    k = int(near[np.argmax(s[near])])
    if k == 0 or k == s.size - 1:
        return float(orders[k]), float(s[k])
    a, b, c = np.log(s[k - 1 : k + 2] + 1e-300)
    den = a - 2 * b + c
    d = 0.5 * (a - c) / den if den != 0 else 0.0
    d = float(np.clip(d, -0.5, 0.5))
    return float(orders[k] + d * (orders[1] - orders[0])), float(np.exp(b - 0.25 * (a - c) * d))


def order_envelope_spectrum(
    x,
    fs: float,
    angle,
    band: tuple[float, float],
    *,
    max_order: float = DEFAULT_MAX_ORDER,
    samples_per_rev: int | None = None,
):
    """Squared envelope spectrum over orders: band-pass ``x`` to ``band`` [Hz] (time
    domain, FFT), square the envelope, order-track it (`order_track`) and take
    |DFT(env^2 - mean)| / N, the normalisation of `squared_envelope_spectrum`.

    Returns:
        (orders [1/rev], SES magnitude [unit^2]).
    """
    from ._spectra import analytic_band

    x = np.asarray(x, dtype=float)
    env2 = np.abs(np.asarray(analytic_band(x, fs, band))) ** 2
    _, e, spr = order_track(env2, fs, angle, max_order=max_order, samples_per_rev=samples_per_rev)
    e = e - e.mean()
    return np.fft.rfftfreq(e.size, 1.0 / spr), np.abs(np.fft.rfft(e)) / e.size


def order_map(x, fs: float, angle, *, max_order: float = DEFAULT_MAX_ORDER, revs_per_frame=8):
    """Order map: order spectra of successive frames of ``revs_per_frame`` revolutions
    (half overlapping) against the mean shaft speed of each frame.

    Returns:
        (speed [Hz] per frame, orders [1/rev], amplitude (frames, orders)).
    """
    revs, y, spr = order_track(x, fs, angle, max_order=max_order)
    n = int(revs_per_frame * spr)
    if y.size < n:
        raise ParameterError(f"record holds fewer than {revs_per_frame} revolutions")
    t = np.arange(len(np.asarray(x))) / fs
    t_rev = scipy.interpolate.CubicSpline(np.asarray(angle, float), t)(
        float(np.asarray(angle)[0]) + 2 * np.pi * revs
    )
    starts = range(0, y.size - n + 1, n // 2)
    rows, speeds = [], []
    for s in starts:
        orders, a = order_spectrum(y[s : s + n], spr)
        rows.append(a)
        speeds.append((n - 1) / spr / (t_rev[s + n - 1] - t_rev[s]))
    return np.asarray(speeds), orders, np.asarray(rows)
