"""Spatial algebra on tuples for numba kernels: 3x3 matrices as 9-tuples (row-major), spatial vectors as 6-tuples.

Conventions are Pinocchio's: a motion is (v, ω), a force (f, n), a joint's placement in its parent (R, p) =
liMi, and ⁱXₚ the motion transform from the parent's frame to the joint's. The helpers take and return
tuples only, no arrays: numba keeps the values in registers and counts no references for them. Used by the
one-member ABA and RNEA (:mod:`afcontrol.simulation.aba_one`), the lanes ABA (:mod:`afcontrol.simulation.aba`)
and the Slotine–Li regressor (:mod:`afcontrol.controllers.slotine_kernels`).
"""

from __future__ import annotations

import numba
import numpy as np

_FLAGS = {"cache": True, "nogil": True, "no_cpython_wrapper": True, "no_cfunc_wrapper": True}


@numba.njit(**_FLAGS)
def mm(a, b):  # pragma: no cover - compiled
    """a b (3x3)."""
    return (a[0] * b[0] + a[1] * b[3] + a[2] * b[6], a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
            a[0] * b[2] + a[1] * b[5] + a[2] * b[8],
            a[3] * b[0] + a[4] * b[3] + a[5] * b[6], a[3] * b[1] + a[4] * b[4] + a[5] * b[7],
            a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
            a[6] * b[0] + a[7] * b[3] + a[8] * b[6], a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
            a[6] * b[2] + a[7] * b[5] + a[8] * b[8])


@numba.njit(**_FLAGS)
def mmt(a, b):  # pragma: no cover - compiled
    """a bᵀ (3x3)."""
    return (a[0] * b[0] + a[1] * b[1] + a[2] * b[2], a[0] * b[3] + a[1] * b[4] + a[2] * b[5],
            a[0] * b[6] + a[1] * b[7] + a[2] * b[8],
            a[3] * b[0] + a[4] * b[1] + a[5] * b[2], a[3] * b[3] + a[4] * b[4] + a[5] * b[5],
            a[3] * b[6] + a[4] * b[7] + a[5] * b[8],
            a[6] * b[0] + a[7] * b[1] + a[8] * b[2], a[6] * b[3] + a[7] * b[4] + a[8] * b[5],
            a[6] * b[6] + a[7] * b[7] + a[8] * b[8])


@numba.njit(**_FLAGS)
def times_hat(a, p0, p1, p2):  # pragma: no cover - compiled
    """a p̂, p̂ = [[0, −p2, p1], [p2, 0, −p0], [−p1, p0, 0]]."""
    return (a[1] * p2 - a[2] * p1, a[2] * p0 - a[0] * p2, a[0] * p1 - a[1] * p0,
            a[4] * p2 - a[5] * p1, a[5] * p0 - a[3] * p2, a[3] * p1 - a[4] * p0,
            a[7] * p2 - a[8] * p1, a[8] * p0 - a[6] * p2, a[6] * p1 - a[7] * p0)


@numba.njit(**_FLAGS)
def hat_times(p0, p1, p2, a):  # pragma: no cover - compiled
    """p̂ a."""
    return (p1 * a[6] - p2 * a[3], p1 * a[7] - p2 * a[4], p1 * a[8] - p2 * a[5],
            p2 * a[0] - p0 * a[6], p2 * a[1] - p0 * a[7], p2 * a[2] - p0 * a[8],
            p0 * a[3] - p1 * a[0], p0 * a[4] - p1 * a[1], p0 * a[5] - p1 * a[2])


@numba.njit(**_FLAGS)
def axis_rotation(a0, a1, a2, q):  # pragma: no cover - compiled
    """cos q I + sin q [a]x + (1 − cos q) a aᵀ: the rotation by q about the unit axis a."""
    cq, sq = np.cos(q), np.sin(q)
    t = 1.0 - cq
    return (cq + t * a0 * a0, t * a0 * a1 - sq * a2, t * a0 * a2 + sq * a1,
            t * a0 * a1 + sq * a2, cq + t * a1 * a1, t * a1 * a2 - sq * a0,
            t * a0 * a2 - sq * a1, t * a1 * a2 + sq * a0, cq + t * a2 * a2)


