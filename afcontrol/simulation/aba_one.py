"""ABA and RNEA for one member (numba): the lanes algorithms of :mod:`~afcontrol.simulation.aba` without lanes.

:func:`~afcontrol.simulation.aba.aba_lanes` stores every spatial quantity as
(..., B) so that its innermost loops run across members; for a single member
those loops have one iteration each, and their set-up costs more than their
arithmetic (the Panda's ABA: 12.3 µs a call for one member, against about
1.2 µs a member at 64). :func:`aba_one` and :func:`rnea_one` take the same
arguments (a :class:`~afcontrol.simulation.aba.TreeModel` of one member, its
lane axis of length 1) and evaluate the same algorithms, Featherstone's
Tables 7.1 and 5.1 as written in that module's docstring, at lane 0. So
:func:`~afcontrol.simulation.fused.advance` takes either pair through the same
function-value types: a single run is a batch of one on the same compiled
step, with these leaves (:func:`dynamics_functions`).

Speed: each joint's spatial algebra is done on tuples (3x3 matrices as
9-tuples, row-major; spatial vectors as 6-tuples) by helpers that take no
arrays, so numba keeps the values in registers and, passing no arrays to a
helper inside a loop, counts no references there. The Panda's ABA takes
about 1.8 µs, RNEA 1.1 µs (``pin.aba`` in C++: about 2.4 µs per column of
``abaInParallel`` on this machine).

The results agree with ``pin.aba`` / ``pin.rnea`` to rounding
(``tests/test_aba_one.py``).
"""

from __future__ import annotations

import numba
import numpy as np

from afcontrol.model.spatial import axis_rotation, force_in_parent, inertia_in_parent, mm, motion_in_child
from afcontrol.simulation.aba import aba_lanes, rnea_lanes

_FLAGS = {"cache": True, "nogil": True, "no_cpython_wrapper": True, "no_cfunc_wrapper": True, "_nrt": False}


@numba.njit(**_FLAGS)
def _block(X, i, r0, s0):  # pragma: no cover - compiled
    """X[i, r0:r0+3, s0:s0+3, 0] as a 9-tuple."""
    return (X[i, r0, s0, 0], X[i, r0, s0 + 1, 0], X[i, r0, s0 + 2, 0],
            X[i, r0 + 1, s0, 0], X[i, r0 + 1, s0 + 1, 0], X[i, r0 + 1, s0 + 2, 0],
            X[i, r0 + 2, s0, 0], X[i, r0 + 2, s0 + 1, 0], X[i, r0 + 2, s0 + 2, 0])


