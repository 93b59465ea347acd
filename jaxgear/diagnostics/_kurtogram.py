"""Spectral kurtosis and the fast kurtogram (Antoni, MSSP 21 (2007) 108-124).

`spectral_kurtosis` is the STFT estimator SK(f) = <|X|^4> / <|X|^2>^2 - 2 (zero for
Gaussian noise). `kurtogram` evaluates the kurtosis of the complex envelope of every
band of Antoni's 1/3-binary tree (levels 0, 1, 1.6, 2, 2.6, ...: 2^k bands at level k,
3 2^(k-1) at level k + 0.6). Each band is taken with an ideal FFT-domain filter and
critically sampled (the band's DFT bins, inverse-transformed at baseband), instead of
Antoni's quasi-analytic FIR tree: the same grid and estimator, exact band edges.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError


def _step(nperseg: int, overlap: float) -> int:
    """Hop between STFT segments [samples]."""
    return max(1, int(nperseg * (1 - overlap)))


def _starts(n: int, nperseg: int, step: int) -> np.ndarray:
    """Start index of each STFT segment of an n-sample record."""
    return np.arange(1 + (n - nperseg) // step) * step


def _stft_power(x, nperseg: int, overlap: float):
    """|STFT|^2 with a Hann window: (segment start indices, power (segments, bins))."""
    x = jnp.asarray(x)
    step = _step(nperseg, overlap)
    return _starts(x.shape[-1], nperseg, step), _power(x, nperseg, step)


# one jitted program per record length (eager operations would each compile per length)
@functools.partial(jax.jit, static_argnums=(1, 2))
def _power(x, nperseg: int, step: int):
    idx = _starts(x.shape[-1], nperseg, step)[:, None] + np.arange(nperseg)[None, :]
    return jnp.abs(jnp.fft.rfft(x[idx] * np.hanning(nperseg), axis=-1)) ** 2


@functools.partial(jax.jit, static_argnums=(1, 2))
def _sk(x, nperseg: int, step: int):
    spec = _power(x, nperseg, step)
    return jnp.mean(spec**2, axis=0) / jnp.mean(spec, axis=0) ** 2 - 2.0


def spectral_kurtosis(x, fs: float, nperseg: int = 256, overlap: float = 0.75):
    """STFT-based spectral kurtosis; returns (frequencies [Hz], SK) (JAX, jit-safe)."""
    return np.fft.rfftfreq(nperseg, 1.0 / fs), _sk(jnp.asarray(x), nperseg, _step(nperseg, overlap))


def spectrogram(x, fs: float, nperseg: int = 256, overlap: float = 0.75):
    """Power spectrogram |STFT|^2 (Hann); returns (times [s], frequencies [Hz], S)."""
    starts, s = _stft_power(x, nperseg, overlap)
    return (starts + nperseg / 2) / fs, np.fft.rfftfreq(nperseg, 1.0 / fs), s


@dataclasses.dataclass(frozen=True)
class Kurtogram:
    """Kurtogram result.

    Attributes:
        levels: tree levels (0, 1, 1.6, 2, ...).
        kurtosis: list per level of the band kurtoses (length = number of bands).
        band: the chosen (low, high) band [Hz]; centre and bandwidth follow.
        level: the chosen level. value: its kurtosis.
    """

    levels: tuple[float, ...]
    kurtosis: tuple[np.ndarray, ...]
    band: tuple[float, float]
    level: float
    value: float
    fs: float
    ranked: tuple = ()  # (kurtosis, band) of the eligible bands, most impulsive first

    def top(self, n: int) -> list[tuple[tuple[float, float], float]]:
        """The n most impulsive eligible bands, as (band, kurtosis), distinct bands."""
        out = []
        for k, b in self.ranked:
            if all(b[1] <= o[0][0] or b[0] >= o[0][1] for o in out):  # not overlapping
                out.append((b, k))
            if len(out) == n:
                break
        return out

    @property
    def centre(self) -> float:
        return 0.5 * (self.band[0] + self.band[1])

    @property
    def bandwidth(self) -> float:
        return self.band[1] - self.band[0]


def envelope_kurtosis(band_spectrum) -> float:
    """Kurtosis <|c|^4> / <|c|^2>^2 - 2 of the complex envelope c whose DFT bins are
    ``band_spectrum``; NaN for a band with fewer than 2 bins or no energy."""
    band_spectrum = np.asarray(band_spectrum)
    if band_spectrum.size < 2:
        return float("nan")
    p = np.abs(np.fft.ifft(band_spectrum)) ** 2  # complex envelope at baseband
    m = np.mean(p)
    return float(np.mean(p**2) / m**2 - 2.0) if m > 0 else float("nan")


def kurtogram(x, fs: float, max_level: int = 6, min_bandwidth: float = 0.0) -> Kurtogram:
    """Fast kurtogram of ``x``; the best band maximises the envelope kurtosis.

    Args:
        max_level: deepest integer level (bandwidth fs / 2^(level+1)).
        min_bandwidth: bands narrower than this [Hz] are evaluated but not chosen (an
            envelope band must be wide enough to hold the fault's modulation).
    """
    x = np.asarray(x, dtype=float)
    x = x - x.mean()
    n = x.size
    taper = np.ones(n)
    m = max(1, n // 50)  # 2 % cosine tapers: no wrap-around jump in the FFT
    ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(m) / m)
    taper[:m], taper[-m:] = ramp, ramp[::-1]
    spec = np.fft.fft(x * taper)
    df = fs / n
    levels, values = [0.0], []
    counts = [1]
    for k in range(1, max_level + 1):
        levels += [float(k)] + ([k + 0.6] if k < max_level else [])
        counts += [2**k] + ([3 * 2 ** (k - 1)] if k < max_level else [])
    best = (-np.inf, 0.0, (0.0, fs / 2))
    eligible = []
    for level, count in zip(levels, counts):
        bw = fs / 2 / count
        row = np.empty(count)
        for i in range(count):
            lo, hi = i * bw, (i + 1) * bw
            k0, k1 = int(np.ceil(lo / df)), int(np.floor(hi / df))
            row[i] = envelope_kurtosis(spec[k0 : k1 + 1])
            if bw >= min_bandwidth and np.isfinite(row[i]):
                eligible.append((float(row[i]), (lo, hi)))
                if row[i] > best[0]:
                    best = (row[i], level, (lo, hi))
        values.append(row)
    if not eligible:
        raise ParameterError(
            f"kurtogram: no band of at least {min_bandwidth:g} Hz with signal in it below "
            f"fs/2 = {fs / 2:g} Hz ({n} samples)"
        )
    eligible.sort(key=lambda e: -e[0])
    return Kurtogram(
        tuple(levels), tuple(values), best[2], best[1], float(best[0]), fs, tuple(eligible)
    )
