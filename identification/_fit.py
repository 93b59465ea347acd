"""Fitting a rig's damping and stiffness to a measured spectrum.

`fit` simulates the rig with several slip seeds, compares the spectra with the
measured ones (`identification._losses`) and moves the trained parameters in log
coordinates (`identification._space`). With fixed slip seeds (common random
numbers) the objective is a deterministic least-squares problem, and the methods are

- ``method="lm"`` (default): Levenberg-Marquardt on the residual vector, Jacobian
  by forward mode (diffrax ``ForwardMode``), trial steps judged by the loss alone;
- ``method="optx-lm"`` / ``"optx-gn"``: optimistix's ``LevenbergMarquardt`` /
  ``GaussNewton`` on the same residuals (Jacobian by forward mode), for comparison;
- ``method="lbfgs"``: optax L-BFGS with its zoom line search on
  ``jax.value_and_grad`` of the loss (reverse mode through the solver);
- ``method="adam"``: optax Adam (or any optax optimiser), reverse mode, fresh slip
  seeds every step unless ``resample=False``.

**Stopping** (`CONVERGENCE`): a fit has converged when, at the current point,
the scaled gradient ``max_i |dF/dtheta_i| / F`` (F the objective, theta the log
parameters; components pushing against a bound of the box left out) is below
``gtol``, or when a step changes F by less than ``ftol`` relative *and* moves no
parameter by more than ``xtol`` (log units). For lm that step is the undamped
Gauss-Newton step from the point (its predicted change), for lbfgs and adam the
last step taken (its actual change), for optx-* optimistix's own Cauchy test with
``rtol=ftol, atol=xtol``. Otherwise it stops at ``steps`` with ``converged=False``
and the reason.

**Several records** (``fit([rig_a, rig_b], [target_a, target_b], space=...)``, e.g.
a healthy record and records of known faults): the residual vectors of the records
end to end, so the objective is the sum of their losses; record k > 0 draws its slips
from the fixed keys folded with k. `ParamSpace.records` says which parameters each
record shares (a fault's slot width only the fault records').

At a converged point, the Laplace (Gauss-Newton) covariance of the parameters and
an identifiability report come from the Jacobian of the residuals; at any other
point every status is 'not converged'. ``restarts`` refits from further perturbed
starts and keeps 'identified' only where they all agree within the reported std.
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
import optimistix as optx

from jaxgear import (
    DEFAULT_DT,
    DEFAULT_SETTLE,
    ParameterError,
    Rig,
    SimulationError,
    make_plan,
    set_path,
    trajectory,
    validate_rig,
)

from ._losses import SpectralTarget, residuals
from ._space import ParamSpace, kind_of, split_record

#: Relative standard deviation below which a parameter counts as identified.
IDENTIFIED_STD = 0.05
#: ... and above which (or above half the prior's std) the data do not constrain it.
UNCONSTRAINED_STD = 0.5
#: Equivalent noise bandwidth of the Hann window [bins]: neighbouring Welch bins are
#: correlated, so the residuals carry about 1/ENBW independent values per bin.
HANN_ENBW = 1.5
#: Fit methods; the first is the default (measured fastest to a converged answer,
#: see the README and docs/fit_methods_cwru.json).
METHODS = ("lm", "optx-lm", "optx-gn", "lbfgs", "adam")
DEFAULT_METHOD = METHODS[0]
#: Default stopping tolerances (module docstring): relative objective change of a
#: step, largest step [log units], scaled gradient.
CONVERGENCE = {"ftol": 1e-4, "xtol": 1e-3, "gtol": 1e-3}
#: Restarts must agree with the fit within this many reported std for 'identified'.
AGREE_STD = 2.0
#: Restarts start from the fit's start times a log-uniform factor in this range.
RESTART_FACTORS = (0.7, 1.4)


@dataclasses.dataclass
class FitResult:
    """Outcome of `fit`.

    Attributes:
        rig: the rig with the fitted values set.
        paths: trained parameters.
        initial, fitted: values [SI] at the start and at the end.
        std: Laplace standard deviations [SI] (inf where the data do not constrain).
        rel_std: the same relative to the fitted value (std of log value).
        status: per parameter 'identified', 'weak', 'unconstrained' (converged fits
            only), 'not converged' or 'not computed' (``covariance=False``).
        status_reason: per parameter, why it got its status (downgrades explained).
        eigenvalues, eigenvectors: of the Fisher matrix J^T J / s^2 in log
            coordinates (columns are eigenvectors, ascending eigenvalues).
        history: objective per step (spectral loss + prior) [dB^2] (NaN: rejected).
        initial_loss, final_loss: spectral loss (no prior) at the start and at the
            fitted values, with the fixed seeds [dB^2].
        steps: iterations taken; evaluations: simulations of the seed batch (loss,
            gradient or Jacobian evaluations, line-search trials included);
            wall_s: wall time [s]; method; message.
        converged: the stopping criterion (module docstring) was met; reason: which
            one, or why not; criteria: the last values of the three tests.
        restarts: one dict per restart (start, fitted, final_loss, converged, ...);
            spread: per parameter, largest |log(restart / fitted)| over them.
        rigs: the fitted rig of each record (several-record fits; ``rig`` is the
            first); record_losses: {'initial': [...], 'final': [...]} spectral loss
            per record [dB^2] with the fixed seeds (several records only).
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
    converged: bool = False
    reason: str = ""
    criteria: dict = dataclasses.field(default_factory=dict)
    evaluations: int = 0
    status_reason: list[str] = dataclasses.field(default_factory=list)
    restarts: list[dict] = dataclasses.field(default_factory=list)
    spread: np.ndarray | None = None
    rigs: list = dataclasses.field(default_factory=list)
    record_losses: dict = dataclasses.field(default_factory=dict)

    def report(self) -> dict:
        """JSON-serialisable summary (what ``jaxgear fit --report`` writes)."""

        def num(v):
            v = float(v)
            return v if math.isfinite(v) else None

        reasons = self.status_reason or [""] * len(self.paths)
        params = {}
        for i, p in enumerate(self.paths):
            params[p] = {
                "initial": num(self.initial[i]),
                "fitted": num(self.fitted[i]),
                "std": num(self.std[i]),
                "rel_std": num(self.rel_std[i]),
                "unit": self.units[i],
                "kind": kind_of(p),
                "status": self.status[i],
                "status_reason": reasons[i],
            }
            if self.restarts:
                params[p]["restart_fitted"] = [num(r["fitted"][i]) for r in self.restarts]
                params[p]["spread"] = num(self.spread[i])
        return {
            "method": self.method,
            "converged": bool(self.converged),
            "reason": self.reason,
            "criteria": {
                k: num(v) if isinstance(v, float) else v for k, v in self.criteria.items()
            },
            "initial_loss": num(self.initial_loss),
            "final_loss": num(self.final_loss),
            "initial_rms_db": num(math.sqrt(self.initial_loss)),
            "final_rms_db": num(math.sqrt(max(self.final_loss, 0.0))),
            "steps": self.steps,
            "evaluations": self.evaluations,
            "wall_s": self.wall_s,
            "message": self.message,
            "params": params,
            "restarts": [
                {
                    "start": [num(v) for v in r["start"]],
                    "fitted": [num(v) for v in r["fitted"]],
                    "final_loss": num(r["final_loss"]),
                    "objective": num(r["objective"]),
                    "converged": bool(r["converged"]),
                    "reason": r["reason"],
                    "steps": r["steps"],
                }
                for r in self.restarts
            ],
            "identifiability": {
                "fisher_eigenvalues": [num(v) for v in self.eigenvalues],
                "eigenvectors": {
                    p: [num(v) for v in self.eigenvectors[i]] for i, p in enumerate(self.paths)
                },
                "identified_below_rel_std": IDENTIFIED_STD,
                "unconstrained_above_rel_std": UNCONSTRAINED_STD,
                "restarts_agree_within_std": AGREE_STD,
            },
            "history": [num(v) for v in self.history],
            **(
                {
                    "records": [
                        {
                            "initial_loss": num(a),
                            "final_loss": num(b),
                            "final_rms_db": num(math.sqrt(max(b, 0.0))),
                        }
                        for a, b in zip(self.record_losses["initial"], self.record_losses["final"])
                    ]
                }
                if self.record_losses
                else {}
            ),
        }


