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
is laid out member-innermost ("structure of arrays"): the weights of a chunk of
up to :data:`MAX_LANES` members are stored as θ[g, r, j, lane], so the inner
loops run across members and vectorize. Each member follows the algebra of
:func:`afcontrol.controllers.adaptive_fuzzy.afc_step` step for step; the
single-run kernel reassociates its θᵀF sums (fast-math), so the two agree to
rounding, not bit for bit. These kernels do not reassociate: a member's
arithmetic is the same whatever its lane and whatever the other members.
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
total_torque_into = _inlined(pk.total_torque_into)
axpy_into = _inlined(sk.axpy_into)
rk4_combine = _inlined(sk.rk4_combine)
euler_update = _inlined(sk.euler_update)
state_bad = _inlined(sk.state_bad)

#: Most members per chunk of the fuzzy kernels (the innermost, vectorized axis).
MAX_LANES = 64


def lanes_for(B: int) -> int:
    """Lanes per chunk for a batch of B: B rounded up to a multiple of 8, at most :data:`MAX_LANES`."""
    return min(MAX_LANES, -(-B // 8) * 8)


# ------------------------------------------------------------------------------------ controllers


@numba.njit(cache=True)
def computed_torque_batch(Q, V, qd, vd, ad, ALPHA, BETA, DIAG, U):  # pragma: no cover - compiled
    """Computed torque for every member: DIAG[b] = [e, ė, u], U[b] = u (eq. 8)."""
    n = Q.shape[1]
    for b in range(Q.shape[0]):
        computed_torque_step(Q[b], qd, V[b], vd, ad, ALPHA[b], BETA[b], DIAG[b])
        for i in range(n):
            U[b, i] = DIAG[b, 2 * n + i]


@numba.njit(cache=True)
def robust_batch(Q, V, qd, vd, ad, ALPHA, BETA, P21, P22, RHO, GAMMA, DIAG, U):  # pragma: no cover
    """The robust controller for every member: DIAG[b] = [e, ė, δ, u_r, u], U[b] = u."""
    n = Q.shape[1]
    for b in range(Q.shape[0]):
        robust_step(Q[b], qd, V[b], vd, ad, ALPHA[b], BETA[b], P21[b], P22[b], RHO[b], GAMMA[b], DIAG[b])
        for i in range(n):
            U[b, i] = DIAG[b, 4 * n + i]


@numba.njit(cache=True)
def _kron_lanes(MT, gi, F):  # pragma: no cover - compiled
    """F[g, :, lane] = ⊗_t MT[gi[g, t], :, lane] over the group's inputs but the LAST one (np.kron order).

    These are the partial products of ``basis_into``'s in-place expansion; the
    last factor is applied on the fly by :func:`_estimate_adapt_lanes`, so the
    full basis (Lmax times larger) is never stored. F is (G, Lmax^(k-1), lanes).
    """
    lmax = MT.shape[1]
    nl = MT.shape[2]
    for g in range(gi.shape[0]):
        Fg = F[g]
        for c in range(nl):
            Fg[0, c] = 1.0
        size = 1
        for t in range(gi.shape[1] - 1):
            M = MT[gi[g, t]]
            for idx in range(size - 1, -1, -1):
                base = idx * lmax
                src = Fg[idx]
                for l in range(lmax - 1, -1, -1):
                    dst = Fg[base + l]
                    ml = M[l]
                    for c in range(nl):
                        dst[c] = src[c] * ml[c]
            size *= lmax


@numba.njit(cache=True)
def _estimate_adapt_lanes(TH, FP, MT, gi, go, gain, delta, acc, gd, fr, fn, fh, N2):  # pragma: no cover
    """One pass over θ of a chunk, per lane: f̂ = θᵀF with θ(t_k) (eq. 20), then θ += (η Δt δ) F (eq. 37).

    F[g, r] = FP[g, r // Lmax] · MT[last input of g, r % Lmax]: the last step
    of ``basis_into``'s expansion, done here (same product, same rounding).
    The per-lane algebra is that of :func:`afcontrol.fuzzy.kernels.estimate_adapt_into`
    (which may reassociate its sums: the two agree to rounding); gain = 0
    leaves θ unchanged. The lane loop is innermost, so it vectorizes across
    members without reassociating anything: a member's arithmetic does not
    depend on its lane or on the other members.

    N2 (lanes,) holds ‖θ‖² and is advanced by the exact identity, per group g
    with update ΔΘ_g = F_g d_gᵀ (d_g = η Δt δ of the group's outputs):

        ‖Θ_g + ΔΘ_g‖² = ‖Θ_g‖² + 2 d_gᵀ (Θ_gᵀ F_g) + ‖F_g‖² ‖d_g‖²,   ‖F_g‖² = Π_t ‖μ̄_t‖²

    (Θ_gᵀ F_g is the estimate just accumulated, F_g the Kronecker product of
    the normalized memberships μ̄_t), instead of summing θ² over every rule.
    """
    n_groups, m = TH.shape[0], TH.shape[2]
    nl = TH.shape[3]
    lmax = MT.shape[1]
    last = gi.shape[1] - 1
    for i in range(fh.shape[0]):
        for c in range(nl):
            fh[i, c] = 0.0
    for g in range(n_groups):
        for j in range(m):
            D = delta[go[g, j]]
            G = gd[j]
            A = acc[j]
            for c in range(nl):
                G[c] = gain[c] * D[c]
                A[c] = 0.0
        M = MT[gi[g, last]]
        Fg = FP[g]
        for rp in range(TH.shape[1] // lmax):
            P = Fg[rp]
            for l in range(lmax):
                ml = M[l]
                for c in range(nl):
                    fr[c] = P[c] * ml[c]
                r = rp * lmax + l
                for j in range(m):
                    T = TH[g, r, j]
                    A = acc[j]
                    G = gd[j]
                    for c in range(nl):
                        th = T[c]
                        f = fr[c]
                        A[c] += th * f
                        T[c] = th + G[c] * f
        for j in range(m):
            H = fh[go[g, j]]
            A = acc[j]
            for c in range(nl):
                H[c] += A[c]
        # ‖θ‖² after the update
        for c in range(nl):
            fn[c] = 1.0
        for t in range(gi.shape[1]):
            Mt = MT[gi[g, t]]
            for c in range(nl):
                fr[c] = 0.0
            for l in range(lmax):
                ml = Mt[l]
                for c in range(nl):
                    fr[c] += ml[c] * ml[c]
            for c in range(nl):
                fn[c] *= fr[c]
        for j in range(m):
            A = acc[j]
            G = gd[j]
            for c in range(nl):
                N2[c] += 2.0 * G[c] * A[c] + fn[c] * (G[c] * G[c])


@numba.njit(cache=True)
def afc_batch(Q, V, qd, vd, ad, ALPHA, BETA, P21, P22, KSL, MU, SCAL, FLAGS, VPREV, SETS, NLEV, share,
              L1, gi1, go1, L2, gi2, go2, TH1, TH2, N2, X, MUS, DIAG, U):  # pragma: no cover - compiled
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

    Shapes: Q, V (B, n); ALPHA, BETA, P21, P22 (B, n, n); KSL, MU, VPREV (B, n);
    SCAL (B, 3) = [η1 Δt, η2 Δt, Δt]; FLAGS (B, 5) = [switching, q̈ source,
    adapt, first step, q̇ source]; TH1, TH2 (chunks, G, R, m, lanes);
    N2 (chunks, 2, lanes): ‖θ1‖², ‖θ2‖² (see :func:`_estimate_adapt_lanes`);
    DIAG (B, 9n + 2); U (B, n). Every member is computed (lanes are
    independent, so a diverged member cannot affect the others).
    """
    B, n = Q.shape
    n_in = 2 * n
    nl = TH1.shape[4]
    # 1. per member: e, de, u_al, delta (eqs. 8, 31-32: pd_acceleration and filtered_error written on the
    #    rows: e = q - q_d, de = v - v_d, u_al = a_d - alpha de - beta e, delta = P21 e + P22 de), inputs
    for b in range(B):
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
    # 3. chunks of lanes: bases, estimates, adaptation
    MT1 = np.zeros((n_in, L1, nl))
    MT2 = np.zeros((n_in, L2, nl))
    F1 = np.zeros((TH1.shape[1], TH1.shape[2] // L1, nl))
    F2 = np.zeros((TH2.shape[1], TH2.shape[2] // L2, nl))
    fr = np.zeros(nl)
    acc = np.zeros((max(TH1.shape[3], TH2.shape[3]), nl))
    gd = np.zeros((max(TH1.shape[3], TH2.shape[3]), nl))
    fh1 = np.zeros((n, nl))
    fh2 = np.zeros((n, nl))
    fn = np.zeros(nl)
    dl = np.zeros((n, nl))
    g1 = np.zeros(nl)
    g2 = np.zeros(nl)
    for ch in range(TH1.shape[0]):
        b0 = ch * nl
        for c in range(nl):
            b = b0 + c
            if b >= B:  # padding lane: no input, no adaptation
                for j in range(n_in):
                    for l in range(L1):
                        MT1[j, l, c] = 0.0
                    for l in range(L2):
                        MT2[j, l, c] = 0.0
                for i in range(n):
                    dl[i, c] = 0.0
                g1[c] = 0.0
                g2[c] = 0.0
                continue
            for i in range(n):
                r = b * n + i
                rv = i if share[1] else r
                ra = i if share[2] else r
                for l in range(L1):
                    MT1[i, l, c] = MUS[0, r, l]
                    MT1[n + i, l, c] = MUS[1, rv, l]
                for l in range(L2):
                    MT2[i, l, c] = MUS[kq2, r, l]
                    MT2[n + i, l, c] = MUS[3, ra, l]
                dl[i, c] = DIAG[b, 2 * n + i]
            g1[c] = SCAL[b, 0] if FLAGS[b, 2] == 1 else 0.0
            g2[c] = SCAL[b, 1] if FLAGS[b, 2] == 1 else 0.0
        _kron_lanes(MT1, gi1, F1)
        _kron_lanes(MT2, gi2, F2)
        _estimate_adapt_lanes(TH1[ch], F1, MT1, gi1, go1, g1, dl, acc, gd, fr, fn, fh1, N2[ch, 0])
        _estimate_adapt_lanes(TH2[ch], F2, MT2, gi2, go2, g2, dl, acc, gd, fr, fn, fh2, N2[ch, 1])
        # 4. f-hat, u_al, switching term, u (the end of afc_step)
        for c in range(nl):
            b = b0 + c
            if b >= B:
                continue
            sw = FLAGS[b, 0]
            for i in range(n):
                DIAG[b, 3 * n + i] = fh1[i, c]
                DIAG[b, 4 * n + i] = fh2[i, c]
            for i in range(n):
                f = DIAG[b, 3 * n + i] + DIAG[b, 4 * n + i]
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
            DIAG[b, 9 * n] = np.sqrt(max(N2[ch, 0, c], 0.0))
            DIAG[b, 9 * n + 1] = np.sqrt(max(N2[ch, 1, c], 0.0))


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
            t = TAU[b, i]
            lim = PP[0, b, i]
            if lim > 0.0:
                if t > lim:
                    t = lim
                elif t < -lim:
                    t = -lim
            OUT[b, i] = t + TD[d, i]


@numba.njit(cache=True)
def applied_torque_rows(LTAU, LTD, PP, OUT):  # pragma: no cover - compiled
    """OUT[b, k] = sat(τ) + τ_d of logged row k of member b: the torque that enters f of eq. (6) (no friction).

    sat clips to ±PP[0, b] where that limit is > 0, as ``np.clip`` in the single simulator.
    """
    for b in range(LTAU.shape[0]):
        for k in range(LTAU.shape[1]):
            for i in range(LTAU.shape[2]):
                t = LTAU[b, k, i]
                lim = PP[0, b, i]
                if lim > 0.0:
                    if t > lim:
                        t = lim
                    elif t < -lim:
                        t = -lim
                OUT[b, k, i] = t + LTD[b, k, i]
