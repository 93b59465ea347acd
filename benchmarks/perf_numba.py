"""The numba anchor (issue 12, item 7): a hand-written numba RK4 of jaxgear's model.

What a performance-minded user without JAX would write: the parameters are read once
out of `jaxgear.testing.reference_model` (the NumPy oracle, so the DOF order and
every number follow the rig) into flat arrays, and one ``@njit`` function evaluates
the whole vector field with scalar loops (sparse K and C rows; Hertz ball contacts
with clearance and the smooth contact ramp; the Catmull-Rom slip spline; localized
outer, inner and ball faults and extended rough-arc faults; the gear mesh with its
stiffness spline, static transmission error, tooth spall and crack; the random
bearing excitation when the rig has one). A second ``@njit`` function is the classical
fixed-step RK4 on jaxgear's time grid (t_i = i dt), saving the sensor acceleration
once per step; the field at a step's end is reused as the next step's first stage,
so a step costs 4 evaluations, as jaxgear's.

Before anything is timed, each case is checked (the script exits with status 1 and
says why if any check fails):

* the forces at ``--states`` random states near the static equilibrium, and at 2000
  times over 5 shaft turns (so that every bearing and tooth fault is met), equal
  ``ReferenceModel.forces`` to ``<= 1e-12`` of the force magnitude (the largest of
  |F_static|, |K q|, |C v| and the contact forces); the faults' loss of contact
  is also compared with ``ReferenceModel.contact_loss`` at 4000 times;
* ``--check-steps`` steps of the numba RK4 (from the equilibrium with 1 mm/s random
  velocities) equal the same RK4 written in NumPy with the reference field, sensor
  acceleration to ``<= 1e-10`` of its peak.

Cases: the UNSW paper case (0.5 mm notch on one ball of ``out_a``, the timed case),
the healthy UNSW rig, CWRU with an outer-race fault, and two field-only variants
(UNSW with an inner and an extended outer fault; UNSW with tooth spall, crack,
transmission error and random excitation put into the reference model).

Timing (UNSW paper case, default step shrunk to 11 steps per 48 kHz sample,
1.894 us): compilation apart (numba: the first call; jaxgear:
``jax.jit(trajectory, static_argnums=3).lower(...).compile()``), then the median of
``--repeats`` runs of the same number of steps for each, CPU time
(``time.process_time``, all threads) and wall time per step. The ratio
jaxgear / numba is the issue's target (<= 1.0 in CPU time). jaxgear's decimated
output is also compared with the numba trajectory put through the same filter.

    python benchmarks/perf_numba.py [--duration 0.05] [--repeats 3] [--quick] [--json OUT]

Prints one JSON document on stdout (progress on stderr). Needs numba
(``pip install ".[bench]"``).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import math
import os
import statistics
import sys
import time

import jaxgear

jaxgear.use_recommended_xla_flags()  # before JAX's first computation

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np

try:
    import numba
    from numba import njit
except ImportError:  # pragma: no cover - the bench extra
    sys.exit('perf_numba.py needs numba: pip install ".[bench]"')

from perf_common import FS, log, machine, paper_rig

from jaxgear import DEFAULT_DT, KNOTS_PER_REV, draw_excitation, draw_slips, make_plan, trajectory
from jaxgear.testing import fir_taps, reference_equilibrium, reference_model  # the NumPy oracle

FIELD_TOL = 1e-12  # forces, relative to the force magnitude
TRAJ_TOL = 1e-10  # sensor acceleration, relative to its peak
PI = math.pi
TWO_PI = 2.0 * math.pi

# ----------------------------------------------------------------------------------
# the model as flat arrays

NbModel = collections.namedtuple(
    "NbModel",
    [
        # linear part: M a = F_static - K q - C v (+ contacts); K and C as CSR rows
        "mass", "f_static", "lin_ptr", "lin_col", "lin_k", "lin_c",
        # bearing blocks (B)
        "bidx", "starts", "cage_rate", "shaft_rate", "spin_rate", "r_inner", "r_outer",
        "cage_angle0", "slip_scale",
        # balls (N), balls of block b are starts[b] .. starts[b + 1] - 1
        "base", "kb_rows", "exponent", "cos_alpha", "clearance", "eps", "local",
        "slip_coef", "n_knots", "balls_only", "cos_base", "sin_base", "small_slip",
        # faults (F)
        "f_block", "f_kind", "f_angle", "f_ball", "f_edge", "f_depth_race", "f_w_race",
        "f_depth_out", "f_w_out", "f_d_in_ball", "f_w_in_ball", "f_width", "f_depth",
        "f_rough", "f_n_rough",
        # meshes (G)
        "m_idx", "m_rb1", "m_rb2", "m_z1", "m_coef", "m_n_angle", "m_step", "m_pair_s",
        "m_pair_k", "m_n_pts", "m_n_pairs", "m_damping", "m_eps", "m_ste", "m_tooth",
        "m_spall_depth", "m_spall_start", "m_spall_end", "m_crack", "shaft_hz",
        # random bearing excitation (knots (n, B, 2); has_exc False: none)
        "has_exc", "exc_knots", "exc_scale", "exc_h",
    ],
)  # fmt: skip


def pack(model) -> NbModel:
    """Read a `ReferenceModel` into the arrays of the numba field (no values changed)."""
    n = model.n
    ptr, col, kv, cv = [0], [], [], []
    for i in range(n):
        (nz,) = np.nonzero((model.k[i] != 0) | (model.c[i] != 0))
        col += nz.tolist()
        kv += model.k[i, nz].tolist()
        cv += model.c[i, nz].tolist()
        ptr.append(len(col))
    b, br = model.balls, model.bearings
    nb = br.idx.shape[0]
    f64 = lambda x: np.ascontiguousarray(np.asarray(x, dtype=np.float64))
    i64 = lambda x: np.ascontiguousarray(np.asarray(x, dtype=np.int64))
    starts = np.append(b.starts, b.block.shape[0])
    n_knots, n_balls = b.slip_coef.shape[:2]

    faults = model.faults
    n_rough = max([1] + [fl.roughness.shape[0] for fl in faults])
    rough = np.zeros((len(faults), n_rough))
    for i, fl in enumerate(faults):
        rough[i, : fl.roughness.shape[0]] = fl.roughness

    def fcol(fn, dtype=np.float64):
        return np.ascontiguousarray(np.array([fn(fl) for fl in faults], dtype=dtype))

    meshes = model.meshes
    n_ang = max([1] + [m.coef.shape[1] for m in meshes])
    n_pts = max([2] + [m.pair_s.shape[0] for m in meshes])
    coef = np.zeros((len(meshes), 4, n_ang))
    pair_s, pair_k = np.zeros((len(meshes), n_pts)), np.zeros((len(meshes), n_pts))
    for i, m in enumerate(meshes):
        coef[i, :, : m.coef.shape[1]] = m.coef
        pair_s[i, : m.pair_s.shape[0]] = m.pair_s
        pair_k[i, : m.pair_k.shape[0]] = m.pair_k

    def mcol(fn, dtype=np.float64):
        return np.ascontiguousarray(np.array([fn(m) for m in meshes], dtype=dtype))

    if model.excitation is None:
        exc_knots, exc_scale, exc_h = np.zeros((4, nb, 2)), 0.0, 1.0
    else:
        exc_knots, exc_scale, exc_h = model.excitation
    return NbModel(
        mass=f64(model.mass),
        f_static=f64(model.f_static),
        lin_ptr=i64(ptr),
        lin_col=i64(col),
        lin_k=f64(kv),
        lin_c=f64(cv),
        bidx=i64(br.idx),
        starts=i64(starts),
        cage_rate=f64(br.cage_rate),
        shaft_rate=f64(br.shaft_rate),
        spin_rate=f64(br.spin_rate),
        r_inner=f64(br.r_inner),
        r_outer=f64(br.r_outer),
        cage_angle0=float(model.cage_angle0),
        slip_scale=KNOTS_PER_REV / (2.0 * math.pi),
        base=f64(b.base),
        kb_rows=f64(b.kb_rows),
        exponent=f64(b.exponent),
        cos_alpha=f64(b.cos_alpha),
        clearance=f64(b.clearance),
        eps=f64(b.eps),
        local=i64(b.local),
        slip_coef=f64(b.slip_coef.reshape(n_knots * n_balls, 4)),
        n_knots=int(n_knots),
        balls_only=bool(b.balls_only),
        cos_base=f64(np.cos(b.base)),
        sin_base=f64(np.sin(b.base)),
        small_slip=bool(np.abs(b.slip_coef).sum(axis=-1).max() < 0.05),  # |slip| bound
        f_block=fcol(lambda f: f.block, np.int64).reshape(-1),
        f_kind=fcol(lambda f: f.kind, np.int64).reshape(-1),
        f_angle=fcol(lambda f: f.angle).reshape(-1),
        f_ball=fcol(lambda f: f.ball, np.int64).reshape(-1),
        f_edge=fcol(lambda f: f.edge).reshape(-1),
        f_depth_race=fcol(lambda f: f.depth_in if f.kind == 2 else f.depth_out).reshape(-1),
        f_w_race=fcol(lambda f: f.w_in if f.kind == 2 else f.w_out).reshape(-1),
        f_depth_out=fcol(lambda f: f.depth_out).reshape(-1),
        f_w_out=fcol(lambda f: f.w_out).reshape(-1),
        f_d_in_ball=fcol(lambda f: f.d_in_ball).reshape(-1),
        f_w_in_ball=fcol(lambda f: f.w_in_ball).reshape(-1),
        f_width=fcol(lambda f: f.width).reshape(-1),
        f_depth=fcol(lambda f: f.depth).reshape(-1),
        f_rough=f64(rough),
        f_n_rough=fcol(lambda f: f.roughness.shape[0], np.int64).reshape(-1),
        m_idx=i64(np.array([m.idx for m in meshes], dtype=np.int64).reshape(-1, 4)),
        m_rb1=mcol(lambda m: m.rb1).reshape(-1),
        m_rb2=mcol(lambda m: m.rb2).reshape(-1),
        m_z1=mcol(lambda m: m.z1, np.int64).reshape(-1),
        m_coef=f64(coef),
        m_n_angle=mcol(lambda m: m.coef.shape[1], np.int64).reshape(-1),
        m_step=mcol(lambda m: m.step).reshape(-1),
        m_pair_s=f64(pair_s),
        m_pair_k=f64(pair_k),
        m_n_pts=mcol(lambda m: m.pair_s.shape[0], np.int64).reshape(-1),
        m_n_pairs=mcol(lambda m: m.n_pairs, np.int64).reshape(-1),
        m_damping=mcol(lambda m: m.damping).reshape(-1),
        m_eps=mcol(lambda m: m.eps).reshape(-1),
        m_ste=mcol(lambda m: m.ste).reshape(-1),
        m_tooth=mcol(lambda m: round(m.fault_tooth), np.int64).reshape(-1),
        m_spall_depth=mcol(lambda m: m.spall_depth).reshape(-1),
        m_spall_start=mcol(lambda m: m.spall_start).reshape(-1),
        m_spall_end=mcol(lambda m: m.spall_end).reshape(-1),
        m_crack=mcol(lambda m: m.crack_ratio).reshape(-1),
        shaft_hz=float(model.shaft_hz),
        has_exc=model.excitation is not None,
        exc_knots=f64(exc_knots),
        exc_scale=float(exc_scale),
        exc_h=float(exc_h),
    )


# ----------------------------------------------------------------------------------
# the vector field
#
# error_model="numpy": no zero-division checks on every '/' and '%' (1.8 -> 1.1 us per
# evaluation on the UNSW rig)


@njit(inline="always", error_model="numpy")
def _smooth(d, eps):
    """(d + sqrt(d^2 + eps^2)) / 2 without cancellation below onset."""
    r = math.sqrt(d * d + eps * eps)
    if d >= 0.0:
        return 0.5 * (d + r)
    return 0.5 * eps * eps / (r - d)


@njit(inline="always", error_model="numpy")
def _wrap(a):
    return (a + PI) % TWO_PI - PI


@njit(inline="always", error_model="numpy")
def _profile(u, half_width, edge):
    if half_width <= 0.0:
        return 0.0
    r = min(max((half_width - abs(u)) / (edge * half_width), 0.0), 1.0)
    return 0.5 - 0.5 * math.cos(PI * r)


@njit(inline="always", error_model="numpy")
def _catmull(p0, p1, p2, p3, s):
    return 0.5 * (
        2.0 * p1
        + (p2 - p0) * s
        + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * (s * s)
        + (3.0 * p1 - p0 - 3.0 * p2 + p3) * (s * s * s)
    )


@njit(error_model="numpy")
def forces(t, q, v, m, f, fscal, loss_out):
    """All forces on the DOFs at time t [N], written into f.

    fscal: scratch (one per fault). loss_out: empty, or one per ball to receive the
    faults' loss of contact (for the check). One function with no calls that take
    the model: passing the tuple of arrays to a helper costs a reference count per
    array and call, 0.6 us per ball when measured.
    """
    n = q.shape[0]
    for i in range(n):
        acc = m.f_static[i]
        for p in range(m.lin_ptr[i], m.lin_ptr[i + 1]):
            j = m.lin_col[p]
            acc -= m.lin_k[p] * q[j] + m.lin_c[p] * v[j]
        f[i] = acc
    # the time-only part of each fault: a race fault's centre angle, a ball spall's
    # loss of contact, an extended fault's shaft angle
    n_f = m.f_kind.shape[0]
    for k in range(n_f):
        kind = m.f_kind[k]
        blk = m.f_block[k]
        if kind == 1:
            fscal[k] = m.f_angle[k]
        elif kind == 2:
            fscal[k] = m.f_angle[k] + m.shaft_rate[blk] * t
        elif kind == 3:
            # eq 7: the spall meets the outer race, then the inner race, once per spin
            phi_s = m.spin_rate[blk] * t + m.f_angle[k]
            w_out, w_in, edge = m.f_w_out[k], m.f_w_in_ball[k], m.f_edge[k]
            sp = m.f_depth_out[k] * _profile(_wrap(phi_s - w_out), w_out, edge)
            sp += m.f_d_in_ball[k] * _profile(_wrap(phi_s - PI - w_in), w_in, edge)
            fscal[k] = sp
        else:
            fscal[k] = m.shaft_rate[blk] * t
    want_loss = loss_out.shape[0] > 0
    # bearings: every rolling element of every block
    n_b = m.bidx.shape[0]
    n_balls = m.base.shape[0]
    for b in range(n_b):
        cage = m.cage_rate[b] * t + m.cage_angle0
        u = cage * m.slip_scale
        kf = math.floor(u)
        s = u - kf
        row0 = (int(kf) % m.n_knots) * n_balls
        cc, sc = math.cos(cage), math.sin(cage)
        isx, isy, ipx, ipy = m.bidx[b, 0], m.bidx[b, 1], m.bidx[b, 2], m.bidx[b, 3]
        dx = q[isx] - q[ipx]
        dy = q[isy] - q[ipy]
        fx = 0.0
        fy = 0.0
        for j in range(m.starts[b], m.starts[b + 1]):
            c0 = m.slip_coef[row0 + j, 0]
            c1 = m.slip_coef[row0 + j, 1]
            c2 = m.slip_coef[row0 + j, 2]
            c3 = m.slip_coef[row0 + j, 3]
            sl = ((c3 * s + c2) * s + c1) * s + c0
            phi = m.base[j] + cage + sl
            if m.small_slip:
                # cos, sin of base + cage + slip by angle addition, the slip's by Taylor
                # series (slip < 0.05 rad: truncation < 1e-15; as jaxgear does)
                ca_ = m.cos_base[j] * cc - m.sin_base[j] * sc
                sa_ = m.sin_base[j] * cc + m.cos_base[j] * sc
                s2 = sl * sl
                cs = 1.0 - s2 * (0.5 - s2 * (1.0 / 24.0 - s2 * (1.0 / 720.0 - s2 / 40320.0)))
                ss = sl * (1.0 - s2 * (1.0 / 6.0 - s2 * (1.0 / 120.0 - s2 / 5040.0)))
                cp = ca_ * cs - sa_ * ss
                sp = sa_ * cs + ca_ * ss
            else:
                cp = math.cos(phi)
                sp = math.sin(phi)
            loss = 0.0
            for k in range(n_f):
                if m.f_block[k] != b:
                    continue
                kind = m.f_kind[k]
                if kind == 1 or kind == 2:
                    loss += m.f_depth_race[k] * _profile(
                        _wrap(phi - fscal[k]), m.f_w_race[k], m.f_edge[k]
                    )
                elif kind == 3:
                    if m.local[j] == m.f_ball[k]:
                        loss += fscal[k]
                elif m.f_n_rough[k] >= 4:
                    # extended fault: a rough arc, Catmull-Rom through seeded knots
                    inner = kind == 5
                    half = 0.5 * m.f_width[k] / (m.r_inner[b] if inner else m.r_outer[b])
                    uk = _wrap(phi - m.f_angle[k] - (fscal[k] if inner else 0.0))
                    nr = m.f_n_rough[k]
                    x = min(max((uk + half) / (2.0 * half), 0.0), 1.0) * (nr - 1)
                    jr = min(max(int(math.floor(x)), 0), nr - 2)
                    sr = x - jr
                    r = _catmull(
                        m.f_rough[k, max(jr - 1, 0)],
                        m.f_rough[k, jr],
                        m.f_rough[k, jr + 1],
                        m.f_rough[k, min(jr + 2, nr - 1)],
                        sr,
                    )
                    r = min(max(r, 0.0), 1.0)
                    loss += m.f_depth[k] * r * _profile(uk, half, m.f_edge[k])
            if want_loss:
                loss_out[j] = loss
            ca = m.cos_alpha[j]
            d = (dx * cp + dy * sp) * ca - m.clearance[j] - loss
            dp = _smooth(d, m.eps[j])
            if m.balls_only:
                load = m.kb_rows[j] * (dp * math.sqrt(dp))
            else:
                load = m.kb_rows[j] * dp ** m.exponent[j]
            qr = load * ca
            fx += qr * cp
            fy += qr * sp
        # the balls push the pedestal by (fx, fy), the shaft by -(fx, fy)
        f[ipx] += fx
        f[isx] -= fx
        f[ipy] += fy
        f[isy] -= fy
    # gear meshes
    for g in range(m.m_rb1.shape[0]):
        i1, i2, y1, y2 = m.m_idx[g, 0], m.m_idx[g, 1], m.m_idx[g, 2], m.m_idx[g, 3]
        rb1, rb2, eps, z1 = m.m_rb1[g], m.m_rb2[g], m.m_eps[g], m.m_z1[g]
        angle = 2.0 * PI * m.shaft_hz * t
        delta = rb1 * q[i1] - rb2 * q[i2] + q[y1] - q[y2]
        delta_dot = rb1 * v[i1] - rb2 * v[i2] + v[y1] - v[y2]
        delta -= m.m_ste[g] * math.sin(z1 * angle)
        d_plus = _smooth(delta, eps)
        n_ang = m.m_n_angle[g]
        step = m.m_step[g]
        uu = (angle % (step * n_ang)) / step
        ja = min(int(math.floor(uu)), n_ang - 1)
        x = (uu - ja) * step
        force = (
            ((m.m_coef[g, 0, ja] * x + m.m_coef[g, 1, ja]) * x + m.m_coef[g, 2, ja]) * x
            + m.m_coef[g, 3, ja]
        ) * d_plus
        if m.m_spall_depth[g] != 0.0 or m.m_crack[g] != 0.0:
            mesh_period = 2.0 * PI / z1
            n_mesh = int(math.floor(angle / mesh_period))
            s_new = rb1 * (angle - n_mesh * mesh_period)
            n_pts = m.m_n_pts[g]
            length = m.m_pair_s[g, n_pts - 1]
            mid = 0.5 * (m.m_spall_start[g] + m.m_spall_end[g])
            half = 0.5 * (m.m_spall_end[g] - m.m_spall_start[g])
            for p in range(m.m_n_pairs[g]):
                if (n_mesh - p) % z1 != m.m_tooth[g]:
                    continue
                sp_ = s_new + p * rb1 * mesh_period
                kp = 0.0
                if 0.0 <= sp_ <= length:
                    # np.interp(sp_, pair_s, pair_k)
                    xp, fp = m.m_pair_s[g], m.m_pair_k[g]
                    if sp_ >= xp[n_pts - 1]:
                        kp = fp[n_pts - 1]
                    else:
                        lo, hi = 0, n_pts - 1
                        while hi - lo > 1:
                            mid_ = (lo + hi) // 2
                            if xp[mid_] <= sp_:
                                lo = mid_
                            else:
                                hi = mid_
                        slope = (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo])
                        kp = slope * (sp_ - xp[lo]) + fp[lo]
                spall = _profile(sp_ / length - mid, half, 0.5)
                lowered = _smooth(delta - m.m_spall_depth[g] * spall, eps)
                force -= m.m_crack[g] * kp * d_plus + kp * (d_plus - lowered)
        gate = 0.5 * (1.0 + delta / math.sqrt(delta * delta + eps * eps))
        force += m.m_damping[g] * delta_dot * gate
        f[i1] -= rb1 * force
        f[i2] += rb2 * force
        f[y1] -= force
        f[y2] += force
    # random bearing excitation: a Catmull-Rom spline through knots every h seconds
    if m.has_exc:
        nk = m.exc_knots.shape[0]
        u = t / m.exc_h + 1.0
        kf = min(max(math.floor(u), 1.0), nk - 3.0)
        s = u - kf
        k = int(kf)
        for b in range(n_b):
            for a in range(2):
                fe = m.exc_scale * _catmull(
                    m.exc_knots[k - 1, b, a],
                    m.exc_knots[k, b, a],
                    m.exc_knots[k + 1, b, a],
                    m.exc_knots[k + 2, b, a],
                    s,
                )
                f[m.bidx[b, a]] += fe  # shaft
                f[m.bidx[b, 2 + a]] -= fe  # pedestal


@njit(error_model="numpy")
def rk4(q0, v0, dt, n_steps, m, sensor, out):
    """Classical RK4 on t_i = i dt; out[i] = sensor acceleration at t_(i+1).

    The stages are jaxgear's (`jaxgear.RK4`) operation for operation. Written
    with `forces` called directly and the division by the mass in the stage loops:
    the same arithmetic behind a small inlined helper ran at 7.2 instead of 4.5 us per
    step (numba 0.68).
    """
    n = q0.shape[0]
    q, v = q0.copy(), v0.copy()
    qt, vt = np.empty(n), np.empty(n)
    a1, a2, a3, a4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    fscal = np.empty(max(m.f_kind.shape[0], 1))
    no_loss = np.empty(0)
    forces(0.0, q, v, m, a1, fscal, no_loss)
    for k in range(n):
        a1[k] /= m.mass[k]
    for i in range(n_steps):
        t0 = dt * i
        t1 = dt * (i + 1)
        h = t1 - t0
        tm = t0 + 0.5 * h
        hh = 0.5 * h
        # k1 = (v, a1), k2 = (v + h/2 a1, a2), k3 = (v + h/2 a2, a3), k4 = (v + h a3, a4)
        for k in range(n):
            qt[k] = q[k] + hh * v[k]
            vt[k] = v[k] + hh * a1[k]
        forces(tm, qt, vt, m, a2, fscal, no_loss)
        for k in range(n):
            a2[k] /= m.mass[k]
            qt[k] = q[k] + hh * (v[k] + hh * a1[k])
            vt[k] = v[k] + hh * a2[k]
        forces(tm, qt, vt, m, a3, fscal, no_loss)
        for k in range(n):
            a3[k] /= m.mass[k]
            qt[k] = q[k] + h * (v[k] + hh * a2[k])
            vt[k] = v[k] + h * a3[k]
        forces(t1, qt, vt, m, a4, fscal, no_loss)
        h6 = h / 6.0
        for k in range(n):
            a4[k] /= m.mass[k]
            v2 = v[k] + hh * a1[k]
            v3 = v[k] + hh * a2[k]
            v4 = v[k] + h * a3[k]
            q[k] = q[k] + h6 * (v[k] + 2.0 * (v2 + v3) + v4)
            v[k] = v[k] + h6 * (a1[k] + 2.0 * (a2[k] + a3[k]) + a4[k])
        forces(t1, q, v, m, a1, fscal, no_loss)  # the next step's first stage
        for k in range(n):
            a1[k] /= m.mass[k]
        out[i] = a1[sensor]
    return q, v


def numpy_rk4(model, q0, v0, dt, n_steps) -> np.ndarray:
    """The same RK4 in NumPy with the reference field (the trajectory oracle)."""
    n = model.n
    y = np.concatenate([q0, v0])
    out = np.empty(n_steps)
    k1 = model.rhs(0.0, y)
    for i in range(n_steps):
        t0, t1 = dt * i, dt * (i + 1)
        h = t1 - t0
        tm = t0 + 0.5 * h
        k2 = model.rhs(tm, y + 0.5 * h * k1)
        k3 = model.rhs(tm, y + 0.5 * h * k2)
        k4 = model.rhs(t1, y + h * k3)
        y = y + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        k1 = model.rhs(t1, y)
        out[i] = k1[n + model.sensor]
    return out


# ----------------------------------------------------------------------------------
# cases and checks


def build(rig, dt: float, n_steps: int, seed: int = 0):
    """The reference model of a rig with jaxgear's draws (as `reference_solve`)."""
    key = jax.random.key(seed)
    op = rig.operating
    exc = draw_excitation(
        jax.random.fold_in(key, 1),
        op.force_psd,
        op.force_band,
        dt * (n_steps + 1),
        len(rig.blocks),
    )
    return reference_model(rig, draw_slips(rig, key), exc)


