"""Fitting a rig's damping and stiffness to a measured spectrum.

`fit` simulates the rig with several slip seeds per step, compares the spectra with
the measured ones (`identification._losses`) and moves the trained parameters in
log coordinates (`identification._space`), by

- ``method="adam"`` (default): optax Adam (or any optax optimiser) on
  ``jax.value_and_grad`` of the loss, reverse mode through the solver
  (diffrax ``RecursiveCheckpointAdjoint``), fresh slip seeds every step;
- ``method="lm"``: Levenberg-Marquardt on the residual vector, with the Jacobian
  by forward mode (diffrax ``ForwardMode``) and fixed seeds; a handful of
  iterations usually suffice for a few parameters.

At the optimum, the Laplace (Gauss-Newton) covariance of the parameters and an
identifiability report come from the Jacobian of the residuals.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import sys
import time

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxgear._errors import ParameterError, SimulationError
from jaxgear._params import set_path
from jaxgear._rig import Rig, validate_rig
from jaxgear._simulate import DEFAULT_DT, DEFAULT_SETTLE, make_plan, trajectory

from ._losses import SpectralTarget, residuals
from ._space import ParamSpace, kind_of

#: Relative standard deviation below which a parameter counts as identified.
IDENTIFIED_STD = 0.05
#: ... and above which (or above half the prior's std) the data do not constrain it.
UNCONSTRAINED_STD = 0.5
#: Equivalent noise bandwidth of the Hann window [bins]: neighbouring Welch bins are
#: correlated, so the residuals carry about 1/ENBW independent values per bin.
HANN_ENBW = 1.5


@dataclasses.dataclass
class FitResult:
    """Outcome of `fit`.

    Attributes:
        rig: the rig with the fitted values set.
        paths: trained parameters.
        initial, fitted: values [SI] at the start and at the end.
        std: Laplace standard deviations [SI] (inf where the data do not constrain).
        rel_std: the same relative to the fitted value (std of log value).
        status: per parameter 'identified', 'weak' or 'unconstrained'.
        eigenvalues, eigenvectors: of the Fisher matrix J^T J / s^2 in log
            coordinates (columns are eigenvectors, ascending eigenvalues).
        history: objective per step (spectral loss + prior) [dB^2] (NaN: rejected).
        initial_loss, final_loss: spectral loss (no prior) at the start and at the
            fitted values, with the fixed seeds [dB^2].
        steps: steps taken; wall_s: wall time [s]; method; message.
    """

    rig: Rig
    paths: tuple[str, ...]
    initial: np.ndarray
    fitted: np.ndarray
    std: np.ndarray
    rel_std: np.ndarray
    status: list[str]
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    history: list[float]
    initial_loss: float
    final_loss: float
    steps: int
    wall_s: float
    method: str
    message: str
    units: list[str]

    def report(self) -> dict:
        """JSON-serialisable summary (what ``jaxgear fit --report`` writes)."""

        def num(v):
            v = float(v)
            return v if math.isfinite(v) else None

        return {
            "method": self.method,
            "initial_loss": num(self.initial_loss),
            "final_loss": num(self.final_loss),
            "initial_rms_db": num(math.sqrt(self.initial_loss)),
            "final_rms_db": num(math.sqrt(self.final_loss)),
            "steps": self.steps,
            "wall_s": self.wall_s,
            "message": self.message,
            "params": {
                p: {
                    "initial": num(self.initial[i]),
                    "fitted": num(self.fitted[i]),
                    "std": num(self.std[i]),
                    "rel_std": num(self.rel_std[i]),
                    "unit": self.units[i],
                    "kind": kind_of(p),
                    "status": self.status[i],
                }
                for i, p in enumerate(self.paths)
            },
            "identifiability": {
                "fisher_eigenvalues": [num(v) for v in self.eigenvalues],
                "eigenvectors": {
                    p: [num(v) for v in self.eigenvectors[i]] for i, p in enumerate(self.paths)
                },
                "identified_below_rel_std": IDENTIFIED_STD,
                "unconstrained_above_rel_std": UNCONSTRAINED_STD,
            },
            "history": [num(v) for v in self.history],
        }


class _Problem(eqx.Module):
    """The jitted pieces of one fit: simulation of K seeds, loss, residuals."""

    rig: Rig
    prior_mean: jax.Array  # theta of the start: the prior's centre
    space: ParamSpace = eqx.field(static=True)
    target: SpectralTarget = eqx.field(static=True)
    plan: object = eqx.field(static=True)
    dt: float = eqx.field(static=True)
    prior_std: float = eqx.field(static=True)  # log units; inf: no prior

    def signals(self, theta, keys, adjoint=None):
        rig = self.space.apply(self.rig, theta)
        sim = lambda k: trajectory(rig, k, jnp.asarray(self.dt), self.plan, adjoint)
        acc, ok = jax.vmap(sim)(keys)
        return acc[..., 0], jnp.all(ok)

    def residuals(self, theta, keys, adjoint=None):
        """Spectral residuals, then the prior's (`fit`, ``prior_std``)."""
        x, ok = self.signals(theta, keys, adjoint)
        r = residuals(x, self.target)
        if math.isfinite(self.prior_std):
            w = math.sqrt(HANN_ENBW / self.target.n_residuals) / self.prior_std
            r = jnp.concatenate([r, w * (theta - self.prior_mean)])
        return r, ok

    def loss(self, theta, keys):
        r, ok = self.residuals(theta, keys)
        return jnp.sum(r**2), ok