class _Problem(eqx.Module):
    """The jitted pieces of one fit: simulation of K seeds per record, loss, residuals.

    One record (a rig and the target it is fitted to) or several sharing the
    parameters of ``space`` (`ParamSpace.records`): the residual vector is the
    records' residual vectors end to end, so the loss is the sum of their losses.
    """

    rigs: tuple  # one Rig per record
    prior_mean: jax.Array  # theta of the start: the prior's centre
    space: ParamSpace = eqx.field(static=True)
    targets: tuple = eqx.field(static=True)  # SpectralTarget per record
    plans: tuple = eqx.field(static=True)
    dts: tuple = eqx.field(static=True)
    prior_std: float = eqx.field(static=True)  # log units; inf: no prior

    @property
    def n_residuals(self) -> int:
        """Spectral residuals of all records (the prior's come after them)."""
        return sum(t.n_residuals for t in self.targets)

    def signals(self, theta, keys, adjoint=None, record: int = 0):
        """Sensor signals of one record, one row per slip key. Record k > 0 folds k
        into the keys: its slips are independent of record 0's."""
        rig = self.space.apply(self.rigs[record], theta, record=record)
        plan, dt = self.plans[record], self.dts[record]
        if record:
            keys = jax.vmap(lambda k: jax.random.fold_in(k, record))(keys)
        sim = lambda k: trajectory(rig, k, jnp.asarray(dt), plan, adjoint)
        acc, ok = jax.vmap(sim)(keys)
        return acc[..., 0], jnp.all(ok)

    def residuals(self, theta, keys, adjoint=None):
        """Spectral residuals of every record, then the prior's (`fit`, ``prior_std``)."""
        parts, ok = [], jnp.asarray(True)
        for k, target in enumerate(self.targets):
            x, ok_k = self.signals(theta, keys, adjoint, record=k)
            parts.append(residuals(x, target))
            ok = ok & ok_k
        if math.isfinite(self.prior_std):
            w = math.sqrt(HANN_ENBW / self.n_residuals) / self.prior_std
            parts.append(w * (theta - self.prior_mean))
        return jnp.concatenate(parts), ok

    def record_losses(self, theta, keys):
        """Spectral loss of each record [dB^2] (no prior)."""
        out = []
        for k, target in enumerate(self.targets):
            x, _ = self.signals(theta, keys, record=k)
            out.append(jnp.sum(residuals(x, target) ** 2))
        return jnp.stack(out)

    def loss(self, theta, keys):
        r, ok = self.residuals(theta, keys)
        return jnp.sum(r**2), ok


