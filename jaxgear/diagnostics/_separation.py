"""Discrete/random separation in the frequency domain: the deterministic part of a
record (shaft and mesh harmonics, supply-locked motor lines: narrow lines in the
spectrum of the whole record) taken out before the envelope, the random part (a
bearing's impacts, whose slip spreads their carrier over many bins) kept.

Like Antoni & Randall's DRS (MSSP 18 (2004) 89-101) and Smith & Randall's benchmark
(MSSP 64-65 (2015)) it acts on the record's spectrum; instead of their cross-spectral
filter it edits the magnitude: a bin standing more than `LINE_RATIO` above the median
magnitude of the bins within `MEDIAN_HZ` of it is a discrete line, and its magnitude
is set to that median, its phase kept (the random part's level in that bin).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import median_filter

from .._errors import ParameterError

MEDIAN_HZ = 5.0  # half-width of the median that is a bin's random level [Hz]
LINE_RATIO = 3.0  # a bin this many times its random level is a discrete line (~10 dB)


def remove_discrete(x, fs: float, median_hz: float = MEDIAN_HZ, ratio: float = LINE_RATIO):
    """The random part of ``x``: its spectrum with every discrete line (a bin above
    ``ratio`` times the median magnitude of the bins within ``median_hz`` [Hz]) brought
    down to that median, phases kept (module notes). Same length as ``x``."""
    x = np.asarray(x, dtype=float)
    if not ratio > 1 or not median_hz > 0:
        raise ParameterError(f"ratio must be > 1 and median_hz > 0, got {ratio!r}, {median_hz!r}")
    spec = np.fft.rfft(x - x.mean())
    mag = np.abs(spec)
    width = 2 * max(1, int(round(median_hz * x.size / fs))) + 1
    floor = median_filter(mag, size=width, mode="reflect")
    line = mag > ratio * floor
    scale = np.ones_like(mag)
    scale[line] = floor[line] / mag[line]
    return np.fft.irfft(spec * scale, n=x.size)