@eqx.filter_jit
def _value_and_grad(problem: _Problem, theta, keys):
    (value, ok), grad = jax.value_and_grad(problem.loss, has_aux=True)(theta, keys)
    return value, grad, ok


@eqx.filter_jit
def _loss(problem: _Problem, theta, keys):
    return problem.loss(theta, keys)


@eqx.filter_jit
def _residuals_and_jacobian(problem: _Problem, theta, keys):
    def fn(th):
        r, ok = problem.residuals(th, keys, diffrax.ForwardMode())
        return r, (r, ok)

    jac, (r, ok) = jax.jacfwd(fn, has_aux=True)(theta)
    return r, jac, ok


def _keys(seed: int, step: int, n: int):
    return jax.random.split(jax.random.fold_in(jax.random.key(seed), step), n)


def _save_checkpoint(path: pathlib.Path, state: dict) -> None:
    """Write atomically: a crash mid-write leaves the previous checkpoint intact."""
    tmp = path.with_name(path.name + ".tmp")
    arrays = {f"opt_{i}": np.asarray(v) for i, v in enumerate(state.pop("opt_leaves"))}
    with open(tmp, "wb") as fh:
        np.savez(fh, meta=json.dumps(state), **arrays)
    os.replace(tmp, path)


def _load_checkpoint(path: pathlib.Path, paths: tuple[str, ...], method: str) -> dict:
    try:
        z = np.load(path, allow_pickle=False)
        state = json.loads(str(z["meta"]))
        state["opt_leaves"] = [z[f"opt_{i}"] for i in range(len(z.files) - 1)]
    except Exception as e:
        raise ParameterError(f"cannot read checkpoint {path}: {e}") from None
    if tuple(state["paths"]) != paths or state["method"] != method:
        raise ParameterError(
            f"checkpoint {path} is of another fit (parameters or method differ); "
            "remove it or drop --resume"
        )
    return state


def _covariance(r: np.ndarray, jac: np.ndarray, m: int, prior_std: float):
    """Laplace covariance of theta (log values): the spectral part of the residuals
    (the first m) and their Jacobian give the data's Fisher matrix, with the noise
    variance estimated from the residuals; the prior adds 1 / prior_std^2.

    Returns (posterior std of each theta, eigenvalues and eigenvectors of the data's
    Fisher matrix).
    """
    rd, jd = r[:m], jac[:m]
    n = jd.shape[1]
    s2 = HANN_ENBW * float(rd @ rd) / max(m - n, 1)
    fisher = jd.T @ jd / s2
    lam, vec = np.linalg.eigh(fisher)
    if math.isfinite(prior_std):
        std = np.sqrt(np.diag(np.linalg.inv(fisher + np.eye(n) / prior_std**2)))
    else:
        floor = 1e-12 * max(float(lam.max()), 1e-300)
        flat = lam <= floor  # directions the data do not constrain at all
        var = (vec[:, ~flat] ** 2 / lam[~flat]).sum(axis=1)
        var[(np.abs(vec[:, flat]) > 1e-6).any(axis=1)] = np.inf
        std = np.sqrt(var)
    return std, lam, vec