def cases() -> dict:
    """name -> (rig, how the reference model is modified or None, trajectory check?)."""
    unsw = jaxgear.rig("unsw")
    cwru = jaxgear.rig("cwru")
    w = jaxgear.DEFAULT_FAULT_WIDTH
    cwru_block = cwru.sensor.split(".")[0]
    both = jaxgear.combine_faults(
        jaxgear.fault("inner", w["inner"]),
        jaxgear.fault("extended_outer", 4e-3, seed=3),
    )

    def teeth_and_excitation(model):
        rng = np.random.default_rng(7)
        meshes = tuple(
            dataclasses.replace(
                m,
                spall_depth=20e-6,
                spall_start=0.2,
                spall_end=0.6,
                crack_ratio=0.3,
                ste=2e-6,
                fault_tooth=1.0,
            )
            for m in model.meshes
        )
        # knots every 25 us over the times of the field check (as `draw_excitation`)
        h = 2.5e-5
        n = math.ceil(max(0.2, 5.0 / model.shaft_hz) / h) + 4
        knots = rng.standard_normal((n, len(model.bearings.names), 2))
        return dataclasses.replace(model, meshes=meshes, excitation=(knots, 30.0, h))

    return {
        "unsw_paper": (paper_rig(), None, True),
        "unsw_healthy": (unsw, None, True),
        "cwru_outer": (jaxgear.with_fault(cwru, cwru_block, jaxgear.fault("outer", w["outer"])),)
        + (None, True),
        "unsw_inner_extended": (jaxgear.with_fault(unsw, "out_a", both), None, False),
        "unsw_teeth_excitation": (unsw, teeth_and_excitation, False),
    }


