"""Order tracking against synthetic chirps whose orders and amplitudes are known."""

import numpy as np
import pytest

import jaxgear as jg
from jaxgear._physics.speed import ramp, shaft_angle, sine_speed, tacho_times
from jaxgear.diagnostics._orders import (
    angle_from_speed,
    angle_from_tacho,
    order_envelope_spectrum,
    order_map,
    order_spectrum,
    order_track,
    peak_order,
    track_speed,
)

FS = 5000.0
DUR = 6.0
# (order, amplitude) of the test chirp: off the order bins on purpose
LINES = ((3.37, 1.0), (7.81, 0.3), (12.5, 0.05))


def _chirp(profile=("ramp", 5.0, 15.0)):
    """A record of shaft-locked sinusoids during a run-up, its angle and tacho."""
    t = np.arange(int(DUR * FS)) / FS
    hz, p = ramp(profile[1], profile[2], DUR) if profile[0] == "ramp" else sine_speed(*profile[1:])
    theta = np.asarray(shaft_angle(hz, p, t))
    x = sum(a * np.cos(k * theta + 0.3 * k) for k, a in LINES)
    return t, x, theta, np.asarray(tacho_times(hz, p, 0.0, DUR)), (hz, p)


@pytest.mark.parametrize("source", ["exact", "tacho", "speed"])
@pytest.mark.parametrize("profile", [("ramp", 5.0, 15.0), ("sine", 10.0, 0.1, 1.0)])
def test_order_lines_of_a_chirp(source, profile):
    """Each order within 0.01 and its amplitude within 0.5 dB, whatever the angle's
    source: the closed form, a once-per-rev tacho, or a sampled speed curve."""
    t, x, theta, pulses, (hz, p) = _chirp(profile)
    if source == "exact":
        angle, keep = theta, slice(None)
    elif source == "tacho":
        keep = (t >= pulses[0]) & (t <= pulses[-1])
        angle = angle_from_tacho(pulses, t[keep])
    else:
        ts = np.linspace(0, DUR, 200)
        angle = angle_from_speed(ts, hz * np.asarray(_factor(p, ts)), t)
        keep = slice(None)
    _, y, spr = order_track(x[keep], FS, angle, max_order=20.0)
    orders, amp = order_spectrum(y, spr)
    for k, a in LINES:
        o, got = peak_order(orders, amp, k, tol=0.2)
        assert abs(o - k) < 0.01, (k, o)
        assert abs(20 * np.log10(got / a)) < 0.5, (k, got, a)
    # the plain spectrum of the same record smears the first line: it loses > 10 dB
    if profile[0] == "ramp":
        spec = np.abs(np.fft.rfft(x * np.hanning(x.size))) * 2 / np.hanning(x.size).sum()
        assert spec.max() < 0.3 * LINES[0][1]


def _factor(p, ts):
    from jaxgear._physics.speed import shaft_speed

    return np.asarray(shaft_speed(1.0, p, ts))


def test_anti_aliasing_keeps_high_orders_out():
    """An order above the angular Nyquist must not fold into the kept orders."""
    t, x, theta, _, _ = _chirp()
    high = 0.5 * np.cos(121.0 * theta)  # 605-1815 Hz: in the record, above the filter
    _, y, spr = order_track(x + high, FS, theta, max_order=20.0, samples_per_rev=128)
    orders, amp = order_spectrum(y, spr)
    alias = spr - 121.0  # order 7 without the filter
    assert alias < 20.0
    _, a = peak_order(orders, amp, alias, tol=0.2)
    assert a < 1e-3
    # the kept lines are untouched
    _, a1 = peak_order(orders, amp, 3.37, tol=0.2)
    assert abs(20 * np.log10(a1)) < 0.5
    with pytest.raises(jg.ParameterError, match="aliases"):
        order_track(x, FS, theta, max_order=20.0, samples_per_rev=16)


def test_tacho_less_tracking_follows_a_harmonic():
    """The ridge of a strong order-32 line (a gear mesh) gives the speed within 1 %,
    and order tracking on that estimate recovers the lines as with the tacho."""
    t, x, theta, _, (hz, p) = _chirp()
    x = x + np.cos(32.0 * theta)
    tf, sp = track_speed(x, FS, 32.0, (4.0, 16.0))
    true = hz * _factor(p, tf)
    inner = (tf > 0.3) & (tf < DUR - 0.3)
    assert np.max(np.abs(sp[inner] / true[inner] - 1)) < 0.01
    angle = angle_from_speed(tf, sp, t)
    _, y, spr = order_track(x, FS, angle, max_order=20.0)
    o, a = peak_order(*order_spectrum(y, spr), 7.81, tol=0.2)
    assert abs(o - 7.81) < 0.02 and abs(20 * np.log10(a / 0.3)) < 1.0


def test_order_envelope_spectrum_of_a_modulated_carrier():
    """Impulse-like modulation at order 4.3 of a fixed-frequency carrier (a resonance
    excited once per fault passage): the order-domain SES peaks at 4.3."""
    t, _, theta, _, _ = _chirp()
    env = 1.0 + np.cos(4.3 * theta)
    x = env * np.cos(2 * np.pi * 1200.0 * t)
    orders, ses = order_envelope_spectrum(x, FS, theta, (900.0, 1500.0), max_order=12.0)
    o, _ = peak_order(orders, ses, 4.3, tol=0.3)
    assert abs(o - 4.3) < 0.01
    # env^2 = (1 + cos)^2 = 1.5 + 2 cos + 0.5 cos 2: the 4.3 line is 2 / 2 in |DFT| / N;
    # its power summed over the rectangular window's leakage (+-4 bins) is scalloping-free
    k = int(np.argmin(np.abs(orders - 4.3)))
    a = np.sqrt(np.sum(ses[k - 4 : k + 5] ** 2))
    assert abs(20 * np.log10(a / 1.0)) < 0.5


def test_order_map_speeds():
    t, x, theta, _, (hz, p) = _chirp()
    speeds, orders, rows = order_map(x, FS, theta, max_order=20.0)
    assert rows.shape == (speeds.size, orders.size)
    # the first frame's mean speed: 8 revolutions over the time theta takes to turn
    # them, 5 t + (10 / 6 / 2) t^2 = 8 (8 / 8 revs from 1/spr sample to sample)
    c = 10.0 / DUR / 2
    t8 = (-5.0 + np.sqrt(25.0 + 4 * c * 8.0)) / (2 * c)
    assert abs(speeds[0] - 8.0 / t8) < 0.01
    assert 14.0 < speeds.max() <= 15.0
    assert np.all(np.diff(speeds) > 0)


def test_bad_angles():
    with pytest.raises(jg.ParameterError, match="increase"):
        order_track(np.zeros(100), FS, -np.arange(100.0))
    with pytest.raises(jg.ParameterError, match="tacho"):
        angle_from_tacho([0.1, 0.05, 0.2, 0.3], [0.1])
