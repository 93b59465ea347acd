"""The optimisation loop of a fit: stopping criteria, checkpoints, progress.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx

from jaxgear import (
    ParameterError,
    SimulationError,
)

from ._problem import (
    _LBFGS,
    _keys,
    _lbfgs_step,
    _loss,
    _optx_solve,
    _Problem,
    _residuals_and_jacobian,
    _value_and_grad,
)
from ._space import ParamSpace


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


def _scaled_gradient(grad, value, theta, space: ParamSpace) -> float:
    """max_i |g_i| / F, leaving out components that push against a bound."""
    g, th = np.asarray(grad, dtype=float), np.asarray(theta, dtype=float)
    lo, hi = space.theta_bounds()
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
                new, ok_t, _ = _loss(problem, trial, fixed)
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