def check_field(model, nb, q0, states: int, rng) -> dict:
    """Numba forces against `ReferenceModel.forces` at random states near q0 (and
    along 5 shaft turns, so that every fault is met), and the faults' loss of contact
    against `ReferenceModel.contact_loss`."""
    n = model.n
    f = np.empty(n)
    fscal = np.empty(max(len(model.faults), 1))
    no_loss = np.empty(0)
    sigma = np.maximum(0.2 * np.abs(q0), 1e-7)
    worst = 0.0
    for _ in range(states):
        t = float(rng.uniform(0.0, 0.2))
        q = q0 + sigma * rng.standard_normal(n)
        v = 1e-3 * rng.standard_normal(n)
        ref = model.forces(t, q, v)
        forces(t, q, v, nb, f, fscal, no_loss)
        scale = max(
            np.abs(model.f_static).max(),
            np.abs(model.k @ q).max(),
            np.abs(model.c @ v).max(),
            np.abs(model.bearing_forces(t, q)).max(),
        )
        worst = max(worst, float(np.abs(f - ref).max() / scale))
    out = {"states": states, "max_rel_force_error": worst}
    # forces along time at states near q0: every fault (bearing and tooth) is met
    ts = rng.uniform(0.0, 5.0 / model.shaft_hz, 2000)
    worst = 0.0
    for t in ts:
        q = q0 + 0.05 * sigma * rng.standard_normal(n)
        v = 1e-3 * rng.standard_normal(n)
        ref = model.forces(t, q, v)
        forces(t, q, v, nb, f, fscal, no_loss)
        scale = max(np.abs(model.f_static).max(), np.abs(model.k @ q).max())
        worst = max(worst, float(np.abs(f - ref).max() / scale))
    out["sweep_times"] = int(ts.shape[0])
    out["sweep_max_rel_force_error"] = worst
    if model.faults:
        # loss of contact alone: many times, so that every fault is met
        period = 1.0 / model.shaft_hz
        ts = rng.uniform(0.0, 5.0 * period, 4000)
        loss_err, loss_max = 0.0, 0.0
        got, zero = np.empty(nb.base.shape[0]), np.zeros(n)
        for t in ts:
            ref = model.contact_loss(t, model.ball_angles(t))
            forces(t, q0, zero, nb, f, fscal, got)
            loss_err = max(loss_err, float(np.abs(got - ref).max()))
            loss_max = max(loss_max, float(np.abs(ref).max()))
        out["loss_times"] = int(ts.shape[0])
        out["loss_peak_m"] = loss_max
        out["max_rel_loss_error"] = loss_err / loss_max if loss_max > 0 else loss_err
    return out


