"""Fused per-step arithmetic of the simulator (numba)."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def axpy_into(x, c, y, out):
    """out = x + c·y."""
    for i in range(x.shape[0]):
        out[i] = x[i] + c * y[i]


@numba.njit(cache=True)
def rk4_combine(q, v, v2, v3, v4, a1, a2, a3, a4, h):
    """Vector-space RK4 update in place: q += h/6 (v + 2v2 + 2v3 + v4), v += h/6 (a1 + 2a2 + 2a3 + a4)."""
    c = h / 6.0
    for i in range(q.shape[0]):
        q[i] += c * (v[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i])
        v[i] += c * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])


@numba.njit(cache=True)
def rk4_increment(v, v2, v3, v4, a1, a2, a3, a4, h, dq):
    """Manifold RK4: dq = h/6 (v + 2v2 + 2v3 + v4) (to integrate), v += h/6 (a1 + 2a2 + 2a3 + a4)."""
    c = h / 6.0
    for i in range(v.shape[0]):
        dq[i] = c * (v[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i])
        v[i] += c * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])


@numba.njit(cache=True)
def euler_update(q, v, a, h):
    """Semi-implicit Euler in place: v += h a, q += h v."""
    for i in range(q.shape[0]):
        v[i] += h * a[i]
        q[i] += h * v[i]


@numba.njit(cache=True)
def first_bad(x, limit):
    """Index of the first entry that is non-finite or beyond ±limit, or -1."""
    for i in range(x.shape[0]):
        xi = x[i]
        if not (abs(xi) <= limit):
            return i
    return -1


@numba.njit(cache=True)
def copy_checked(src, dst):
    """dst[:] = src; returns the index of the first non-finite entry, or -1."""
    bad = -1
    for i in range(src.shape[0]):
        x = src[i]
        dst[i] = x
        if bad < 0 and not np.isfinite(x):
            bad = i
    return bad


@numba.njit(cache=True)
def state_bad(q, v, v_limit, q_limit):
    """-1 if the state is fine; i if velocity i is non-finite or beyond ±v_limit; nv + j for position entry j."""
    for i in range(v.shape[0]):
        if not (abs(v[i]) <= v_limit):
            return i
    for j in range(q.shape[0]):
        if not (abs(q[j]) <= q_limit):
            return v.shape[0] + j
    return -1


@numba.njit(cache=True)
def log_row(log, row, q, v, a, qd, vd, ad, tau, tau_d):
    """log[row] = [q, v, a, q_d, v_d, a_d, tau, tau_d, (f left as is)], each (n,)."""
    n = v.shape[0]
    for i in range(n):
        log[row, i] = q[i]
        log[row, n + i] = v[i]
        log[row, 2 * n + i] = a[i]
        log[row, 3 * n + i] = qd[i]
        log[row, 4 * n + i] = vd[i]
        log[row, 5 * n + i] = ad[i]
        log[row, 6 * n + i] = tau[i]
        log[row, 7 * n + i] = tau_d[i]


@numba.njit(cache=True)
def euler_update_checked(q, v, a, h, v_limit, q_limit):
    """Semi-implicit Euler in place (v += h a, q += h v), then :func:`state_bad`."""
    for i in range(q.shape[0]):
        v[i] += h * a[i]
        q[i] += h * v[i]
    return state_bad(q, v, v_limit, q_limit)
