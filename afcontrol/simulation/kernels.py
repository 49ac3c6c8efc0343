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