def check_case(name, rig, modify, traj, states, steps, dt, rng) -> dict:
    t0 = time.perf_counter()
    model = build(rig, dt, steps)
    if modify is not None:
        model = modify(model)
    q0 = reference_equilibrium(model)
    nb = pack(model)
    res = {"dofs": model.n, "balls": int(nb.base.shape[0]), "faults": len(model.faults)}
    res["meshes"] = len(model.meshes)
    res["excitation"] = model.excitation is not None
    res["field"] = check_field(model, nb, q0, states, rng)
    if traj:
        # from the equilibrium with 1 mm/s random velocities: a record that moves from
        # the first step (from rest, CWRU's sensor stays within 2e-3 m/s^2 of static
        # for 2000 steps, and a peak that small is at the rounding level of its forces)
        v0 = 1e-3 * rng.standard_normal(model.n)
        ref = numpy_rk4(model, q0, v0, dt, steps)
        got = np.empty(steps)
        rk4(q0, v0, dt, steps, nb, model.sensor, got)
        peak = float(np.abs(ref).max())
        res["trajectory"] = {
            "steps": steps,
            "dt": dt,
            "what": "sensor acceleration, numba RK4 vs the same RK4 in NumPy on the "
            "reference, from the equilibrium with 1 mm/s random velocities",
            "peak_m_s2": peak,
            "max_rel_peak_error": float(np.abs(got - ref).max() / peak),
        }
    res["check_s"] = round(time.perf_counter() - t0, 2)
    fe = res["field"]
    ok = all(
        fe.get(k, 0.0) <= FIELD_TOL
        for k in ("max_rel_force_error", "sweep_max_rel_force_error", "max_rel_loss_error")
    )
    if traj:
        ok = ok and res["trajectory"]["max_rel_peak_error"] <= TRAJ_TOL
    res["ok"] = bool(ok)
    log(f"  {name}: {json.dumps(res)}")
    return res


