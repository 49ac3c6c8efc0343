"""Numba kernels of the batched simulator: B rollouts advanced together.

Per-member arrays are C-ordered (B, n): row b is member b, contiguous, so the
single-run kernels (:mod:`afcontrol.simulation.kernels`,
:mod:`afcontrol.controllers.kernels`, :func:`afcontrol.plant.plant.total_torque_into`,
:func:`afcontrol.fuzzy.kernels.normalized_into`) run on each row unchanged,
and the transpose ``X.T`` is the column-major (n, B) array that Pinocchio's
``rneaInParallel`` / ``abaInParallel`` read and write in place. Those kernels
are recompiled from their own Python source with ``inline="always"``
(:func:`_inlined`): the same arithmetic, without a function call and its
array-argument marshalling per member (which cost more than the arithmetic).
In the adaptive controller's kernel the two-line formulas of
``pd_acceleration`` and ``filtered_error`` are written out on the batch rows
(row views cost more than those formulas).

The fuzzy part of the adaptive controller (basis, estimate, adaptation, ‖θ‖)
runs member by member with the library's kernels (``outer_basis_into``,
``estimate_adapt_t_into``), the weights stored member-major and transposed,
θ[b, g, j, r], so that the pass over a member's weights streams contiguous
rows. (A members-innermost layout, θ[g, r, j, lane], vectorizes across
members but was 1.6x slower: its inner loops are as short as the lane count.)
Each member follows :func:`afcontrol.controllers.adaptive_fuzzy.afc_step`
step for step, with the same fuzzy kernels and the same weight layout as the
single-run controller, so given the same inputs it computes the same
numbers. A member's arithmetic is the same whatever its place in the batch
and whatever the other members.
"""

from __future__ import annotations

import numba
import numpy as np

from afcontrol.controllers import kernels as ck
from afcontrol.fuzzy import kernels as fk
from afcontrol.plant import plant as pk
from afcontrol.simulation import kernels as sk


def _inlined(dispatcher):
    """The single-run kernel ``dispatcher`` compiled from its own source, to be inlined where it is called."""
    return numba.njit(inline="always")(dispatcher.py_func)


computed_torque_step = _inlined(ck.computed_torque_step)
robust_step = _inlined(ck.robust_step)
normalized_into = _inlined(fk.normalized_into)
outer_basis_into = _inlined(fk.outer_basis_into)
total_torque_into = _inlined(pk.total_torque_into)
saturate = pk.saturate
axpy_into = _inlined(sk.axpy_into)
rk4_combine = _inlined(sk.rk4_combine)
euler_update = _inlined(sk.euler_update)
state_bad = _inlined(sk.state_bad)

# ------------------------------------------------------------------------------------ controllers


@numba.njit(cache=True)
def computed_torque_batch(Q, V, qd, vd, ad, ALPHA, BETA, active, DIAG, U):  # pragma: no cover - compiled
    """Computed torque for every active member: DIAG[b] = [e, ė, u], U[b] = u (eq. 8).

    A stopped member (active[b] False) is skipped: it keeps the state of the step where it stopped.
    """
    n = Q.shape[1]
    for b in range(Q.shape[0]):
        if not active[b]:
            continue
        computed_torque_step(Q[b], qd, V[b], vd, ad, ALPHA[b], BETA[b], DIAG[b])
        for i in range(n):
            U[b, i] = DIAG[b, 2 * n + i]


@numba.njit(cache=True)
def robust_batch(Q, V, qd, vd, ad, ALPHA, BETA, P21, P22, RHO, GAMMA, active, DIAG, U):  # pragma: no cover
    """The robust controller for every active member: DIAG[b] = [e, ė, δ, u_r, u], U[b] = u."""
    n = Q.shape[1]
    for b in range(Q.shape[0]):
        if not active[b]:
            continue
        robust_step(Q[b], qd, V[b], vd, ad, ALPHA[b], BETA[b], P21[b], P22[b], RHO[b], GAMMA[b], DIAG[b])
        for i in range(n):
            U[b, i] = DIAG[b, 4 * n + i]


