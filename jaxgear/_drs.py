"""Separating the deterministic part of a vibration record from its random part.

Smith & Randall's CWRU benchmark (MSSP 64-65 (2015) 100-131) removes the discrete
(shaft- and supply-locked) components before the envelope analysis, since a bearing
signal is random (cyclostationary: its impacts jitter by the rolling elements' slip).

`drs` is the frequency-domain discrete/random separation of Antoni & Randall (MSSP 18
(2004) 89-101): a component is deterministic where the record and the record delayed
by ``delay`` seconds stay coherent, so the gain G(f) = |S_{x,x_d}(f)| / S_xx(f) (Welch
averages, x_d the delayed record) is near 1 at discrete lines and near 0 for random
content (its estimation bias sqrt(pi / 4K), K segments, is taken off). The record's own
spectrum is then split by that gain:
deterministic = G X, random = (1 - G) X (zero phase, no filter delay).
"""

from __future__ import annotations

import numpy as np


def drs_gain(x, fs: float, nperseg: int | None = None, delay: float | None = None):
    """(frequencies [Hz], gain G in [0, 1]) of the discrete/random separation.

    Args:
        nperseg: Welch segment (default the power of two nearest 0.5 s, at most a
            quarter of the record). delay: seconds (default one segment: a
            segment and its delayed copy share no sample, so random content, the
            bearing's included, is incoherent between them).
    """
    x = np.asarray(x, dtype=float)
    x = x - x.mean()
    n = x.size
    if nperseg is None:
        nperseg = int(2 ** round(np.log2(0.5 * fs)))
        nperseg = max(256, min(nperseg, 2 ** int(np.log2(max(n // 4, 256)))))
    d = int(round(delay * fs)) if delay is not None else nperseg
    d = max(1, min(d, n // 4))
    a, b = x[d:], x[:-d]  # a(t) = x(t), b(t) = x(t - d)
    step = nperseg // 2
    m = 1 + (a.size - nperseg) // step
    idx = np.arange(m)[:, None] * step + np.arange(nperseg)[None, :]
    w = np.hanning(nperseg)
    fa = np.fft.rfft(a[idx] * w, axis=-1)
    fb = np.fft.rfft(b[idx] * w, axis=-1)
    sab = np.mean(fa * np.conj(fb), axis=0)
    saa = np.mean(np.abs(fa) ** 2, axis=0)
    sbb = np.mean(np.abs(fb) ** 2, axis=0)
    g = np.abs(sab) / np.maximum(np.sqrt(saa * sbb), 1e-300)
    bias = np.sqrt(np.pi / (4 * m))  # mean |coherence| of incoherent records, m segments
    g = (g - bias) / (1 - bias)
    return np.fft.rfftfreq(nperseg, 1.0 / fs), np.clip(g, 0.0, 1.0)


def drs(x, fs: float, nperseg: int | None = None, delay: float | None = None):
    """(random part, deterministic part) of ``x`` by frequency-domain DRS."""
    x = np.asarray(x, dtype=float)
    mean = x.mean()
    f, g = drs_gain(x, fs, nperseg, delay)
    spec = np.fft.rfft(x - mean)
    gain = np.interp(np.fft.rfftfreq(x.size, 1.0 / fs), f, g)
    det = np.fft.irfft(spec * gain, n=x.size)
    return x - mean - det, det + mean