@eqx.filter_jit
def _record_losses(problem: _Problem, theta, keys):
    return problem.record_losses(theta, keys)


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


#: One L-BFGS transformation for every fit (static in the jitted step: one compile).
_LBFGS = optax.lbfgs()


def _clipped_objective(problem: _Problem, keys):
    """theta -> objective at the clipped theta (NaN where a simulation fails)."""

    def f(th):
        value, ok = problem.loss(problem.space.clip(th), keys)
        return jnp.where(ok, value, jnp.nan)

    return f


@eqx.filter_jit
def _lbfgs_step(problem: _Problem, theta, state, keys):
    f = _clipped_objective(problem, keys)
    value, grad = optax.value_and_grad_from_state(f)(theta, state=state)
    updates, state = _LBFGS.update(grad, state, theta, value=value, grad=grad, value_fn=f)
    n_ls = optax.tree_utils.tree_get(state, "num_linesearch_steps")
    return theta + updates, state, value, grad, n_ls


#: Residual returned by a failed simulation inside optimistix (it rejects the step).
_FAILED_RESIDUAL = 1e3


@eqx.filter_jit
def _optx_solve(problem: _Problem, theta, keys, solver, max_steps: int):
    def fn(th, args):
        r, ok = problem.residuals(problem.space.clip(th), keys, diffrax.ForwardMode())
        return jnp.where(ok & jnp.all(jnp.isfinite(r)), r, _FAILED_RESIDUAL)

    sol = optx.least_squares(
        fn, solver, theta, options={"jac": "fwd"}, max_steps=max_steps, throw=False
    )
    return sol.value, sol.stats["num_steps"], sol.result == optx.RESULTS.successful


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


def _scaled_gradient(grad, value, theta, space: ParamSpace) -> float:
    """max_i |g_i| / F, leaving out components that push against a bound."""
    g, th = np.asarray(grad, dtype=float), np.asarray(theta, dtype=float)
    lo, hi = np.log(space.lower / space.reference), np.log(space.upper / space.reference)
    blocked = ((th <= lo + 1e-12) & (g > 0)) | ((th >= hi - 1e-12) & (g < 0))
    g = np.where(blocked, 0.0, g)
    return float(np.max(np.abs(g))) / max(abs(float(value)), 1e-300)


class _Criteria:
    """The stopping tests (module docstring); keeps the last values for the report."""

    def __init__(self, ftol, xtol, gtol):
        self.ftol, self.xtol, self.gtol = ftol, xtol, gtol
        self.values = {"rel_change": math.nan, "step_norm": math.nan, "scaled_grad": math.nan}

    def gradient(self, g: float) -> str | None:
        self.values["scaled_grad"] = g
        if g < self.gtol:
            return f"scaled gradient {g:.2g} < gtol {self.gtol:g}"
        return None

    def step(self, old: float, new: float, dtheta, predicted: bool = False) -> str | None:
        rel = abs(old - new) / max(abs(old), 1e-300)
        step = float(np.max(np.abs(np.asarray(dtheta)))) if np.size(dtheta) else 0.0
        self.values.update(rel_change=rel, step_norm=step)
        if rel < self.ftol and step < self.xtol:
            what = "Gauss-Newton step: predicted" if predicted else "last step: actual"
            return (
                f"{what} relative loss change {rel:.2g} < ftol {self.ftol:g}, step "
                f"{step:.2g} < xtol {self.xtol:g} (log units)"
            )
        return None

    def not_met(self, why: str) -> str:
        v = self.values
        return (
            f"{why} (scaled gradient {v['scaled_grad']:.2g}, last relative change "
            f"{v['rel_change']:.2g}, last step {v['step_norm']:.2g}; tolerances gtol "
            f"{self.gtol:g}, ftol {self.ftol:g}, xtol {self.xtol:g})"
        )


