"""Discrete/random separation in the frequency domain: the deterministic part of a
record (shaft and mesh harmonics, supply-locked motor lines: narrow lines in the
spectrum of the whole record) taken out before the envelope, the random part (a
bearing's impacts, whose slip spreads their carrier over many bins) kept.

Like Antoni & Randall's DRS (MSSP 18 (2004) 89-101) and Smith & Randall's benchmark
(MSSP 64-65 (2015)) it acts on the record's spectrum; instead of their cross-spectral
filter it notches the lines: a bin standing more than `LINE_RATIO` above the median
magnitude of the bins within `MEDIAN_HZ` of it is a discrete line, and it, the
`LEAK_BINS` bins either side, and the bins beyond them down to where the line's leakage
meets that median are set to zero.

Why a notch, and why that wide: a line's bins carry the deterministic part's phase.
Bringing only their magnitude down to the random level beside them (the first form of
this route) kept a deterministic line at that level, and several such lines in one
envelope band still beat against each other: on the healthy CWRU record 97, discrete
lines spaced 108.2 Hz at 865-1298 Hz left a 14 dB comb 0.8 % above BPFO in the squared
envelope spectrum, which read as an outer-race fault. A line off the bin grid leaks
into bins decaying only as 1/distance, tens of bins above the floor for a strong
line, and that leakage beats the same way; notched to where it meets the random level,
what is left of two lines' leakage beats some 40 dB below them (1/k^2 summed from
there on). The random part lost is the notched bins' share of a band.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import binary_dilation, median_filter

from .._errors import ParameterError

MEDIAN_HZ = 5.0  # half-width of the median that is a bin's random level [Hz]
LINE_RATIO = 3.0  # a bin this many times its random level is a discrete line (~10 dB)
LEAK_BINS = 1  # bins either side of a line's bin notched with it, whatever their level


def remove_discrete(x, fs: float, median_hz: float = MEDIAN_HZ, ratio: float = LINE_RATIO):
    """The random part of ``x``: its spectrum with every discrete line (a bin above
    ``ratio`` times the median magnitude of the bins within ``median_hz`` [Hz]) notched
    out, with the bins beside it down to where its leakage meets that median (module
    notes). Same length as ``x``."""
    x = np.asarray(x, dtype=float)
    if not ratio > 1 or not median_hz > 0:
        raise ParameterError(f"ratio must be > 1 and median_hz > 0, got {ratio!r}, {median_hz!r}")
    spec = np.fft.rfft(x - x.mean())
    mag = np.abs(spec)
    width = 2 * max(1, int(round(median_hz * x.size / fs))) + 1
    floor = median_filter(mag, size=width, mode="reflect")
    line = binary_dilation(mag > ratio * floor, iterations=LEAK_BINS)
    while True:  # on to where the line's leakage meets the random level
        grown = line | (binary_dilation(line) & (mag > floor))
        if np.array_equal(grown, line):
            break
        line = grown
    spec[line] = 0.0
    return np.fft.irfft(spec, n=x.size)