# ----------------------------------------------------------------------------------
# timing


def _times(fn, repeats):
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return walls, cpus


def _per_step(walls, cpus, steps) -> dict:
    us = lambda x: round(1e6 * x / steps, 3)
    return {
        "cpu_us_per_step": us(statistics.median(cpus)),
        "wall_us_per_step": us(statistics.median(walls)),
        "cpu_us_per_step_all": [us(c) for c in cpus],
        "wall_us_per_step_all": [us(w) for w in walls],
        "cpu_s_median": round(statistics.median(cpus), 4),
        "run_s_median": round(statistics.median(walls), 4),
    }


def time_numba(model, q0, dt, n_steps, repeats) -> tuple[dict, np.ndarray]:
    nb = pack(model)
    v0 = np.zeros(model.n)
    out = np.empty(n_steps)
    walls, cpus = _times(lambda: rk4(q0, v0, dt, n_steps, nb, model.sensor, out), repeats)
    return _per_step(walls, cpus, n_steps), out


def time_jaxgear(rig, duration, settle, repeats):
    plan, dt = make_plan(duration, FS, dt=DEFAULT_DT, settle=settle, channels=(rig.sensor,))
    key, dtj = jax.random.key(0), jnp.asarray(dt)
    t0, c0 = time.perf_counter(), time.process_time()
    compiled = jax.jit(trajectory, static_argnums=3).lower(rig, key, dtj, plan).compile()
    compile_s, compile_cpu = time.perf_counter() - t0, time.process_time() - c0
    res = {}

    def go():
        res["out"] = jax.block_until_ready(compiled(rig, key, dtj))

    go()  # one warm-up run (first-call allocations)
    walls, cpus = _times(go, repeats)
    acc, ok = res["out"]
    info = {
        "program": "jax.jit(trajectory, static_argnums=3), the whole run (equilibrium, "
        "integration, FIR, decimation)",
        "compile_s": round(compile_s, 2),
        "compile_cpu_s": round(compile_cpu, 2),
        "ok": bool(ok),
        **_per_step(walls, cpus, plan.n_steps),
    }
    return info, np.asarray(acc)[:, 0], plan, dt


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, help="timed record [s] (default 0.05)")
    ap.add_argument("--settle", type=float, default=0.0, help="settling [s] of the timed run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--states", type=int, default=20, help="random states of the field check")
    ap.add_argument("--check-steps", type=int, help="RK4 steps of the trajectory check (2000)")
    ap.add_argument("--quick", action="store_true", help="tiny sizes (a smoke test)")
    ap.add_argument("--json", help="also write the JSON document here")
    a = ap.parse_args()
    duration = a.duration or (0.004 if a.quick else 0.05)
    check_steps = a.check_steps or (300 if a.quick else 2000)
    doc = {
        "benchmark": "numba",
        "quick": a.quick,
        "machine": machine(),
        "numba": numba.__version__,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }
    plan, dt = make_plan(duration, FS, dt=DEFAULT_DT, settle=a.settle, channels=("x",))
    log(f"numba {numba.__version__}; dt = {dt:.6g} s, {plan.n_steps} timed steps")

    # numba compile (first call) apart
    rig = paper_rig()
    model = build(rig, dt, plan.n_steps)
    nb = pack(model)
    c0, t0 = time.process_time(), time.perf_counter()
    rk4(np.zeros(model.n), np.zeros(model.n), dt, 1, nb, model.sensor, np.empty(1))
    forces(
        0.0, np.zeros(model.n), np.zeros(model.n), nb, np.empty(model.n), np.empty(8), np.empty(0)
    )
    doc["numba_compile_s"] = round(time.perf_counter() - t0, 2)
    doc["numba_compile_cpu_s"] = round(time.process_time() - c0, 2)
    log(f"numba compiled in {doc['numba_compile_s']} s")

    log("checks against jaxgear.testing (the NumPy oracle):")
    rng = np.random.default_rng(0)
    doc["checks"] = {
        name: check_case(name, r, mod, traj, a.states, check_steps, dt, rng)
        for name, (r, mod, traj) in cases().items()
    }
    doc["tolerances"] = {"field_rel_force": FIELD_TOL, "trajectory_rel_peak": TRAJ_TOL}
    bad = [k for k, v in doc["checks"].items() if not v["ok"]]
    if bad:
        if a.json:
            with open(a.json, "w") as fh:
                fh.write(json.dumps(doc, indent=1) + "\n")
        sys.exit(
            f"perf_numba.py: the numba model disagrees with jaxgear.testing's oracle for {bad} "
            f"(tolerances {FIELD_TOL:g} of the forces, {TRAJ_TOL:g} of the peak); not timing."
        )

    log(f"timing the UNSW paper case, {plan.n_steps} steps, {a.repeats} repeats")
    q0 = reference_equilibrium(model)
    nb_info, nb_acc = time_numba(model, q0, dt, plan.n_steps, a.repeats)
    log(f"  numba: {nb_info['cpu_us_per_step']} us CPU / step")
    jg_info, jg_acc, jplan, jdt = time_jaxgear(rig, duration, a.settle, a.repeats)
    log(f"  jaxgear: {jg_info['cpu_us_per_step']} us CPU / step (compile {jg_info['compile_s']} s)")
    nb_info2, _ = time_numba(model, q0, dt, plan.n_steps, a.repeats)  # again, after jaxgear
    log(f"  numba again: {nb_info2['cpu_us_per_step']} us CPU / step")
    both = {"cpu": [], "wall": []}
    for info in (nb_info, nb_info2):
        both["cpu"] += info["cpu_us_per_step_all"]
        both["wall"] += info["wall_us_per_step_all"]
    nb_cpu, nb_wall = statistics.median(both["cpu"]), statistics.median(both["wall"])
    # jaxgear's output against the numba trajectory through the same filter
    agree = None
    if jplan.n_steps == plan.n_steps and jdt == dt:
        n_pad = 0 if plan.n_sub == 1 else (plan.n_steps - plan.n_settle - plan.n_sub * plan.n_out)
        acc = nb_acc[plan.n_settle - n_pad - 1 : plan.n_steps - 1]
        if plan.n_sub > 1:
            acc = np.convolve(acc, fir_taps(plan.n_sub, n_pad // plan.n_sub), mode="valid")
            acc = acc[:: plan.n_sub]
        if acc.shape == jg_acc.shape:
            peak = float(np.abs(acc).max())
            agree = {
                "what": "jaxgear's decimated output vs the numba trajectory through the same "
                "FIR (each from its own static equilibrium)",
                "samples": int(acc.shape[0]),
                "max_rel_peak_error": float(np.abs(acc - jg_acc).max() / peak),
            }
    doc["timing"] = {
        "case": "unsw paper case (0.5 mm notch, one ball of out_a)",
        "dt": dt,
        "steps": plan.n_steps,
        "duration_s": duration,
        "settle_s": a.settle,
        "repeats": a.repeats,
        "numba": {
            "program": "@njit RK4, 4 field evaluations per step, sensor saved every step",
            "cpu_us_per_step": round(nb_cpu, 3),
            "wall_us_per_step": round(nb_wall, 3),
            "before_jaxgear": nb_info,
            "after_jaxgear": nb_info2,
        },
        "jaxgear": jg_info,
        "ratio_cpu": round(jg_info["cpu_us_per_step"] / nb_cpu, 3),
        "ratio_wall": round(jg_info["wall_us_per_step"] / nb_wall, 3),
        "jaxgear_vs_numba": agree,
    }
    log(f"ratio jaxgear / numba (CPU): {doc['timing']['ratio_cpu']}")
    doc["machine"]["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
    text = json.dumps(doc, indent=1)
    if a.json:
        with open(a.json, "w") as fh:
            fh.write(text + "\n")
    print(text, flush=True)


if __name__ == "__main__":
    main()