def fit(
    rig,
    target,
    *,
    space: ParamSpace,
    start=None,
    method: str = DEFAULT_METHOD,
    steps: int | None = None,
    duration: float = 0.25,
    seeds: int = 4,
    seed: int = 0,
    learning_rate=0.05,
    prior_std: float = 1.0,
    optimizer: optax.GradientTransformation | None = None,
    resample: bool | None = None,
    patience: int = 15,
    tol: float = 1e-3,
    ftol: float = CONVERGENCE["ftol"],
    xtol: float = CONVERGENCE["xtol"],
    gtol: float = CONVERGENCE["gtol"],
    restarts: int = 0,
    restart_fresh_seeds: bool = True,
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
            (speed, load, faults) should be the measured one's. Several records: a
            list of rigs, one per target (e.g. the healthy rig and
            ``jaxgear.with_fault(rig, "de", jaxgear.fault("inner", width))`` for a
            record of a known fault), or one rig for all.
        target: measured spectra and loss settings (`make_target`), or a list of
            them, one per record: the loss is the sum of the records' losses and the
            parameters of ``space`` are shared as `param_space` of the list of rigs
            says (a fault width, ``blocks.de.fault.width``, by the fault records).
        space: trained parameters and their search box (`param_space`; of the list
            of rigs for several records).
        start: starting values [SI] of ``space.paths`` (default: the space's reference
            values). A new start with the same space and target reuses the compiled
            programs.
        method: one of `METHODS` (module docstring); default `DEFAULT_METHOD`.
        steps: most iterations (default 30 for the least-squares methods, 100 for
            L-BFGS and Adam).
        duration: simulated duration per seed and step [s] (several records: one
            value for all, or one per record).
        seeds: slip seeds simulated and averaged (as spectra) per step.
        seed: seed of the slip draws (and of the restarts' starts).
        learning_rate: Adam's rate in log units (0.05 = 5 % per step at most,
            roughly) or an optax schedule (step -> rate).
        optimizer: any optax optimiser instead of Adam.
        prior_std: std [log units] of a weak Gaussian prior on each parameter about
            its start (default 1: a factor e), weighted as if the spectral residuals
            were 1 dB rms and independent every `HANN_ENBW` bins. It keeps what the
            data do not constrain near its start instead of wandering to the bounds;
            ``math.inf`` removes it.
        resample: draw fresh slip seeds every step (Adam only; default True for
            Adam). A resampled objective is not deterministic: such a fit never
            reports convergence.
        patience, tol: Adam with resampling: stop when the loss has not improved by
            a relative ``tol`` for ``patience`` steps (reported as not converged).
        ftol, xtol, gtol: the convergence tests (module docstring).
        restarts: refit from this many further starts (the start times random
            factors in `RESTART_FACTORS`, same prior); 'identified' then needs every
            restart to converge and end within `AGREE_STD` reported std of the fit.
        restart_fresh_seeds: each restart also draws other slip seeds (default), so
            the agreement tests the reported std against the seed-to-seed scatter of
            the estimate too; False: the same objective (tests the optimiser only).
        dt, settle: integration step and settling time [s] of the simulations.
        checkpoint: file (.npz) to save the fit's state to every
            ``checkpoint_every`` steps (lm, lbfgs, adam); with ``resume``, a fit
            starts from it.
        progress: show a progress bar (stderr).
        covariance: compute the Laplace covariance at the end (one Jacobian); without
            it ``std`` is NaN and ``status`` 'not computed'.
        callback: called as callback(step, loss, values) after each step.

    Returns:
        `FitResult`; the loss and the covariance at the end are evaluated with a
        fixed set of ``seeds`` seeds. Several records: ``rig`` is the first record's
        fitted rig, ``rigs`` all of them, ``record_losses`` the loss of each.

    Raises:
        ParameterError: bad settings; SimulationError: the starting rig does not
        simulate.
    """
    if method not in METHODS:
        raise ParameterError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    if steps is None:
        steps = 100 if method in ("adam", "lbfgs") else 30
    for name, v in (("steps", steps), ("seeds", seeds), ("checkpoint_every", checkpoint_every)):
        if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
            raise ParameterError(f"{name} must be a positive integer, got {v!r}")
    if not (isinstance(restarts, int) and restarts >= 0):
        raise ParameterError(f"restarts must be a non-negative integer, got {restarts!r}")
    for name, v in (("ftol", ftol), ("xtol", xtol), ("gtol", gtol)):
        if not (math.isfinite(v) and v >= 0):
            raise ParameterError(f"{name} must be finite and >= 0, got {v!r}")
    if not callable(learning_rate) and not (
        math.isfinite(float(learning_rate)) and learning_rate > 0
    ):
        raise ParameterError(f"learning_rate must be finite and > 0, got {learning_rate!r}")
    if not (prior_std > 0):
        raise ParameterError(f"prior_std must be > 0 (inf: no prior), got {prior_std!r}")
    if resume and checkpoint is None:
        raise ParameterError("resume needs a checkpoint file")
    if checkpoint is not None and method.startswith("optx"):
        raise ParameterError(f"method {method!r} runs as one program: no checkpoints")
    targets = (target,) if isinstance(target, SpectralTarget) else tuple(target)
    if not targets or not all(isinstance(t, SpectralTarget) for t in targets):
        raise ParameterError("target must be a SpectralTarget (make_target) or a list of them")
    rigs = (rig,) * len(targets) if isinstance(rig, Rig) else tuple(rig)
    if len(rigs) != len(targets):
        raise ParameterError(f"{len(rigs)} rigs for {len(targets)} targets: give one per target")
    if space.records is not None and space.n_records > len(targets):
        raise ParameterError(
            f"the parameter space names record {space.n_records - 1}; there are "
            f"{len(targets)} targets"
        )
    if space.records is None and len(targets) > 1:
        raise ParameterError("several targets need param_space(list of rigs, ...)")
    durations = (duration,) * len(targets) if np.isscalar(duration) else tuple(duration)
    if len(durations) != len(targets):
        raise ParameterError(f"{len(durations)} durations for {len(targets)} targets")
    for r in rigs:
        validate_rig(r)
    resample = (method == "adam") if resample is None else resample
    if resample and method != "adam":
        raise ParameterError("resample=True needs method='adam'")
    plans, dts = [], []
    for k, (r, t, d) in enumerate(zip(rigs, targets, durations)):
        plan, dt_used = make_plan(d, t.fs, dt=dt, settle=settle, channels=(r.sensor,))
        need = max(t.nperseg)
        if plan.n_out < need:
            which = f" (record {k})" if len(targets) > 1 else ""
            raise ParameterError(
                f"duration={d} s gives {plan.n_out} samples{which}, fewer than nperseg={need}"
            )
        plans.append(plan)
        dts.append(dt_used)
    t_start = time.perf_counter()
    fixed = _keys(seed, 0, seeds)  # the seeds of the start/final evaluations (and LM)

    theta0 = jnp.zeros(space.size) if start is None else jnp.asarray(space.theta(start))
    if not bool(jnp.all(jnp.isfinite(theta0))):
        raise ParameterError("start values must be positive and finite")
    theta0 = space.clip(theta0)
    problem = _Problem(rigs, theta0, space, targets, tuple(plans), tuple(dts), prior_std)

    initial_loss, ok0 = _loss(problem, theta0, fixed)
    if not bool(ok0) or not np.isfinite(float(initial_loss)):
        raise SimulationError("the starting rig does not simulate (non-finite or failed solve)")
    initial_loss = float(initial_loss) - _prior_part(problem, theta0)

    run_kw = dict(
        method=method,
        steps=steps,
        seeds=seeds,
        seed=seed,
        learning_rate=learning_rate,
        optimizer=optimizer,
        resample=resample,
        patience=patience,
        tol=tol,
        crit=(ftol, xtol, gtol),
        fixed=fixed,
    )
    main = _run(
        problem,
        theta0,
        progress=progress,
        callback=callback,
        checkpoint=checkpoint,
        checkpoint_every=checkpoint_every,
        resume=resume,
        **run_kw,
    )
    theta = main["theta"]
    fitted = space.values(theta)

    n = space.size
    reasons = [""] * n
    if covariance:
        if main.get("jac") is not None:
            r, jac = main["r"], main["jac"]
        else:
            r, jac, _ = _residuals_and_jacobian(problem, theta, fixed)
            r, jac = np.asarray(r), np.asarray(jac)
        rel_std, lam_f, vec = _covariance(r, jac, problem.n_residuals, prior_std)
        final = r[: problem.n_residuals]
        final_loss = float(final @ final)
        main["objective"] = float(r @ r)
        if main["converged"]:
            loose = min(UNCONSTRAINED_STD, 0.5 * prior_std)  # the data halve the prior's std?
            status = []
            for i, s in enumerate(rel_std):
                if s < IDENTIFIED_STD:
                    status.append("identified")
                    reasons[i] = f"std {100 * s:.3g} % < {100 * IDENTIFIED_STD:g} %"
                elif s < loose:
                    status.append("weak")
                    reasons[i] = f"std {100 * s:.3g} % >= {100 * IDENTIFIED_STD:g} %"
                else:
                    status.append("unconstrained")
                    reasons[i] = (
                        f"std {100 * s:.3g} % >= {100 * loose:g} %: the data barely inform it"
                    )
        else:
            status = ["not converged"] * n
            reasons = [f"the fit did not converge: {main['reason']}"] * n
    else:
        rel_std, lam_f, vec = np.full(n, np.nan), np.full(n, np.nan), np.full((n, n), np.nan)
        status = ["not computed"] * n
        main["objective"] = float(_loss(problem, theta, fixed)[0])
        final_loss = main["objective"] - _prior_part(problem, theta)

    # restarts: same objective (prior about the same start), other starting points
    runs, spread = [], None
    if restarts:
        rng = np.random.default_rng([seed, 7919])
        lo, hi = (math.log(f) for f in RESTART_FACTORS)
        for k in range(restarts):
            th_k = space.clip(theta0 + jnp.asarray(rng.uniform(lo, hi, n)))
            keys_k = _keys(seed, 100_000 + k, seeds) if restart_fresh_seeds else fixed
            rk = _run(
                problem,
                th_k,
                progress=progress,
                callback=None,
                checkpoint=None,
                checkpoint_every=checkpoint_every,
                resume=False,
                **{**run_kw, "fixed": keys_k},
            )
            fk = float(_loss(problem, rk["theta"], keys_k)[0])
            runs.append(
                {
                    "start": space.values(th_k),
                    "fitted": space.values(rk["theta"]),
                    "theta": np.asarray(rk["theta"]),
                    "objective": fk,
                    "final_loss": fk - _prior_part(problem, rk["theta"]),
                    "converged": rk["converged"],
                    "reason": rk["reason"],
                    "steps": rk["steps"],
                    "evaluations": rk["evaluations"],
                }
            )
        dev = np.abs(np.stack([ru["theta"] for ru in runs]) - np.asarray(theta)[None, :])
        spread = dev.max(axis=0)
        best = main["objective"]
        for i in range(n):
            if status[i] != "identified":
                continue
            why = []
            for k, ru in enumerate(runs):
                if not ru["converged"]:
                    why.append(f"restart {k + 1} did not converge")
                elif dev[k, i] > AGREE_STD * rel_std[i]:
                    other = " (other start and slip seeds)" if restart_fresh_seeds else ""
                    why.append(
                        f"restart {k + 1}{other} ended {100 * dev[k, i]:.3g} % away, more "
                        f"than {AGREE_STD:g} std ({100 * AGREE_STD * rel_std[i]:.3g} %)"
                    )
                elif not restart_fresh_seeds and ru["objective"] < best * (1 - 10 * ftol):
                    why.append(f"restart {k + 1} found a lower loss: the fit is a local minimum")
            if why:
                status[i] = "weak"
                reasons[i] = "downgraded from identified: " + "; ".join(why)
            else:
                reasons[i] += f"; {restarts} restart(s) agree within {AGREE_STD:g} std"

    fitted_rigs = []
    for k, r in enumerate(rigs):
        for i, (p, v) in enumerate(zip(space.paths, fitted)):
            if space.records is None or k in space.records[i]:
                r = set_path(r, split_record(p)[0], float(v))
        fitted_rigs.append(r)
    per_record = {}
    if len(targets) > 1:
        per_record = {
            "initial": [float(v) for v in _record_losses(problem, theta0, fixed)],
            "final": [float(v) for v in _record_losses(problem, theta, fixed)],
        }
    message = ("converged: " if main["converged"] else "not converged: ") + main["reason"]
    return FitResult(
        rig=fitted_rigs[0],
        rigs=fitted_rigs,
        record_losses=per_record,
        paths=space.paths,
        initial=space.values(theta0),
        fitted=fitted,
        std=rel_std * fitted,
        rel_std=rel_std,
        status=status,
        eigenvalues=lam_f,
        eigenvectors=vec,
        history=main["history"],
        initial_loss=initial_loss,
        final_loss=final_loss,
        steps=main["steps"],
        wall_s=time.perf_counter() - t_start,
        method=method,
        message=message,
        units=space.units(),
        converged=main["converged"],
        reason=main["reason"],
        criteria=main["criteria"],
        evaluations=main["evaluations"] + sum(ru["evaluations"] for ru in runs),
        status_reason=reasons,
        restarts=runs,
        spread=spread,
    )


def _prior_part(problem: _Problem, theta) -> float:
    if not math.isfinite(problem.prior_std):
        return 0.0
    d = np.asarray(theta) - np.asarray(problem.prior_mean)
    return HANN_ENBW / problem.n_residuals / problem.prior_std**2 * float(d @ d)


def _run(
    problem: _Problem,
    theta,
    *,
    method,
    steps,
    seeds,
    seed,
    learning_rate,
    optimizer,
    resample,
    patience,
    tol,
    crit,
    fixed,
    progress,
    callback,
    checkpoint,
    checkpoint_every,
    resume,
) -> dict:
    """One optimisation from theta. Returns a dict: theta, converged, reason, steps,
    evaluations, history, criteria, objective, and (when the last iteration computed
    it at the final theta) r and jac."""
    space = problem.space
    c = _Criteria(*crit)
    history: list[float] = []
    step0, evals = 0, 0
    ckpt = pathlib.Path(checkpoint) if checkpoint is not None else None
    opt = opt_state = None
    if method == "adam":
        opt = optimizer or optax.adam(learning_rate)
        opt_state = opt.init(theta)
    elif method == "lbfgs":
        opt_state = _LBFGS.init(theta)
    lr_scale, lam = 1.0, 1e-2
    if resume and ckpt is not None and ckpt.exists():
        st = _load_checkpoint(ckpt, space.paths, method)
        theta = jnp.asarray(st["theta"])
        history, step0, lr_scale, lam = st["history"], st["step"], st["lr_scale"], st["lam"]
        if opt_state is not None:
            treedef = jax.tree.structure(opt_state)
            opt_state = jax.tree.unflatten(treedef, [jnp.asarray(v) for v in st["opt_leaves"]])

    if method.startswith("optx"):
        cls = optx.LevenbergMarquardt if method == "optx-lm" else optx.GaussNewton
        # optimistix's Cauchy test on the step (|dtheta| < atol + rtol |theta|) and on
        # the objective; theta ~ 0 here, so atol = xtol
        solver = cls(rtol=c.ftol, atol=c.xtol)
        try:
            th, n_steps, ok = _optx_solve(problem, theta, fixed, solver, steps)
            th, n_steps, ok = jax.block_until_ready(th), int(n_steps), bool(ok)
        except (eqx.EquinoxRuntimeError, jax.errors.JaxRuntimeError) as e:
            first = str(e).strip().splitlines()
            why = next((ln for ln in first if "non-finite" in ln or "Error" in ln), first[0])
            return dict(
                theta=theta,
                converged=False,
                reason=f"optimistix {cls.__name__} failed: {why.strip()}",
                steps=0,
                evaluations=0,
                history=[],
                criteria=dict(c.values),
                objective=None,
            )
        theta = space.clip(th)
        r, jac, okj = _residuals_and_jacobian(problem, theta, fixed)
        r, jac = np.asarray(r), np.asarray(jac)
        value = float(r @ r)
        g = _scaled_gradient(2 * jac.T @ r, value, theta, space)
        by_grad = c.gradient(g)
        n_steps = int(n_steps)
        if bool(ok):
            reason = (
                f"optimistix {cls.__name__} met its tolerances (rtol {c.ftol:g}, atol {c.xtol:g})"
            )
            reason += f"; {by_grad}" if by_grad else f"; scaled gradient {g:.2g}"
            converged = True
        else:
            converged = by_grad is not None and bool(okj)
            reason = by_grad if converged else c.not_met(f"maximum of {steps} iterations reached")
        return dict(
            theta=theta,
            converged=converged,
            reason=reason,
            steps=n_steps,
            evaluations=n_steps + 1,
            history=[value],
            criteria=dict(c.values),
            objective=value,
            r=r,
            jac=jac,
        )

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=steps, initial=step0, desc=f"fit ({method})", file=sys.stderr)
    converged, reason = False, None
    best, since_best = (min(history) if history else math.inf), 0
    step = step0
    last_r = last_jac = None
    prev_value, prev_theta = None, None
    value = math.nan
    while step < steps:
        last_r = last_jac = None
        if method == "adam":
            keys = _keys(seed, step + 1, seeds) if resample else fixed
            value, grad, ok = _value_and_grad(problem, theta, keys)
            evals += 1
            value = float(value)
            if not (bool(ok) and np.isfinite(value) and bool(jnp.all(jnp.isfinite(grad)))):
                lr_scale *= 0.5
                history.append(math.nan)
                _say(bar, f"step {step}: non-finite loss or gradient; rejected, rate x{lr_scale}")
                if lr_scale < 1e-3:
                    reason = "stopped: repeated non-finite steps"
                    break
                step += 1
                continue
            if not resample:
                if prev_value is not None:
                    reason = c.step(prev_value, value, theta - prev_theta)
                reason = c.gradient(_scaled_gradient(grad, value, theta, space)) or reason
                if reason:
                    converged = True
                    history.append(value)
                    break
            prev_value, prev_theta = value, theta
            with jax.numpy_dtype_promotion("standard"):  # optax mixes int counts and floats
                updates, opt_state = opt.update(grad, opt_state, theta)
            theta = space.clip(theta + lr_scale * updates)
            history.append(value)
        elif method == "lbfgs":
            new_theta, new_state, value, grad, n_ls = _lbfgs_step(problem, theta, opt_state, fixed)
            value = float(value)
            evals += int(n_ls) + (step == step0)  # the first value and gradient
            if not (np.isfinite(value) and bool(jnp.all(jnp.isfinite(grad)))):
                reason = f"stopped: non-finite loss or gradient at iteration {step}"
                break
            # the tests at theta (value and gradient there), before its update
            if prev_value is not None:
                reason = c.step(prev_value, value, theta - prev_theta)
            reason = c.gradient(_scaled_gradient(grad, value, theta, space)) or reason
            history.append(value)
            if reason:
                converged = True
                break
            prev_value, prev_theta = value, theta
            theta, opt_state = space.clip(new_theta), new_state
        else:  # lm
            r, jac, ok = _residuals_and_jacobian(problem, theta, fixed)
            evals += 1
            r, jac = np.asarray(r), np.asarray(jac)
            value = float(r @ r)
            if not (bool(ok) and np.all(np.isfinite(jac)) and np.isfinite(value)):
                raise SimulationError(f"LM iteration {step}: non-finite residuals or Jacobian")
            history.append(value)
            jtj, g = jac.T @ jac, jac.T @ r
            by_grad = c.gradient(_scaled_gradient(2 * g, value, theta, space))
            # the (nearly undamped) Gauss-Newton step from here: its predicted decrease
            # and size; not the last damped step's, which a large damping makes small
            a0 = jtj + 1e-10 * np.diag(np.maximum(np.diag(jtj), 1e-12 * np.trace(jtj)))
            d_gn = np.linalg.solve(a0, g)
            pred = float(r @ r - np.sum((r - jac @ d_gn) ** 2))
            by_gn = c.step(value, value - pred, d_gn, predicted=True)
            if by_grad or by_gn:
                converged, reason, last_r, last_jac = True, by_grad or by_gn, r, jac
                step += 1
                break
            accepted = False
            for _ in range(12):  # raise the damping until a step lowers the loss
                a = jtj + lam * np.diag(np.maximum(np.diag(jtj), 1e-12 * np.trace(jtj)))
                trial = space.clip(theta - np.linalg.solve(a, g))
                new, ok_t = _loss(problem, trial, fixed)
                evals += 1
                new = float(new)
                if bool(ok_t) and np.isfinite(new) and new < value:
                    accepted = True
                    lam = max(lam / 3.0, 1e-7)
                    break
                lam *= 4.0
            if not accepted:
                reason = c.not_met("stalled: no damped step lowers the loss")
                last_r, last_jac = r, jac
                step += 1
                break
            theta = trial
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
            leaves = jax.tree.leaves(opt_state) if opt_state is not None else []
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
        if method == "adam" and resample and since_best >= patience:
            reason = (
                f"early stop: no relative improvement of {tol} in {patience} steps (fresh "
                "seeds every step: a stochastic objective, convergence not tested)"
            )
            break
    if bar is not None:
        bar.close()
    if reason is None:
        reason = c.not_met(f"maximum of {steps} iterations reached")
        if method == "adam" and resample:
            reason = f"maximum of {steps} steps reached (fresh seeds every step: not tested)"
    out = dict(
        theta=theta,
        converged=converged,
        reason=reason,
        steps=step,
        evaluations=evals,
        history=history,
        criteria=dict(c.values),
    )
    if last_jac is not None:
        out.update(r=last_r, jac=last_jac, objective=float(last_r @ last_r))
    else:
        out["objective"] = None  # computed by the caller where needed
    return out


def _say(bar, msg: str) -> None:
    if bar is not None:
        bar.write(msg, file=sys.stderr)
    else:
        print(msg, file=sys.stderr)