def fit(
    rig: Rig,
    target: SpectralTarget,
    *,
    space: ParamSpace,
    start=None,
    method: str = "adam",
    steps: int = 100,
    duration: float = 0.25,
    seeds: int = 4,
    seed: int = 0,
    learning_rate=0.05,
    prior_std: float = 1.0,
    optimizer: optax.GradientTransformation | None = None,
    resample: bool | None = None,
    patience: int = 15,
    tol: float = 1e-3,
    dt: float = DEFAULT_DT,
    settle: float = DEFAULT_SETTLE,
    checkpoint: str | os.PathLike | None = None,
    checkpoint_every: int = 5,
    resume: bool = False,
    progress: bool = True,
    covariance: bool = True,
    callback=None,
) -> FitResult:
    """Fit the parameters of ``space`` so that ``rig`` simulates ``target``'s spectra.

    Args:
        rig: the starting rig (its values are the fit's start); the operating point
            (speed, load, faults) should be the measured one's.
        target: measured spectra and loss settings (`make_target`).
        space: trained parameters and their search box (`param_space`).
        start: starting values [SI] of ``space.paths`` (default: the space's reference
            values). A new start with the same space and target reuses the compiled
            programs.
        method: "adam" (gradient descent with optax) or "lm" (Levenberg-Marquardt).
        steps: most optimisation steps (LM: iterations).
        duration: simulated duration per seed and step [s].
        seeds: slip seeds simulated and averaged (as spectra) per step.
        seed: seed of the slip draws.
        learning_rate: Adam's rate in log units (0.05 = 5 % per step at most,
            roughly) or an optax schedule (step -> rate).
        optimizer: any optax optimiser instead of Adam.
        prior_std: std [log units] of a weak Gaussian prior on each parameter about
            its start (default 1: a factor e), weighted as if the spectral residuals
            were 1 dB rms and independent every `HANN_ENBW` bins. It keeps what the
            data do not constrain near its start instead of wandering to the bounds;
            ``math.inf`` removes it.
        resample: draw fresh slip seeds every step (default True for Adam, False
            for LM, which needs a deterministic objective).
        patience, tol: stop when the loss has not improved by a relative ``tol``
            for ``patience`` steps (LM: when a step improves it by less than tol).
        dt, settle: integration step and settling time [s] of the simulations.
        checkpoint: file (.npz) to save the fit's state to every
            ``checkpoint_every`` steps; with ``resume``, a fit starts from it.
        progress: show a progress bar (stderr).
        covariance: compute the Laplace covariance at the end (one Jacobian); without
            it ``std`` is NaN and ``status`` 'not computed'.
        callback: called as callback(step, loss, values) after each step.

    Returns:
        `FitResult`; the loss and the covariance at the end are evaluated with a
        fixed set of ``seeds`` seeds.

    Raises:
        ParameterError: bad settings; SimulationError: the starting rig does not
        simulate.
    """
    if method not in ("adam", "lm"):
        raise ParameterError(f"method must be 'adam' or 'lm', got {method!r}")
    for name, v in (("steps", steps), ("seeds", seeds), ("checkpoint_every", checkpoint_every)):
        if not (isinstance(v, int) and v >= 1):
            raise ParameterError(f"{name} must be a positive integer, got {v!r}")
    if resume and checkpoint is None:
        raise ParameterError("resume needs a checkpoint file")
    validate_rig(rig)
    resample = (method == "adam") if resample is None else resample
    plan, dt_used = make_plan(duration, target.fs, dt=dt, settle=settle, channels=(rig.sensor,))
    need = max(target.nperseg)
    if plan.n_out < need:
        raise ParameterError(
            f"duration={duration} s gives {plan.n_out} samples, fewer than nperseg={need}"
        )
    if not (prior_std > 0):
        raise ParameterError(f"prior_std must be > 0 (inf: no prior), got {prior_std!r}")
    problem = _Problem(rig, jnp.zeros(space.size), space, target, plan, dt_used, prior_std)
    t_start = time.perf_counter()
    fixed = _keys(seed, 0, seeds)  # the seeds of the start/final evaluations (and LM)

    theta0 = jnp.zeros(space.size) if start is None else jnp.asarray(space.theta(start))
    if not bool(jnp.all(jnp.isfinite(theta0))):
        raise ParameterError("start values must be positive and finite")
    theta = space.clip(theta0)
    problem = eqx.tree_at(lambda p: p.prior_mean, problem, theta)
    history: list[float] = []
    step0 = 0
    ckpt = pathlib.Path(checkpoint) if checkpoint is not None else None
    if method == "adam":
        opt = optimizer or optax.adam(learning_rate)
        opt_state = opt.init(theta)
    lr_scale, lam = 1.0, 1e-2
    if resume and ckpt is not None and ckpt.exists():
        st = _load_checkpoint(ckpt, space.paths, method)
        theta = jnp.asarray(st["theta"])
        history, step0, lr_scale, lam = st["history"], st["step"], st["lr_scale"], st["lam"]
        if method == "adam":
            treedef = jax.tree.structure(opt_state)
            opt_state = jax.tree.unflatten(treedef, [jnp.asarray(v) for v in st["opt_leaves"]])

    initial_loss, ok0 = _loss(problem, theta0, fixed)
    if not bool(ok0) or not np.isfinite(float(initial_loss)):
        raise SimulationError("the starting rig does not simulate (non-finite or failed solve)")
    initial_loss = float(initial_loss)

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=steps, initial=step0, desc=f"fit ({method})", file=sys.stderr)
    message = f"stopped after the maximum of {steps} steps"
    best, since_best = (min(history) if history else math.inf), 0
    step = step0
    while step < steps:
        if method == "adam":
            keys = _keys(seed, step + 1, seeds) if resample else fixed
            value, grad, ok = _value_and_grad(problem, theta, keys)
            value = float(value)
            if not (bool(ok) and np.isfinite(value) and bool(jnp.all(jnp.isfinite(grad)))):
                lr_scale *= 0.5
                history.append(math.nan)
                _say(bar, f"step {step}: non-finite loss or gradient; rejected, rate x{lr_scale}")
                if lr_scale < 1e-3:
                    message = "stopped: repeated non-finite steps"
                    break
                step += 1
                continue
            with jax.numpy_dtype_promotion("standard"):  # optax mixes int counts and floats
                updates, opt_state = opt.update(grad, opt_state, theta)
            theta = space.clip(theta + lr_scale * updates)
            history.append(value)
        else:
            r, jac, ok = _residuals_and_jacobian(problem, theta, fixed)
            r, jac = np.asarray(r), np.asarray(jac)
            value = float(r @ r)
            if not (bool(ok) and np.all(np.isfinite(jac)) and np.isfinite(value)):
                raise SimulationError(f"LM iteration {step}: non-finite residuals or Jacobian")
            history.append(value)
            jtj, g = jac.T @ jac, jac.T @ r
            accepted = False
            for _ in range(10):  # raise the damping until a step lowers the loss
                a = jtj + lam * np.diag(np.maximum(np.diag(jtj), 1e-12 * np.trace(jtj)))
                trial = space.clip(theta - np.linalg.solve(a, g))
                new, ok_t = _loss(problem, trial, fixed)
                new = float(new)
                if bool(ok_t) and np.isfinite(new) and new < value:
                    theta, accepted = trial, True
                    lam = max(lam / 3.0, 1e-7)
                    break
                lam *= 4.0
            if not accepted:
                message = "converged: no LM step lowers the loss"
                step += 1
                break
            if (value - new) < tol * value:
                message = f"converged: relative improvement below {tol}"
                step += 1
                break
        step += 1
        if value < best * (1 - tol):
            best, since_best = value, 0
        else:
            since_best += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix(loss=f"{value:.4g}")
        if callback is not None:
            callback(step, value, space.values(theta))
        if ckpt is not None and (step % checkpoint_every == 0 or step == steps):
            leaves = jax.tree.leaves(opt_state) if method == "adam" else []
            _save_checkpoint(
                ckpt,
                {
                    "paths": list(space.paths),
                    "method": method,
                    "theta": np.asarray(theta).tolist(),
                    "history": history,
                    "step": step,
                    "lr_scale": lr_scale,
                    "lam": lam,
                    "opt_leaves": leaves,
                },
            )
        if method == "adam" and since_best >= patience:
            message = f"early stop: no relative improvement of {tol} in {patience} steps"
            break
    if bar is not None:
        bar.close()

    fitted = space.values(theta)
    if covariance:
        r, jac, ok = _residuals_and_jacobian(problem, theta, fixed)
        r, jac = np.asarray(r), np.asarray(jac)
        rel_std, lam_f, vec = _covariance(r, jac, target.n_residuals, prior_std)
        loose = min(UNCONSTRAINED_STD, 0.5 * prior_std)  # the data halve the prior's std, or not
        status = [
            "identified" if s < IDENTIFIED_STD else "weak" if s < loose else "unconstrained"
            for s in rel_std
        ]
        final = r[: target.n_residuals]
        final_loss = float(final @ final)
    else:
        n = space.size
        rel_std, lam_f, vec = np.full(n, np.nan), np.full(n, np.nan), np.full((n, n), np.nan)
        status = ["not computed"] * n
        final_loss = float(_loss(problem, theta, fixed)[0])
        if math.isfinite(prior_std):  # the spectral part only
            d = np.asarray(theta) - np.asarray(problem.prior_mean)
            final_loss -= HANN_ENBW / target.n_residuals / prior_std**2 * float(d @ d)
    out = rig
    for p, v in zip(space.paths, fitted):
        out = set_path(out, p, float(v))
    return FitResult(
        rig=out,
        paths=space.paths,
        initial=space.values(theta0),
        fitted=fitted,
        std=rel_std * fitted,
        rel_std=rel_std,
        status=status,
        eigenvalues=lam_f,
        eigenvectors=vec,
        history=history,
        initial_loss=initial_loss,
        final_loss=final_loss,
        steps=step,
        wall_s=time.perf_counter() - t_start,
        method=method,
        message=message,
        units=space.units(),
    )


def _say(bar, msg: str) -> None:
    if bar is not None:
        bar.write(msg, file=sys.stderr)
    else:
        print(msg, file=sys.stderr)