@numba.njit(inline="always", **_FLAGS)
def _velocities(Q, V, parent, kind, axis, idx, Rp, pp, Y0, R, p, v, c, pa):  # pragma: no cover - compiled
    """Pass 1 of both algorithms, member 0: placements (R, p), v, c = v × S q̇ and pa = v ×* I v."""
    nj = parent.shape[0] - 1
    for i in range(1, nj + 1):
        a0, a1, a2 = axis[i, 0], axis[i, 1], axis[i, 2]
        k = idx[i]
        Rpi = (Rp[i, 0, 0], Rp[i, 0, 1], Rp[i, 0, 2], Rp[i, 1, 0], Rp[i, 1, 1], Rp[i, 1, 2],
               Rp[i, 2, 0], Rp[i, 2, 1], Rp[i, 2, 2])
        p0, p1, p2 = pp[i, 0], pp[i, 1], pp[i, 2]
        if kind[i] == 0:  # R = Rp rot(a, q),  p = pp
            Ri = mm(Rpi, axis_rotation(a0, a1, a2, Q[0, k]))
        else:  # R = Rp,  p = pp + Rp a q
            Ri = Rpi
            q = Q[0, k]
            p0 += (Rpi[0] * a0 + Rpi[1] * a1 + Rpi[2] * a2) * q
            p1 += (Rpi[3] * a0 + Rpi[4] * a1 + Rpi[5] * a2) * q
            p2 += (Rpi[6] * a0 + Rpi[7] * a1 + Rpi[8] * a2) * q
        for r in range(9):
            R[i, r // 3, r % 3, 0] = Ri[r]
        p[i, 0, 0], p[i, 1, 0], p[i, 2, 0] = p0, p1, p2
        par = parent[i]
        if par > 0:
            w = motion_in_child(Ri, p0, p1, p2, (v[par, 0, 0], v[par, 1, 0], v[par, 2, 0], v[par, 3, 0],
                                                  v[par, 4, 0], v[par, 5, 0]))
        else:
            w = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        qd = V[0, k]
        s0, s1, s2 = a0 * qd, a1 * qd, a2 * qd
        if kind[i] == 0:  # v += (0, s);  c = v × (0, s) = (v_lin × s, ω × s)
            l0, l1, l2, w0, w1, w2 = w[0], w[1], w[2], w[3] + s0, w[4] + s1, w[5] + s2
            ci = (l1 * s2 - l2 * s1, l2 * s0 - l0 * s2, l0 * s1 - l1 * s0,
                  w1 * s2 - w2 * s1, w2 * s0 - w0 * s2, w0 * s1 - w1 * s0)
        else:  # v += (s, 0);  c = v × (s, 0) = (ω × s, 0)
            l0, l1, l2, w0, w1, w2 = w[0] + s0, w[1] + s1, w[2] + s2, w[3], w[4], w[5]
            ci = (w1 * s2 - w2 * s1, w2 * s0 - w0 * s2, w0 * s1 - w1 * s0, 0.0, 0.0, 0.0)
        vi = (l0, l1, l2, w0, w1, w2)
        h0 = h1 = h2 = h3 = h4 = h5 = 0.0  # h = I v
        for s in range(6):
            x = vi[s]
            h0 += Y0[i, 0, s, 0] * x
            h1 += Y0[i, 1, s, 0] * x
            h2 += Y0[i, 2, s, 0] * x
            h3 += Y0[i, 3, s, 0] * x
            h4 += Y0[i, 4, s, 0] * x
            h5 += Y0[i, 5, s, 0] * x
        # pa = v ×* h = (ω × f, ω × n + v_lin × f), h = (f, n)
        bias = (w1 * h2 - w2 * h1, w2 * h0 - w0 * h2, w0 * h1 - w1 * h0,
                w1 * h5 - w2 * h4 + l1 * h2 - l2 * h1, w2 * h3 - w0 * h5 + l2 * h0 - l0 * h2,
                w0 * h4 - w1 * h3 + l0 * h1 - l1 * h0)
        for r in range(6):
            v[i, r, 0] = vi[r]
            c[i, r, 0] = ci[r]
            pa[i, r, 0] = bias[r]


@numba.njit(**_FLAGS)
def _parent_acceleration(Ri, p0, p1, p2, a, gravity0, gravity1, gravity2, base):  # pragma: no cover - compiled
    """ⁱXₚ a_p, the parent's acceleration a (a 6-tuple) in the joint's frame ((Ri, p) = liMi); a_0 = −g if
    ``base``."""
    if base:
        a = (-gravity0, -gravity1, -gravity2, 0.0, 0.0, 0.0)
    return motion_in_child(Ri, p0, p1, p2, a)


@numba.njit(cache=True, nogil=True, _nrt=False)
def aba_one(Q, V, TAU, OUT, parent, kind, axis, idx, Rp, pp, Y0, armature, gravity, leaf,
            R, p, v, c, Y, pa, U, dinv, u, acc, m6, f6, S33):  # pragma: no cover - compiled
    """OUT[0] = ABA(Q[0], V[0], TAU[0]) = M⁻¹ (τ − h), rad/s² (one member; the arguments of ``aba_lanes``)."""
    nj = parent.shape[0] - 1
    _velocities(Q, V, parent, kind, axis, idx, Rp, pp, Y0, R, p, v, c, pa)
    for i in range(1, nj + 1):
        for r in range(6):
            for s in range(6):
                Y[i, r, s, 0] = Y0[i, r, s, 0]
    for i in range(nj, 0, -1):
        a0, a1, a2 = axis[i, 0], axis[i, 1], axis[i, 2]
        off = 3 if kind[i] == 0 else 0
        k = idx[i]
        for r in range(6):
            U[i, r, 0] = Y[i, r, off, 0] * a0 + Y[i, r, off + 1, 0] * a1 + Y[i, r, off + 2, 0] * a2
        di = 1.0 / (a0 * U[i, off, 0] + a1 * U[i, off + 1, 0] + a2 * U[i, off + 2, 0] + armature[k, 0])
        dinv[i, 0] = di
        ui = TAU[0, k] - (a0 * pa[i, off, 0] + a1 * pa[i, off + 1, 0] + a2 * pa[i, off + 2, 0])
        u[i, 0] = ui
        par = parent[i]
        if par == 0:
            continue
        for r in range(6):  # Ia = Y − U Uᵀ / D (into Y[i]);  pa_i += Ia c + U u / D
            ur = U[i, r, 0] * di
            acc_r = pa[i, r, 0]
            for s in range(6):
                y = Y[i, r, s, 0] - ur * U[i, s, 0]
                Y[i, r, s, 0] = y
                acc_r += y * c[i, s, 0]
            pa[i, r, 0] = acc_r + U[i, r, 0] * (ui * di)
        Ri = _block(R, i, 0, 0)
        p0, p1, p2 = p[i, 0, 0], p[i, 1, 0], p[i, 2, 0]
        g = force_in_parent(Ri, p0, p1, p2, (pa[i, 0, 0], pa[i, 1, 0], pa[i, 2, 0], pa[i, 3, 0], pa[i, 4, 0],
                                               pa[i, 5, 0]))
        for r in range(6):
            pa[par, r, 0] += g[r]
        P, UR, LR = inertia_in_parent(Ri, p0, p1, p2, _block(Y, i, 0, 0), _block(Y, i, 0, 3), _block(Y, i, 3, 3))
        for e in range(9):
            a, b = e // 3, e % 3
            Y[par, a, b, 0] += P[e]
            Y[par, a, 3 + b, 0] += UR[e]
            Y[par, 3 + b, a, 0] += UR[e]
            Y[par, 3 + a, 3 + b, 0] += LR[e]
    for i in range(1, nj + 1):
        a0, a1, a2 = axis[i, 0], axis[i, 1], axis[i, 2]
        off = 3 if kind[i] == 0 else 0
        k = idx[i]
        par = parent[i]
        m = _parent_acceleration(_block(R, i, 0, 0), p[i, 0, 0], p[i, 1, 0], p[i, 2, 0],
                                 (acc[par, 0, 0], acc[par, 1, 0], acc[par, 2, 0], acc[par, 3, 0], acc[par, 4, 0],
                                  acc[par, 5, 0]), gravity[0], gravity[1], gravity[2], par == 0)
        ua = 0.0
        for r in range(6):
            x = m[r] + c[i, r, 0]
            acc[i, r, 0] = x
            ua += U[i, r, 0] * x
        qdd = dinv[i, 0] * (u[i, 0] - ua)
        OUT[0, k] = qdd
        acc[i, off, 0] += a0 * qdd
        acc[i, off + 1, 0] += a1 * qdd
        acc[i, off + 2, 0] += a2 * qdd


@numba.njit(cache=True, nogil=True, _nrt=False)
def rnea_one(Q, V, QDD, OUT, parent, kind, axis, idx, Rp, pp, Y0, armature, gravity, leaf,
             R, p, v, c, Y, pa, U, dinv, u, acc, m6, f6, S33):  # pragma: no cover - compiled
    """OUT[0] = RNEA(Q[0], V[0], QDD[0]) = M q̈ + h, N·m (one member; the arguments of ``rnea_lanes``)."""
    nj = parent.shape[0] - 1
    _velocities(Q, V, parent, kind, axis, idx, Rp, pp, Y0, R, p, v, c, pa)
    for i in range(1, nj + 1):
        a0, a1, a2 = axis[i, 0], axis[i, 1], axis[i, 2]
        off = 3 if kind[i] == 0 else 0
        qdd = QDD[0, idx[i]]
        par = parent[i]
        m = _parent_acceleration(_block(R, i, 0, 0), p[i, 0, 0], p[i, 1, 0], p[i, 2, 0],
                                 (acc[par, 0, 0], acc[par, 1, 0], acc[par, 2, 0], acc[par, 3, 0], acc[par, 4, 0],
                                  acc[par, 5, 0]), gravity[0], gravity[1], gravity[2], par == 0)
        for r in range(6):
            acc[i, r, 0] = m[r] + c[i, r, 0]
        acc[i, off, 0] += a0 * qdd
        acc[i, off + 1, 0] += a1 * qdd
        acc[i, off + 2, 0] += a2 * qdd
        for r in range(6):  # f = I a + v ×* I v  (pa holds the second term)
            x = 0.0
            for s in range(6):
                x += Y0[i, r, s, 0] * acc[i, s, 0]
            pa[i, r, 0] += x
    for i in range(nj, 0, -1):
        a0, a1, a2 = axis[i, 0], axis[i, 1], axis[i, 2]
        off = 3 if kind[i] == 0 else 0
        k = idx[i]
        OUT[0, k] = a0 * pa[i, off, 0] + a1 * pa[i, off + 1, 0] + a2 * pa[i, off + 2, 0] + armature[k, 0] * QDD[0, k]
        par = parent[i]
        if par > 0:
            Ri = _block(R, i, 0, 0)
            g = force_in_parent(Ri, p[i, 0, 0], p[i, 1, 0], p[i, 2, 0],
                                 (pa[i, 0, 0], pa[i, 1, 0], pa[i, 2, 0], pa[i, 3, 0], pa[i, 4, 0], pa[i, 5, 0]))
            for r in range(6):
                pa[par, r, 0] += g[r]


@numba.njit(cache=True, nogil=True, _nrt=False)
def aba_rows(Q, V, TAU, OUT, parent, kind, axis, idx, Rp, pp, Y0, armature, gravity, leaf,
             R, p, v, c, Y, pa, U, dinv, u, acc, m6, f6, S33):  # pragma: no cover - compiled
    """OUT[k] = ABA(Q[k], V[k], TAU[k]) for every row k of (K, n) arrays: one member's tree at K states."""
    for k in range(Q.shape[0]):
        aba_one(Q[k:k + 1], V[k:k + 1], TAU[k:k + 1], OUT[k:k + 1], parent, kind, axis, idx, Rp, pp, Y0, armature,
                gravity, leaf, R, p, v, c, Y, pa, U, dinv, u, acc, m6, f6, S33)


def aba_at_rows(tree, Q, V, TAU, threads: int = 2):
    """ABA of the one-member :class:`~afcontrol.simulation.aba.TreeModel` ``tree`` at the K rows of Q, V, TAU
    (K, n), split over ``threads`` threads (the kernel releases the GIL); returns q̈ (K, n), rad/s²."""
    from concurrent.futures import ThreadPoolExecutor

    Q, V, TAU = (np.ascontiguousarray(x, dtype=float) for x in (Q, V, TAU))
    out = np.zeros_like(Q)
    K = Q.shape[0]
    size = max(1, -(-K // threads))
    parts = [(k0, min(K, k0 + size)) for k0 in range(0, K, size)]
    trees = [tree] + [tree.select(0, 1) for _ in parts[1:]]  # each thread its own scratch

    def run(job):
        (k0, k1), t = job
        aba_rows(Q[k0:k1], V[k0:k1], TAU[k0:k1], out[k0:k1], *t.arrays)

    if len(parts) > 1:
        with ThreadPoolExecutor(len(parts)) as pool:
            list(pool.map(run, zip(parts, trees)))
    elif parts:
        run((parts[0], trees[0]))
    return out


def dynamics_functions(single: bool) -> tuple:
    """(ABA, RNEA) of the compiled step: :func:`aba_one`, :func:`rnea_one` for a single run, the lanes ones of
    :mod:`~afcontrol.simulation.aba` for a batch (whatever its tiles: a batch's numbers do not depend on them)."""
    return (aba_one, rnea_one) if single else (aba_lanes, rnea_lanes)
