"""Sensor modes from a measured spectrum: peak picking, as modal-analysis tools do.

The seed's model gives each bearing one resonance; a measured housing shows several
(`jaxgear`'s `SensorMode`: a resonance of gain ``g`` at ``freq_hz`` with damping ratio
``zeta``, driven by the pedestal's acceleration). `add_modes` starts them where the
model lacks power most:

1. one simulation of the rig, saving the sensor and its block's pedestal;
2. the shortfall ``measured dB - simulated dB`` over the target's band, and its
   ``n`` most prominent peaks (at least `MIN_PROMINENCE_DB`, `MIN_SPACING` apart);
3. at each: ``freq_hz`` the peak, ``zeta`` from its half-power width in the measured
   PSD (clipped to `ZETA_RANGE`), and the gain that closes the gap there:
   ``|g|^2 P_ped(f) = P_meas(f) - P_sim(f)``.

The modes are then fitted with the rest (`fittable_paths` lists them).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import scipy.signal

from jaxgear import (
    DEFAULT_DT,
    DEFAULT_SETTLE,
    ParameterError,
    Rig,
    SensorMode,
    make_plan,
    with_modes,
)

from ._excite import _run  # one jitted trajectory for both one-shot simulations
from ._losses import SpectralTarget, _psd_db


def mode_name(k: int, n: int, prefix: str = "m") -> str:
    """The name of the ``k``-th (from 0) of ``n`` modes, in order of frequency: ``m1``,
    ``m2``, ..., zero-padded to the width of ``n`` (``m01`` .. ``m12``), so that the
    names sort as the frequencies do (a pytree's dict keys are sorted as strings).
    Background terms are named the same way with ``prefix="b"``."""
    return f"{prefix}{k + 1:0{len(str(n))}d}"

#: Smallest shortfall peak taken for a mode [dB above its surroundings].
MIN_PROMINENCE_DB = 3.0
#: Closest two modes may start, as a fraction of the band's width.
MIN_SPACING = 0.03
#: Damping ratios a picked mode may start with.
ZETA_RANGE = (0.005, 0.2)

def _half_power_zeta(freqs, psd_db, i) -> float:
    """Damping ratio from the -3 dB width of the peak at bin i (half-power method:
    zeta = (f2 - f1) / (2 f0))."""
    level = psd_db[i] - 3.0
    lo = i
    while lo > 0 and psd_db[lo] > level:
        lo -= 1
    hi = i
    while hi < len(psd_db) - 1 and psd_db[hi] > level:
        hi += 1
    return float(np.clip((freqs[hi] - freqs[lo]) / (2.0 * freqs[i]), *ZETA_RANGE))


def add_modes(
    rig: Rig,
    target: SpectralTarget,
    n: int,
    *,
    duration: float = 0.1,
    seed: int = 0,
    dt: float = DEFAULT_DT,
    settle: float = DEFAULT_SETTLE,
) -> Rig:
    """``rig`` with up to ``n`` sensor modes on the block of the target's channel (default
    the rig's sensor), started from the peaks of the measured PSD the model lacks
    (module docstring). Fewer than ``n`` when fewer peaks stand out; the block's
    existing modes are replaced.

    Args:
        rig: the rig; target: the measured spectra (`make_target`); n: most modes.
        duration: simulated seconds of the rig without modes, whose PSD the peaks are
            picked against. seed: its slip and excitation seed.
        dt, settle: integration step and settling time [s], as in `jaxgear.simulate`.
    """
    if not (isinstance(n, int) and n >= 0):
        raise ParameterError(f"the number of sensor modes must be an integer >= 0, got {n!r}")
    channel = target.channel or rig.sensor
    block, _, dof = channel.partition(".")
    if dof != "res_y" or block not in rig.blocks:
        raise ParameterError(f"sensor modes need a bearing block's sensor, not {channel!r}")
    if n == 0:
        return with_modes(rig, block, {})
    ped = f"{block}.ped_y"
    plan, dt_used = make_plan(
        duration, target.fs, dt=dt, settle=settle, channels=(channel, ped)
    )
    acc, ok = _run(with_modes(rig, block, {}), jax.random.key(seed), jnp.asarray(dt_used), plan)
    if not bool(ok):
        raise ParameterError("the starting rig does not simulate: no sensor modes picked")
    nps = min(target.nperseg[0], acc.shape[0])
    freqs, sim_db = _psd_db(acc[:, 0], target.fs, nps)
    _, ped_db = _psd_db(acc[:, 1], target.fs, nps)
    mask = np.asarray(target.masks[0])
    if nps != target.nperseg[0] or mask.size != freqs.size:
        raise ParameterError("the target's resolution needs a longer simulation (duration)")
    f = np.asarray(freqs)[mask]
    meas = np.asarray(target.psd_db[0])
    gap = meas - np.asarray(sim_db)[mask]
    spacing = max(1, int(MIN_SPACING * f.size))
    peaks, props = scipy.signal.find_peaks(gap, prominence=MIN_PROMINENCE_DB, distance=spacing)
    peaks = peaks[np.argsort(gap[peaks])[::-1][:n]]
    modes = {}
    for k, i in enumerate(ordered := sorted(peaks, key=lambda j: f[j])):
        p_meas, p_sim = 10 ** (meas[i] / 10), 10 ** (np.asarray(sim_db)[mask][i] / 10)
        p_ped = 10 ** (np.asarray(ped_db)[mask][i] / 10)
        gain = float(np.sqrt(max(p_meas - p_sim, 0.0) / max(p_ped, 1e-300)))
        zeta = _half_power_zeta(f, meas, i)
        modes[mode_name(k, len(ordered))] = SensorMode(freq_hz=float(f[i]), zeta=zeta, gain=gain)
    return with_modes(rig, block, modes)