@numba.njit(**_FLAGS)
def motion_in_child(R, p0, p1, p2, m):  # pragma: no cover - compiled
    """ⁱXₚ m: the motion m = (v, ω) of the parent's frame in the joint's, (R, p) = liMi: (Rᵀ (v − p × ω), Rᵀ ω)."""
    x0 = m[0] - (p1 * m[5] - p2 * m[4])
    x1 = m[1] - (p2 * m[3] - p0 * m[5])
    x2 = m[2] - (p0 * m[4] - p1 * m[3])
    return (R[0] * x0 + R[3] * x1 + R[6] * x2, R[1] * x0 + R[4] * x1 + R[7] * x2,
            R[2] * x0 + R[5] * x1 + R[8] * x2,
            R[0] * m[3] + R[3] * m[4] + R[6] * m[5], R[1] * m[3] + R[4] * m[4] + R[7] * m[5],
            R[2] * m[3] + R[5] * m[4] + R[8] * m[5])


@numba.njit(**_FLAGS)
def force_in_parent(R, p0, p1, p2, f):  # pragma: no cover - compiled
    """ⁱXₚᵀ f: the force f = (f, n) of the joint's frame in the parent's: (R f, R n + p × R f)."""
    g0 = R[0] * f[0] + R[1] * f[1] + R[2] * f[2]
    g1 = R[3] * f[0] + R[4] * f[1] + R[5] * f[2]
    g2 = R[6] * f[0] + R[7] * f[1] + R[8] * f[2]
    return (g0, g1, g2,
            R[0] * f[3] + R[1] * f[4] + R[2] * f[5] + p1 * g2 - p2 * g1,
            R[3] * f[3] + R[4] * f[4] + R[5] * f[5] + p2 * g0 - p0 * g2,
            R[6] * f[3] + R[7] * f[4] + R[8] * f[5] + p0 * g1 - p1 * g0)


@numba.njit(**_FLAGS)
def inertia_in_parent(R, p0, p1, p2, P, Q, W):  # pragma: no cover - compiled
    """Xᵀ [[P, Q], [Qᵀ, W]] X for X = ⁱXₚ = [[Rᵀ, −Rᵀ p̂], [0, Rᵀ]], as its blocks (upper left, upper right,
    lower right); with P' = R P Rᵀ, Q' = R Q Rᵀ, W' = R W Rᵀ (the block formula of ``aba._transform_inertia``):
    [[P', Q' − P' p̂], [(Q' − P' p̂)ᵀ, W' + p̂ Q' − Q'ᵀ p̂ − p̂ P' p̂]]."""
    Pr = mmt(mm(R, P), R)
    Qr = mmt(mm(R, Q), R)
    Wr = mmt(mm(R, W), R)
    Pp = times_hat(Pr, p0, p1, p2)
    pQ = hat_times(p0, p1, p2, Qr)
    Qtp = times_hat((Qr[0], Qr[3], Qr[6], Qr[1], Qr[4], Qr[7], Qr[2], Qr[5], Qr[8]), p0, p1, p2)
    pPp = hat_times(p0, p1, p2, Pp)
    upper = (Qr[0] - Pp[0], Qr[1] - Pp[1], Qr[2] - Pp[2], Qr[3] - Pp[3], Qr[4] - Pp[4], Qr[5] - Pp[5],
             Qr[6] - Pp[6], Qr[7] - Pp[7], Qr[8] - Pp[8])
    lower = (Wr[0] + pQ[0] - Qtp[0] - pPp[0], Wr[1] + pQ[1] - Qtp[1] - pPp[1], Wr[2] + pQ[2] - Qtp[2] - pPp[2],
             Wr[3] + pQ[3] - Qtp[3] - pPp[3], Wr[4] + pQ[4] - Qtp[4] - pPp[4], Wr[5] + pQ[5] - Qtp[5] - pPp[5],
             Wr[6] + pQ[6] - Qtp[6] - pPp[6], Wr[7] + pQ[7] - Qtp[7] - pPp[7], Wr[8] + pQ[8] - Qtp[8] - pPp[8])
    return Pr, upper, lower
