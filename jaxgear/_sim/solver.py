"""A fixed-step classical Runge-Kutta solver for diffrax.

diffrax's Tsit5 spends most of a step on its tableau, error estimate and dense
interpolation; with a fixed step none of that is needed. This is the classical
4-stage, 4th-order method (Hairer, Norsett & Wanner, *Solving ODEs I*, s II.1) as a
diffrax solver: 4 vector-field evaluations per step, no error estimate, linear
dense output (we only save at step ends).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import diffrax
import jax


class RK4(diffrax.AbstractSolver):
    """Classical 4th-order Runge-Kutta, fixed step only."""

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar[Callable[..., diffrax.LocalLinearInterpolation]] = (
        diffrax.LocalLinearInterpolation
    )

    def order(self, terms):
        return 4

    def init(self, terms, t0, t1, y0, args):
        return None

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del solver_state, made_jump
        h = t1 - t0
        tm = t0 + 0.5 * h

        def axpy(a, x, y):  # y + a x over the state pytree
            return jax.tree.map(lambda xi, yi: yi + a * xi, x, y)

        k1 = terms.vf(t0, y0, args)
        k2 = terms.vf(tm, axpy(0.5 * h, k1, y0), args)
        k3 = terms.vf(tm, axpy(0.5 * h, k2, y0), args)
        k4 = terms.vf(t1, axpy(h, k3, y0), args)
        y1 = jax.tree.map(
            lambda y, a, b, c, d: y + (h / 6.0) * (a + 2.0 * (b + c) + d), y0, k1, k2, k3, k4
        )
        return y1, None, dict(y0=y0, y1=y1), None, diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)
