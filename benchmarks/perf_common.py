"""Shared helpers of the performance suite (``benchmarks/perf_*.py``, run by
``benchmarks/suite.py``): the benchmark case, timing, memory and spectra.

Every script sets JAX's precision itself before importing jaxgear (the library never
does); these helpers import JAX lazily for that reason.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import statistics
import sys
import time

import numpy as np
import scipy.signal

FS = 48000.0
BAND = (1000.0, 20000.0)  # Hz: the band of the PSD comparisons and of the loss
NPERSEG = 1024  # Welch segment of the PSD comparisons (47 Hz bins at 48 kHz)
SENSOR_BLOCK = "out_a"


def log(*args) -> None:
    """Progress to stderr (stdout carries the JSON document only)."""
    print(*args, file=sys.stderr, flush=True)


def emit(doc: dict) -> None:
    print(json.dumps(doc, indent=1), flush=True)


def paper_rig(name: str = "unsw"):
    """The benchmark case: the paper's 0.5 mm notch on one ball of the sensor's
    bearing (``jaxgear simulate``'s default case on UNSW)."""
    import jaxgear as jg

    base = jg.rig(name)
    block = base.sensor.split(".")[0]
    return jg.with_fault(base, block, jg.fault("ball", jg.DEFAULT_FAULT_WIDTH["ball"]))


def compile_timed(jitted, *args):
    """(compiled executable, compile wall seconds, compile CPU seconds): trace, lower
    and compile, no run."""
    t0, c0 = time.perf_counter(), time.process_time()
    compiled = jitted.lower(*args).compile()
    return compiled, time.perf_counter() - t0, time.process_time() - c0


def run_timed(compiled, *args, repeats: int = 3):
    """(last output, (wall times, CPU times) [s]) of ``repeats`` calls, each blocked
    until ready. CPU time is this process's, all threads (``time.process_time``): on a
    machine shared with other jobs it is the better estimate of the unloaded wall time
    of single-threaded work."""
    import jax

    walls, cpus, out = [], [], None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = jax.block_until_ready(compiled(*args))
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return out, (walls, cpus)


def summary(times) -> dict:
    """Medians and all values of (wall times, CPU times)."""
    walls, cpus = times
    return {
        "run_s_median": round(statistics.median(walls), 4),
        "cpu_s_median": round(statistics.median(cpus), 4),
        "run_s_all": [round(t, 4) for t in walls],
        "cpu_s_all": [round(t, 4) for t in cpus],
        "repeats": len(walls),
    }


def _status_kb(field: str) -> float | None:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return float(line.split()[1])
    except OSError:
        pass
    return None


def reset_peak_rss() -> bool:
    """Reset this process's peak resident set (VmHWM) to its current size (Linux)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def memory_mb() -> dict:
    """Current and peak resident memory of this process [MB].

    ``rss_mb``: now; ``hwm_mb``: peak since the last `reset_peak_rss` (or start);
    ``maxrss_mb``: peak since the process started (getrusage, never reset).
    """
    rss, hwm = _status_kb("VmRSS"), _status_kb("VmHWM")
    return {
        "rss_mb": None if rss is None else round(rss / 1024, 1),
        "hwm_mb": None if hwm is None else round(hwm / 1024, 1),
        "maxrss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }


def machine() -> dict:
    import jax

    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "devices": [str(d) for d in jax.devices()],
        "cpu_count": os.cpu_count(),
        "loadavg_1_5_15": [round(x, 2) for x in os.getloadavg()],
        "x64": bool(jax.config.jax_enable_x64),
    }


def psd_db(x, fs: float = FS, band=BAND, nperseg: int = NPERSEG):
    """(frequencies, 10 log10 Welch PSD) over ``band`` (scipy.signal.welch, Hann)."""
    f, p = scipy.signal.welch(np.asarray(x, dtype=float), fs, nperseg=min(nperseg, len(x)))
    keep = (f >= band[0]) & (f <= band[1])
    return f[keep], 10.0 * np.log10(np.maximum(p[keep], 1e-300))


def psd_difference(x, ref, fs: float = FS, band=BAND, nperseg: int = NPERSEG) -> dict:
    """How far signal x is from ``ref``: max and median |PSD difference| over the band
    [dB] and the time-domain rms difference relative to the rms of ``ref``."""
    x, ref = np.asarray(x, dtype=float), np.asarray(ref, dtype=float)
    d = np.abs(psd_db(x, fs, band, nperseg)[1] - psd_db(ref, fs, band, nperseg)[1])
    return {
        "max_db": float(d.max()),
        "median_db": float(np.median(d)),
        "rel_rms": float(np.sqrt(np.mean((x - ref) ** 2) / np.mean(ref**2))),
    }
