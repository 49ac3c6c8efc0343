"""Numba kernels of the batch's plant and integrator: B rollouts advanced together.

Per-member arrays are C-ordered (B, n): row b is member b, contiguous, so the
single-run kernels (:mod:`afcontrol.simulation.kernels`,
:func:`afcontrol.plant.plant.total_torque_into`) run on each row unchanged.
Those kernels are recompiled from their own Python source with
``inline="always"`` (:func:`_inlined`): the same arithmetic, without a
function call and its array-argument marshalling per member (which cost more
than the arithmetic). The controllers' laws are not here: the compiled step
(:mod:`afcontrol.simulation.fused`) calls each controller's own law
(:mod:`afcontrol.controllers.laws`) on its member's workspace.
"""

from __future__ import annotations

import numba
import numpy as np

from afcontrol.plant import plant as pk
from afcontrol.simulation import kernels as sk


def _inlined(dispatcher):
    """The single-run kernel ``dispatcher`` compiled from its own source, to be inlined where it is called."""
    return numba.njit(inline="always")(dispatcher.py_func)


total_torque_into = _inlined(pk.total_torque_into)
saturate = pk.saturate
axpy_into = _inlined(sk.axpy_into)
rk4_combine = _inlined(sk.rk4_combine)
euler_update = _inlined(sk.euler_update)
state_bad = _inlined(sk.state_bad)

# ------------------------------------------------------------------------------------ plant and integrator
#
# PP (3, B, n) packs each member's plant constants: PP[0] torque limits (0 = none), PP[1] viscous and
# PP[2] Coulomb friction coefficients; SMOOTH (B,) the Coulomb smoothing. TD (U, n) is the disturbance
# of each distinct disturbance at the stage time; member b uses row didx[b].


@numba.njit(cache=True, inline="always")
def _plant_torque_row(b, TAU, TD, didx, V, PP, SMOOTH, out):  # pragma: no cover - compiled
    total_torque_into(TAU[b], TD[didx[b]], V[b], PP[0, b], PP[1, b], PP[2, b], SMOOTH[b], out)


@numba.njit(cache=True, no_cpython_wrapper=True, _nrt=False)
def plant_torque(TAU, TD, didx, V, PP, SMOOTH, OUT):  # pragma: no cover - compiled
    """OUT[b] = sat(τ) + τ_d − b q̇ − c s(q̇): the plant's total torque (``Plant.acceleration_into``)."""
    for b in range(TAU.shape[0]):
        _plant_torque_row(b, TAU, TD, didx, V, PP, SMOOTH, OUT[b])


@numba.njit(cache=True, no_cpython_wrapper=True, _nrt=False)
def hold_torque(TAU, TAUH, active, bad):  # pragma: no cover - compiled
    """TAUH = TAU (the zero-order hold); bad[b] = first non-finite joint of an active member, else -1.

    Returns how many active members have a non-finite torque.
    """
    count = 0
    for b in range(TAU.shape[0]):
        bad[b] = -1
        for i in range(TAU.shape[1]):
            x = TAU[b, i]
            TAUH[b, i] = x
            if bad[b] < 0 and active[b] and not np.isfinite(x):
                bad[b] = i
        if bad[b] >= 0:
            count += 1
    return count


@numba.njit(cache=True, no_cpython_wrapper=True, _nrt=False)
def rk4_stage(Q, V, A, W, cv, cq, QS, VS, TAU, TD, didx, PP, SMOOTH, TT):  # pragma: no cover - compiled
    """Next RK4 stage: VS = V + cv·A, QS = Q + cq·W (vector-space joints), and the plant torque TT at (QS, VS)."""
    for b in range(Q.shape[0]):
        axpy_into(V[b], cv, A[b], VS[b])
        axpy_into(Q[b], cq, W[b], QS[b])
        _plant_torque_row(b, TAU, TD, didx, VS, PP, SMOOTH, TT[b])


@numba.njit(cache=True, no_cpython_wrapper=True, _nrt=False)
def rk4_update(Q, V, V2, V3, V4, A1, A2, A3, A4, h, v_limit, q_limit, active, bad):  # pragma: no cover - compiled
    """The RK4 update of every member (``rk4_combine``), then ``state_bad`` of the active ones into bad.

    Returns how many active members are bad (bad[b] = i < n: velocity i; n + j: position j).
    """
    count = 0
    for b in range(Q.shape[0]):
        rk4_combine(Q[b], V[b], V2[b], V3[b], V4[b], A1[b], A2[b], A3[b], A4[b], h)
        bad[b] = state_bad(Q[b], V[b], v_limit, q_limit) if active[b] else -1
        if bad[b] >= 0:
            count += 1
    return count


@numba.njit(cache=True, no_cpython_wrapper=True, _nrt=False)
def euler_update_rows(Q, V, A, h, v_limit, q_limit, active, bad):  # pragma: no cover - compiled
    """Semi-implicit Euler on every member (``euler_update``), then ``state_bad`` as :func:`rk4_update`."""
    count = 0
    for b in range(Q.shape[0]):
        euler_update(Q[b], V[b], A[b], h)
        bad[b] = state_bad(Q[b], V[b], v_limit, q_limit) if active[b] else -1
        if bad[b] >= 0:
            count += 1
    return count


@numba.njit(cache=True, no_cpython_wrapper=True, _nrt=False)
def log_rows(row, Q, V, A, TAU, TD, didx, DIAG, LQ, LV, LA, LTAU, LTD, LDIAG):  # pragma: no cover
    """Log row ``row`` of every member: q, q̇, q̈, τ, τ_d and the diagnostics (logs are (B, K, ...))."""
    n = Q.shape[1]
    for b in range(Q.shape[0]):
        d = didx[b]
        for i in range(n):
            LQ[b, row, i] = Q[b, i]
            LV[b, row, i] = V[b, i]
            LA[b, row, i] = A[b, i]
            LTAU[b, row, i] = TAU[b, i]
            LTD[b, row, i] = TD[d, i]
        for k in range(DIAG.shape[1]):
            LDIAG[b, row, k] = DIAG[b, k]


@numba.njit(cache=True, no_cpython_wrapper=True, _nrt=False)
def applied_torque(TAU, TD, didx, PP, OUT):  # pragma: no cover - compiled
    """OUT[b] = sat(τ_b) + τ_d,b: the torque that enters f of eq. (6) (no friction), as ``np.clip`` + τ_d."""
    for b in range(TAU.shape[0]):
        d = didx[b]
        for i in range(TAU.shape[1]):
            OUT[b, i] = saturate(TAU[b, i], PP[0, b, i]) + TD[d, i]