@numba.njit(cache=True)
def afc_batch(Q, V, qd, vd, ad, ALPHA, BETA, P21, P22, KSL, MU, SCAL, FLAGS, VPREV, SETS, NLEV, share,
              L1, gi1, go1, L2, gi2, go2, TH1, TH2, X, MUS, scratch, active, DIAG, U):  # pragma: no cover
    """The adaptive fuzzy controller (``afc_step``) for every member; U[b] = u, DIAG[b] as ``afc_step``.

    The estimators' inputs come in four blocks k of n values per member:
    k = 0: q (F1), 1: F1's velocity input, 2: q (F2), 3: F2's acceleration
    input. ``SETS[k]`` (2, B·n, Lmax) holds their centres and reciprocal
    widths, ``NLEV[k]`` (B·n,) their level counts, ``X[k]`` (B·n,) the inputs
    and ``MUS[k]`` (B·n, Lmax) the normalized memberships (Lmax = max(L1, L2),
    the level axes of F1's and F2's rule bases): one
    ``normalized_into`` call per block for the whole batch (the library's
    kernel, row by row). Blocks computed once instead (each row of the
    memberships depends only on its input and its sets): ``share[0]``: F2's q
    sets are F1's (the controller's construction), block 2 is block 0;
    ``share[1]``: every member feeds q̇_d to F1 with the same sets, one row set
    for all; ``share[2]``: likewise for q̈_d and F2 (the reference is common).

    Then, member by member, the bases (the library's ``outer_basis_into``) and
    one pass over each member's weights (``estimate_adapt_t_into``): the
    weights are stored transposed, TH1[b, g, j, r] = θ1[g, r, j] of member b,
    so that pass streams contiguous rows.

    Shapes: Q, V (B, n); ALPHA, BETA, P21, P22 (B, n, n); KSL, MU, VPREV (B, n);
    SCAL (B, 3) = [η1 Δt, η2 Δt, Δt]; FLAGS (B, 5) = [switching, q̈ source,
    adapt, first step, q̇ source]; TH1, TH2 (B, G, m, R); scratch: one member's
    memberships (2n, L1), (2n, L2), bases (G1, R1), (G2, R2), ``outer_basis_into``'s
    work and the two estimates (n,), as the single-run controller's workspace; active (B,) bool;
    DIAG (B, 9n + 2); U (B, n). A stopped member (active[b] False) is skipped,
    so it keeps the state (θ, diagnostics, u) of the step where it stopped, as
    a single run does; members are independent, so a diverged member cannot
    affect the others (its memberships are still formed, and not used).
    """
    B, n = Q.shape
    # 1. per member: e, de, u_al, delta (eqs. 8, 31-32: pd_acceleration and filtered_error written on the
    #    rows: e = q - q_d, de = v - v_d, u_al = a_d - alpha de - beta e, delta = P21 e + P22 de), inputs
    for b in range(B):
        if not active[b]:
            continue
        for i in range(n):
            DIAG[b, i] = Q[b, i] - qd[i]
            DIAG[b, n + i] = V[b, i] - vd[i]
        for i in range(n):
            a = ad[i]
            for j in range(n):
                a -= ALPHA[b, i, j] * DIAG[b, n + j] + BETA[b, i, j] * DIAG[b, j]
            DIAG[b, 6 * n + i] = a
        for i in range(n):
            a = 0.0
            for j in range(n):
                a += P21[b, i, j] * DIAG[b, j] + P22[b, i, j] * DIAG[b, n + j]
            DIAG[b, 2 * n + i] = a
        for i in range(n):
            r = b * n + i
            X[0, r] = Q[b, i]
            X[1, r] = V[b, i] if FLAGS[b, 4] == 0 else vd[i]
            if FLAGS[b, 1] == 0:
                X[3, r] = ad[i]
            elif FLAGS[b, 3] == 1:
                X[3, r] = 0.0
            else:
                X[3, r] = (V[b, i] - VPREV[b, i]) / SCAL[b, 2]
            VPREV[b, i] = V[b, i]
        FLAGS[b, 3] = 0
    # 2. memberships, block by block
    normalized_into(X[0], SETS[0, 0], SETS[0, 1], NLEV[0], MUS[0])
    if not share[0]:
        normalized_into(X[0], SETS[2, 0], SETS[2, 1], NLEV[2], MUS[2])
    for k in (1, 3):
        if share[(k + 1) // 2]:
            ref = vd if k == 1 else ad
            normalized_into(ref, SETS[k, 0, :n], SETS[k, 1, :n], NLEV[k, :n], MUS[k, :n])
        else:
            normalized_into(X[k], SETS[k, 0], SETS[k, 1], NLEV[k], MUS[k])
    kq2 = 0 if share[0] else 2
    # 3. member by member: bases, estimates and adaptation (eqs. 17, 20, 37), then u (the end of afc_step)
    mu1, mu2, F1, F2, work, fh1, fh2 = scratch
    for b in range(B):
        if not active[b]:
            continue
        for i in range(n):
            r = b * n + i
            rv = i if share[1] else r
            ra = i if share[2] else r
            for l in range(L1):
                mu1[i, l] = MUS[0, r, l]
                mu1[n + i, l] = MUS[1, rv, l]
            for l in range(L2):
                mu2[i, l] = MUS[kq2, r, l]
                mu2[n + i, l] = MUS[3, ra, l]
        g1 = SCAL[b, 0] if FLAGS[b, 2] == 1 else 0.0
        g2 = SCAL[b, 1] if FLAGS[b, 2] == 1 else 0.0
        delta = DIAG[b, 2 * n:3 * n]
        outer_basis_into(mu1, gi1, work, F1)
        outer_basis_into(mu2, gi2, work, F2)
        DIAG[b, 9 * n] = fk.estimate_adapt_t_into(TH1[b], F1, go1, delta, g1, fh1)
        DIAG[b, 9 * n + 1] = fk.estimate_adapt_t_into(TH2[b], F2, go2, delta, g2, fh2)
        sw = FLAGS[b, 0]
        for i in range(n):
            DIAG[b, 3 * n + i] = fh1[i]
            DIAG[b, 4 * n + i] = fh2[i]
            f = fh1[i] + fh2[i]
            DIAG[b, 5 * n + i] = f
            DIAG[b, 6 * n + i] -= f
            d = DIAG[b, 2 * n + i]
            if sw == 0:
                s = 1.0 if d > 0.0 else (-1.0 if d < 0.0 else 0.0)
            elif sw == 1:
                s = d / MU[b, i]
                if s > 1.0:
                    s = 1.0
                elif s < -1.0:
                    s = -1.0
            else:
                s = np.tanh(d / MU[b, i])
            DIAG[b, 7 * n + i] = -KSL[b, i] * s
            DIAG[b, 8 * n + i] = DIAG[b, 6 * n + i] + DIAG[b, 7 * n + i]
            U[b, i] = DIAG[b, 8 * n + i]


# ------------------------------------------------------------------------------------ plant and integrator
#
# PP (3, B, n) packs each member's plant constants: PP[0] torque limits (0 = none), PP[1] viscous and
# PP[2] Coulomb friction coefficients; SMOOTH (B,) the Coulomb smoothing; SCALE (B,) 1 + p on the
# "scaled" ABA route, else 1. TD (U, n) is the disturbance of each distinct disturbance at the stage
# time; member b uses row didx[b].


@numba.njit(cache=True, inline="always")
def _plant_torque_row(b, TAU, TD, didx, V, PP, SMOOTH, SCALE, out):  # pragma: no cover - compiled
    total_torque_into(TAU[b], TD[didx[b]], V[b], PP[0, b], PP[1, b], PP[2, b], SMOOTH[b], out)
    s = SCALE[b]
    if s != 1.0:
        for i in range(out.shape[0]):
            out[i] = out[i] / s


@numba.njit(cache=True)
def plant_torque(TAU, TD, didx, V, PP, SMOOTH, SCALE, OUT):  # pragma: no cover - compiled
    """OUT[b] = (sat(τ) + τ_d − b q̇ − c s(q̇)) / SCALE[b]: the plant's total torque (``Plant.acceleration_into``)."""
    for b in range(TAU.shape[0]):
        _plant_torque_row(b, TAU, TD, didx, V, PP, SMOOTH, SCALE, OUT[b])


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def rk4_stage(Q, V, A, W, cv, cq, QS, VS, TAU, TD, didx, PP, SMOOTH, SCALE, TT):  # pragma: no cover - compiled
    """Next RK4 stage: VS = V + cv·A, QS = Q + cq·W (vector-space joints), and the plant torque TT at (QS, VS)."""
    for b in range(Q.shape[0]):
        axpy_into(V[b], cv, A[b], VS[b])
        axpy_into(Q[b], cq, W[b], QS[b])
        _plant_torque_row(b, TAU, TD, didx, VS, PP, SMOOTH, SCALE, TT[b])


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def euler_update_rows(Q, V, A, h, v_limit, q_limit, active, bad):  # pragma: no cover - compiled
    """Semi-implicit Euler on every member (``euler_update``), then ``state_bad`` as :func:`rk4_update`."""
    count = 0
    for b in range(Q.shape[0]):
        euler_update(Q[b], V[b], A[b], h)
        bad[b] = state_bad(Q[b], V[b], v_limit, q_limit) if active[b] else -1
        if bad[b] >= 0:
            count += 1
    return count


@numba.njit(cache=True)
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


@numba.njit(cache=True)
def applied_torque(TAU, TD, didx, PP, OUT):  # pragma: no cover - compiled
    """OUT[b] = sat(τ_b) + τ_d,b: the torque that enters f of eq. (6) (no friction), as ``np.clip`` + τ_d."""
    for b in range(TAU.shape[0]):
        d = didx[b]
        for i in range(TAU.shape[1]):
            OUT[b, i] = saturate(TAU[b, i], PP[0, b, i]) + TD[d, i]


@numba.njit(cache=True)
def applied_torque_rows(LTAU, LTD, PP, OUT):  # pragma: no cover - compiled
    """OUT[b, k] = sat(τ) + τ_d of logged row k of member b: the torque that enters f of eq. (6) (no friction).

    sat clips to ±PP[0, b] where that limit is > 0, as ``np.clip`` in the single simulator.
    """
    for b in range(LTAU.shape[0]):
        for k in range(LTAU.shape[1]):
            for i in range(LTAU.shape[2]):
                OUT[b, k, i] = saturate(LTAU[b, k, i], PP[0, b, i]) + LTD[b, k, i]
