"""Turning on the broadband bearing excitation and setting its level from a target.

A healthy rig of the seed's model is excited only by ball passes (and the mesh),
which leave its resonances nearly silent; measured healthy records are not. A fit
to a measured spectrum therefore runs with the random bearing force of
`jaxgear._excitation` on ([A]: flat force spectrum up to ``band``), whose level
`calibrate_excitation` sets so that the simulated and measured PSDs have the same
mean level in dB over the fit band. The level is then usually fitted too.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

from jaxgear import (
    DEFAULT_DT,
    DEFAULT_SETTLE,
    ParameterError,
    Rig,
    background_psd,
    decimation_response,
    make_plan,
    set_path,
    trajectory,
    with_background,
)

from ._losses import SpectralTarget, _psd_db

_run = eqx.filter_jit(trajectory)


def with_excitation(rig: Rig, band: float, psd: float = 1.0) -> Rig:
    """The rig with a random bearing force of one-sided PSD ``psd`` [N^2/Hz] up to
    ``band`` [Hz] (see `jaxgear._excitation`); both positive and finite."""
    for name, v in (("band", band), ("psd", psd)):
        try:
            v = float(v)
        except (TypeError, ValueError):
            raise ParameterError(f"excitation {name} must be a number, got {v!r}") from None
        if not (np.isfinite(v) and v > 0):
            raise ParameterError(f"excitation {name} must be positive and finite, got {v:g}")
    rig = set_path(rig, "operating.force_band", float(band))
    return set_path(rig, "operating.force_psd", float(psd))


def calibrate_excitation(
    rig: Rig,
    target: SpectralTarget,
    *,
    duration: float = 0.1,
    seed: int = 0,
    dt: float = DEFAULT_DT,
    settle: float = DEFAULT_SETTLE,
) -> Rig:
    """The rig with ``operating.force_psd`` scaled so that its mean log-PSD over the
    target's band equals the measured one (one simulation; the response is linear
    in the force where the excitation dominates), read at the target's channel
    (default the rig's sensor). A background at that sensor (`jaxgear.BackgroundTerm`)
    does not scale with the force: the rig is simulated without it and the level
    solved from ``mean 10 log10(L S_sim + S_background) = mean measured`` (if the
    background alone stands above the record, the force's level falls 200 dB: its
    bottom).

    Args:
        rig: a rig with the excitation on (`with_excitation`).
        target: the measured spectra (`make_target`).
        duration: simulated seconds (at least the target's first ``nperseg``).
        seed: slip and excitation seed of the simulation.
        dt, settle: integration step and settling time [s], as in `jaxgear.simulate`.

    Returns the rig unchanged if the simulation fails.
    """
    if not isinstance(target, SpectralTarget):
        raise ParameterError(
            f"target must be a SpectralTarget (make_target), got {type(target).__name__}"
        )
    if not float(np.asarray(rig.operating.force_psd)) > 0:
        raise ParameterError(
            "calibrate_excitation needs the random bearing force on "
            "(identification.with_excitation): its level is 0"
        )
    channel = target.channel or rig.sensor
    plan, dt_used = make_plan(duration, target.fs, dt=dt, settle=settle, channels=(channel,))
    if plan.n_out < target.nperseg[0]:
        raise ParameterError(
            f"duration={duration} s gives {plan.n_out} samples, fewer than "
            f"nperseg={target.nperseg[0]}"
        )
    block, _, dof = channel.partition(".")
    terms = rig.blocks[block].background if dof == "res_y" and block in rig.blocks else {}
    base = with_background(rig, block, {}) if terms else rig
    acc, ok = _run(base, jax.random.key(seed), jnp.asarray(dt_used), plan)
    if not bool(ok):
        return rig
    n = target.nperseg[0]
    f, db = _psd_db(acc[:, 0], target.fs, min(n, acc.shape[0]))
    mask = target.masks[0]
    want = float(np.mean(target.psd_db[0]))
    gap = want - float(np.mean(np.asarray(db)[mask]))  # no background: the level's gap
    if terms:
        s = 10.0 ** (np.asarray(db)[mask] / 10.0)
        fm = np.asarray(f)[mask]  # the background is seen through the anti-alias filter
        bg = np.asarray(background_psd(fm, terms))
        bg = bg * decimation_response(fm, target.fs, plan.n_sub) ** 2

        def excess(g):  # mean dB of L S + B less the measured; rises with g
            return float(np.mean(10.0 * np.log10(10.0 ** (g / 10.0) * s + bg + 1e-300))) - want

        # a bracket: at gap + 10 dB the mean of 10 log10(L S) alone stands 10 dB over
        lo, hi = -200.0, gap + 10.0
        gap = lo if excess(lo) >= 0 else float(scipy.optimize.brentq(excess, lo, hi, xtol=1e-6))
    psd = float(np.asarray(rig.operating.force_psd)) * 10.0 ** (gap / 10.0)
    return set_path(rig, "operating.force_psd", psd)
