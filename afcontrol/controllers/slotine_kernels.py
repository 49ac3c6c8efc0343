"""The Slotine–Li law compiled (numba): one function, :func:`slotine_li_step`, for the single run and the batch.

The regressor Y(q, q̇, q̇_r, q̈_r) (n, P) is built by the Newton–Euler structure
(Featherstone's spatial algebra in Pinocchio's conventions: motion = [v; ω],
force = [f; n], each joint's quantities in its own frame), then the law is
:func:`~afcontrol.controllers.slotine_li.law_into`. With ᵏXᵢ the motion
transform from joint i's frame to link k's and S_i joint i's axis:

    Φ_{k,i} = ᵏXᵢ S_i  (i an ancestor of k, or k),     Y[i, link k] = Φ_{k,i}ᵀ Ā_k (1 × 10)
    Ā_k = A(0, a_k⁰) + ¼ [A(v_k⁺, a_k⁺) − A(v_k⁻, a_k⁻)]

where A(v, a) (6 × 10) is the body regressor (I a + v ×* I v = A(v, a) π for
the link's 10 parameters π, Pinocchio's ``bodyRegressor``), a_k⁰ the
acceleration of link k for q̇ = 0, q̈ = q̈_r with gravity (a_0 = −g), and
(v_k^±, a_k^±) the velocity and acceleration for q̇ = q̇ ± q̇_r, q̈ = 0 without
gravity: the polarization of the Coriolis term of
:mod:`afcontrol.controllers.slotine_li`. It equals Pinocchio's
``computeJointTorqueRegressor`` combination to rounding (tests/test_slotine_li.py).

The drive (:mod:`afcontrol.controllers.kernels`) is u = 0, c = 0,
w = τ − g0(q): τ = Y θ̂ − K_D s comes out as g0(q) + w, the single run adding
Pinocchio's g0, the batch its RNEA lanes' (g0 = Σ_k Φ_{k,i}ᵀ I0_k a_g,k, the
nominal gravity torque, computed here too).

The nominal model's armature (rotor inertia, a known constant part of M) is
added as diag(armature) q̈_r and not adapted, so that Y θ̂(0) + diag(armature) q̈_r
is the nominal model's M0 q̈_r + C0 q̇_r + g0 whatever its armature.

Joints: 1-DoF revolute (also unbounded: q is the angle coordinate) and prismatic.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from afcontrol.controllers.kernels import COMMON, _DIAG, _DRIVE
from afcontrol.model.spatial import axis_rotation
from afcontrol.controllers.workspace import f1, f2, f3, header, i1, slot_numbers
from afcontrol.errors import GainError

#: Pinocchio joint types of the compiled regressor: name -> (kind 0 revolute / 1 prismatic, axis or None).
JOINTS = {"JointModelRX": (0, (1.0, 0.0, 0.0)), "JointModelRY": (0, (0.0, 1.0, 0.0)),
          "JointModelRZ": (0, (0.0, 0.0, 1.0)), "JointModelRevoluteUnaligned": (0, None),
          "JointModelRUBX": (0, (1.0, 0.0, 0.0)), "JointModelRUBY": (0, (0.0, 1.0, 0.0)),
          "JointModelRUBZ": (0, (0.0, 0.0, 1.0)), "JointModelRevoluteUnboundedUnaligned": (0, None),
          "JointModelPX": (1, (1.0, 0.0, 0.0)), "JointModelPY": (1, (0.0, 1.0, 0.0)),
          "JointModelPZ": (1, (0.0, 0.0, 1.0)), "JointModelPrismaticUnaligned": (1, None)}

#: The law's workspace: float pieces (after :data:`~afcontrol.controllers.kernels.COMMON`), then int pieces.
#: scal = [dt, ε, g_x, g_y, g_z]; kin (8, J, 6) = rows a⁰ (no gravity), a_g, v⁺, a⁺, v⁻, a⁻, scratch, zero.
SL_FLOATS = COMMON + ("lam", "kd", "gamma", "theta", "theta0", "floor", "scal", "Rp", "pp", "axis", "ref", "Y",
                      "R", "p", "kin", "Phi", "A", "torque", "g0", "armature")
#: flags = [viscous, coulomb, projection, adapt] (1/0).
SL_INTS = ("parent", "kind", "idx", "flags")
_S = slot_numbers(SL_FLOATS, SL_INTS)
(_LAM, _KD, _GAMMA, _THETA, _THETA0, _FLOOR, _SCAL, _RP, _PP, _AXIS, _REF, _Y, _R, _P, _KIN, _PHI, _A, _TORQUE,
 _G0, _ARMATURE, _PARENT, _KIND, _IDX, _FLAGS) = (_S[k] for k in SL_FLOATS[2:] + SL_INTS)
#: Rows of kin.
_AQ, _AG, _VP, _AP, _VM, _AM, _TMP, _ZERO = range(8)


def tree_arrays(model, who: str = "SlotineLi") -> dict:
    """The model's tree as the workspace's pieces (parent, kind, idx, axis, Rp, pp) for J = njoints.

    Raises:
        GainError: A joint type the compiled regressor does not handle (see :data:`JOINTS`).
    """
    J = model.njoints
    kind, idx, axis = np.zeros(J, np.int64), np.zeros(J, np.int64), np.zeros((J, 3))
    for i in range(1, J):
        j = model.joints[i]
        name = j.shortname()
        if name not in JOINTS or j.nv != 1:
            raise GainError(f"{who}: the regressor handles 1-DoF revolute and prismatic joints only; joint "
                            f"{model.names[i]!r} is {name}")
        kind[i], fixed = JOINTS[name]
        axis[i] = fixed if fixed is not None else np.asarray(j.extract().axis, dtype=float)
        idx[i] = j.idx_v
    return {"parent": np.array(list(model.parents), dtype=np.int64), "kind": kind, "idx": idx, "axis": axis,
            "Rp": np.stack([np.asarray(model.jointPlacements[i].rotation) for i in range(J)]),
            "pp": np.stack([np.asarray(model.jointPlacements[i].translation) for i in range(J)])}


@numba.njit(cache=True, inline="always")
def _cross(a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@numba.njit(cache=True, inline="always")
def _act_inv(R, p, m, out):  # pragma: no cover - compiled
    """out = ⁱXₚ m (motion from the parent's frame into the joint's; (R, p) its placement in the parent)."""
    w0, w1, w2 = m[3], m[4], m[5]
    c0, c1, c2 = _cross(p[0], p[1], p[2], w0, w1, w2)
    x0, x1, x2 = m[0] - c0, m[1] - c1, m[2] - c2
    for k in range(3):
        out[k] = R[0, k] * x0 + R[1, k] * x1 + R[2, k] * x2
        out[3 + k] = R[0, k] * w0 + R[1, k] * w1 + R[2, k] * w2


#: (r, s) of the inertia parameters I_xx, I_xy, I_yy, I_xz, I_yz, I_zz.
_SYM_R, _SYM_S = (0, 0, 1, 0, 1, 2), (0, 1, 1, 2, 2, 2)


@numba.njit(cache=True, inline="always")
def _sym_apply(r, s, x0, x1, x2):  # pragma: no cover - compiled
    """E x for E = e_r e_sᵀ + e_s e_rᵀ (r ≠ s) or e_r e_rᵀ (r = s)."""
    xr = x0 if r == 0 else (x1 if r == 1 else x2)
    xs = x0 if s == 0 else (x1 if s == 1 else x2)
    return ((xs if r == 0 else 0.0) + (xr if s == 0 and r != s else 0.0),
            (xs if r == 1 else 0.0) + (xr if s == 1 and r != s else 0.0),
            (xs if r == 2 else 0.0) + (xr if s == 2 and r != s else 0.0))


@numba.njit(cache=True, inline="always")
def friction_columns_into(Y, col, v, viscous, coulomb, eps):  # pragma: no cover - compiled
    """The regressor's friction columns from column ``col`` of Y (n, P): diag(q̇) if viscous, then
    diag(tanh(q̇/ε)) if coulomb (q̇ (n,) rad/s, ε rad/s)."""
    n = v.shape[0]
    if viscous:
        for i in range(n):
            Y[i, col + i] = v[i]
        col += n
    if coulomb:
        for i in range(n):
            Y[i, col + i] = math.tanh(v[i] / eps)


@numba.njit(cache=True)
def body_regressor_add(v, a, c, A):  # pragma: no cover - compiled
    """A (6, 10) += c A(v, a): I a + v ×* I v = A(v, a) π, π = [m, m c, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]
    (inertia about the frame's origin), v and a spatial motions (6,)."""
    l0, l1, l2, w0, w1, w2 = v[0], v[1], v[2], v[3], v[4], v[5]
    al0, al1, al2, aw0, aw1, aw2 = a[0], a[1], a[2], a[3], a[4], a[5]
    # mass: f = m (a_l + ω × v_l)
    x0, x1, x2 = _cross(w0, w1, w2, l0, l1, l2)
    A[0, 0] += c * (al0 + x0)
    A[1, 0] += c * (al1 + x1)
    A[2, 0] += c * (al2 + x2)
    # first moment h: f = a_ω × h + ω × (ω × h),  n = h × a_l + ω × (h × v_l) + v_l × (ω × h)
    for j in range(3):
        e0, e1, e2 = (1.0 if j == 0 else 0.0), (1.0 if j == 1 else 0.0), (1.0 if j == 2 else 0.0)
        f0, f1, f2 = _cross(aw0, aw1, aw2, e0, e1, e2)
        y0, y1, y2 = _cross(w0, w1, w2, e0, e1, e2)  # ω × h
        z0, z1, z2 = _cross(w0, w1, w2, y0, y1, y2)
        n0, n1, n2 = _cross(e0, e1, e2, al0, al1, al2)
        u0, u1, u2 = _cross(e0, e1, e2, l0, l1, l2)  # h × v_l
        r0, r1, r2 = _cross(w0, w1, w2, u0, u1, u2)
        s0, s1, s2 = _cross(l0, l1, l2, y0, y1, y2)
        A[0, 1 + j] += c * (f0 + z0)
        A[1, 1 + j] += c * (f1 + z1)
        A[2, 1 + j] += c * (f2 + z2)
        A[3, 1 + j] += c * (n0 + r0 + s0)
        A[4, 1 + j] += c * (n1 + r1 + s1)
        A[5, 1 + j] += c * (n2 + r2 + s2)
    # rotational inertia E = e_r e_sᵀ + e_s e_rᵀ (r ≠ s) or e_r e_rᵀ, Pinocchio's order: n = E a_ω + ω × (E ω)
    for col in range(6):
        r, s = _SYM_R[col], _SYM_S[col]
        ea0, ea1, ea2 = _sym_apply(r, s, aw0, aw1, aw2)
        ew0, ew1, ew2 = _sym_apply(r, s, w0, w1, w2)
        t0, t1, t2 = _cross(w0, w1, w2, ew0, ew1, ew2)
        A[3, 4 + col] += c * (ea0 + t0)
        A[4, 4 + col] += c * (ea1 + t1)
        A[5, 4 + col] += c * (ea2 + t2)


@numba.njit(cache=True)
def regressor_into(qc, v, ref, parent, kind, axis, idx, Rp, pp, gravity, R, p, kin, Phi, A, Y, viscous, coulomb,
                   eps, theta0, g0):  # pragma: no cover - compiled
    """Y (n, P) at (q, q̇, q̇_r = ref[2], q̈_r = ref[3]) (see the module docstring), and g0 (n,) = g(q; θ0).

    ref (6, n) as :func:`~afcontrol.controllers.slotine_li.reference_into` writes it (rows 4, 5: q̇ ± q̇_r).
    """
    J = parent.shape[0]
    Y[:, :] = 0.0
    g0[:] = 0.0
    for r in range(6):
        kin[_ZERO, 0, r] = 0.0
    for i in range(1, J):
        ax0, ax1, ax2 = axis[i, 0], axis[i, 1], axis[i, 2]
        k = idx[i]
        q = qc[k]
        Ri, pi = R[i], p[i]
        if kind[i] == 0:  # R = Rp (cos I + sin [a]x + (1 − cos) a aᵀ),  p = pp
            rot = axis_rotation(ax0, ax1, ax2, q)
            for r in range(3):
                a0, a1, a2 = Rp[i, r, 0], Rp[i, r, 1], Rp[i, r, 2]
                Ri[r, 0] = a0 * rot[0] + a1 * rot[3] + a2 * rot[6]
                Ri[r, 1] = a0 * rot[1] + a1 * rot[4] + a2 * rot[7]
                Ri[r, 2] = a0 * rot[2] + a1 * rot[5] + a2 * rot[8]
                pi[r] = pp[i, r]
        else:  # R = Rp,  p = pp + Rp a q
            for r in range(3):
                Ri[r, 0], Ri[r, 1], Ri[r, 2] = Rp[i, r, 0], Rp[i, r, 1], Rp[i, r, 2]
                pi[r] = pp[i, r] + (Rp[i, r, 0] * ax0 + Rp[i, r, 1] * ax1 + Rp[i, r, 2] * ax2) * q
        par = parent[i]
        off = 3 if kind[i] == 0 else 0
        for row in (_AQ, _AG, _VP, _AP, _VM, _AM):
            if par > 0:
                _act_inv(Ri, pi, kin[row, par], kin[row, i])
            elif row == _AG:  # a_0 = −g
                tmp = kin[_TMP, i]
                tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5] = -gravity[0], -gravity[1], -gravity[2], 0.0, 0.0, 0.0
                _act_inv(Ri, pi, tmp, kin[row, i])
            else:
                for r in range(6):
                    kin[row, i, r] = 0.0
        qdd = ref[3, k]
        kin[_AQ, i, off] += ax0 * qdd
        kin[_AQ, i, off + 1] += ax1 * qdd
        kin[_AQ, i, off + 2] += ax2 * qdd
        for vrow, arow, sign_row in ((_VP, _AP, 4), (_VM, _AM, 5)):
            u = ref[sign_row, k]
            vi, ai = kin[vrow, i], kin[arow, i]
            s0, s1, s2 = ax0 * u, ax1 * u, ax2 * u
            vi[off] += s0
            vi[off + 1] += s1
            vi[off + 2] += s2
            if kind[i] == 0:  # a += v × (0, s) = (v_l × s, ω × s)
                c0, c1, c2 = _cross(vi[0], vi[1], vi[2], s0, s1, s2)
                d0, d1, d2 = _cross(vi[3], vi[4], vi[5], s0, s1, s2)
                ai[0] += c0
                ai[1] += c1
                ai[2] += c2
                ai[3] += d0
                ai[4] += d1
                ai[5] += d2
            else:  # a += v × (s, 0) = (ω × s, 0)
                c0, c1, c2 = _cross(vi[3], vi[4], vi[5], s0, s1, s2)
                ai[0] += c0
                ai[1] += c1
                ai[2] += c2
        # Φ_{i,j} = ⁱXₚ Φ_{p,j} for the ancestors j, Φ_{i,i} = S_i
        j = par
        while j > 0:
            _act_inv(Ri, pi, Phi[par, j], Phi[i, j])
            j = parent[j]
        for r in range(6):
            Phi[i, i, r] = 0.0
        Phi[i, i, off], Phi[i, i, off + 1], Phi[i, i, off + 2] = ax0, ax1, ax2
        # Ā_i = A(0, a⁰ + a_g) + ¼ [A(v⁺, a⁺) − A(v⁻, a⁻)]
        A[:, :] = 0.0
        tmp = kin[_TMP, i]
        for r in range(6):
            tmp[r] = kin[_AQ, i, r] + kin[_AG, i, r]
        body_regressor_add(kin[_ZERO, 0], tmp, 1.0, A)
        body_regressor_add(kin[_VP, i], kin[_AP, i], 0.25, A)
        body_regressor_add(kin[_VM, i], kin[_AM, i], -0.25, A)
        # nominal gravity force of link i: f = m a_g, n = h × a_g (a_g has no angular part)
        b = 10 * (i - 1)
        ag = kin[_AG, i]
        m0, h0, h1, h2 = theta0[b], theta0[b + 1], theta0[b + 2], theta0[b + 3]
        gn0, gn1, gn2 = _cross(h0, h1, h2, ag[0], ag[1], ag[2])
        j = i
        while j > 0:
            ph = Phi[i, j]
            row = idx[j]
            for col in range(10):
                acc = 0.0
                for r in range(6):
                    acc += ph[r] * A[r, col]
                Y[row, b + col] = acc
            g0[row] += ph[0] * m0 * ag[0] + ph[1] * m0 * ag[1] + ph[2] * m0 * ag[2] + ph[3] * gn0 + ph[4] * gn1 \
                + ph[5] * gn2
            j = parent[j]
    friction_columns_into(Y, 10 * (J - 1), v, viscous, coulomb, eps)


@numba.njit(cache=True)
def project_into(theta, n_links, floor):  # pragma: no cover - compiled
    """Clip each link's pseudo-inertia eigenvalues at floor (L,) and the friction parameters at 0, in place.

    Returns True if θ̂ changed. The pseudo-inertia of π = [m, h, I] is [[½ tr(I)·1 − I, h], [hᵀ, m]] (4 × 4).
    """
    changed = False
    Jm = np.zeros((4, 4))
    for link in range(n_links):
        b = 10 * link
        m, h0, h1, h2 = theta[b], theta[b + 1], theta[b + 2], theta[b + 3]
        ixx, ixy, iyy, ixz, iyz, izz = theta[b + 4], theta[b + 5], theta[b + 6], theta[b + 7], theta[b + 8], \
            theta[b + 9]
        ht = 0.5 * (ixx + iyy + izz)
        Jm[0, 0], Jm[0, 1], Jm[0, 2] = ht - ixx, -ixy, -ixz
        Jm[1, 0], Jm[1, 1], Jm[1, 2] = -ixy, ht - iyy, -iyz
        Jm[2, 0], Jm[2, 1], Jm[2, 2] = -ixz, -iyz, ht - izz
        Jm[0, 3], Jm[1, 3], Jm[2, 3] = h0, h1, h2
        Jm[3, 0], Jm[3, 1], Jm[3, 2] = h0, h1, h2
        Jm[3, 3] = m
        w, V = np.linalg.eigh(Jm)
        if w[0] >= floor[link]:
            continue
        changed = True
        for k in range(4):
            if w[k] < floor[link]:
                w[k] = floor[link]
        C = (V * w) @ V.T
        tr = C[0, 0] + C[1, 1] + C[2, 2]  # I = tr(Σ) 1 − Σ
        theta[b] = C[3, 3]
        theta[b + 1], theta[b + 2], theta[b + 3] = C[0, 3], C[1, 3], C[2, 3]
        theta[b + 4], theta[b + 5], theta[b + 6] = tr - C[0, 0], -C[0, 1], tr - C[1, 1]
        theta[b + 7], theta[b + 8], theta[b + 9] = -C[0, 2], -C[1, 2], tr - C[2, 2]
    for k in range(10 * n_links, theta.shape[0]):
        if theta[k] < 0.0:
            theta[k] = 0.0
            changed = True
    return changed


@numba.njit(cache=True)
def reference_into(qc, qdc, v, vd, ad, lam, out):
    """Rows of out (6, n): e = q − q_d, ė, q̇_r = q̇_d − Λe, q̈_r = q̈_d − Λė, q̇ + q̇_r, q̇ − q̇_r."""
    n = qc.shape[0]
    for i in range(n):
        out[0, i] = qc[i] - qdc[i]
        out[1, i] = v[i] - vd[i]
    for i in range(n):
        le = 0.0
        lde = 0.0
        for j in range(n):
            le += lam[i, j] * out[0, j]
            lde += lam[i, j] * out[1, j]
        out[2, i] = vd[i] - le
        out[3, i] = ad[i] - lde
        out[4, i] = v[i] + out[2, i]
        out[5, i] = v[i] - out[2, i]


@numba.njit(cache=True)
def law_into(Y, e, de, lam, kd, gamma, theta, dt, adapt, tau, s):
    """The law, in place: s = ė + Λe, τ = Y θ̂ − K_D s, then (adapt) θ̂ ← θ̂ − Δt Γ Yᵀ s (explicit Euler)."""
    n, P = Y.shape
    for i in range(n):
        acc = de[i]
        for j in range(n):
            acc += lam[i, j] * e[j]
        s[i] = acc
    for i in range(n):
        acc = 0.0
        for j in range(P):
            acc += Y[i, j] * theta[j]
        for j in range(n):
            acc -= kd[i, j] * s[j]
        tau[i] = acc
    if adapt:
        for j in range(P):
            acc = 0.0
            for i in range(n):
                acc += Y[i, j] * s[i]
            theta[j] -= dt * gamma[j] * acc


@numba.njit(cache=True, inline="always")
def parent_links(iws):  # pragma: no cover - compiled
    """Moving links L = njoints − 1 (the length of the parent piece, less the universe)."""
    return iws[4 * _PARENT + 1] - 1


@numba.njit(cache=True)
def slotine_li_step(qc, qdc, v, vd, ad, ws):  # pragma: no cover - compiled
    """The Slotine–Li law on its workspace: Y, τ = Y θ̂ + diag(armature) q̈_r − K_D s, θ̂ ← θ̂ − Δt Γ Yᵀ s
    [, projection]; diag = [e, ė, s, ‖θ̂ − θ̂(0)‖]; drive u = 0, c = 0, w = τ − g0(q). The armature (the
    nominal model's rotor inertia, a known constant part of M) is not adapted."""
    n = qc.shape[0]
    iws = header(ws)
    diag, drive = f1(ws, iws, _DIAG), f2(ws, iws, _DRIVE)
    lam, kd = f2(ws, iws, _LAM), f2(ws, iws, _KD)
    theta, theta0 = f1(ws, iws, _THETA), f1(ws, iws, _THETA0)
    scal, ref, Y, flags = f1(ws, iws, _SCAL), f2(ws, iws, _REF), f2(ws, iws, _Y), i1(iws, _FLAGS)
    tau, g0, armature = f1(ws, iws, _TORQUE), f1(ws, iws, _G0), f1(ws, iws, _ARMATURE)
    reference_into(qc, qdc, v, vd, ad, lam, ref)  # e, ė, q̇_r, q̈_r, q̇ ± q̇_r
    regressor_into(qc, v, ref, i1(iws, _PARENT), i1(iws, _KIND), f2(ws, iws, _AXIS), i1(iws, _IDX),
                   f3(ws, iws, _RP), f2(ws, iws, _PP), scal[2:5], f3(ws, iws, _R), f2(ws, iws, _P),
                   f3(ws, iws, _KIN), f3(ws, iws, _PHI), f2(ws, iws, _A), Y, flags[0] == 1, flags[1] == 1,
                   scal[1], theta0, g0)
    adapt = flags[3] == 1
    law_into(Y, ref[0], ref[1], lam, kd, f1(ws, iws, _GAMMA), theta, scal[0], adapt, tau, diag[2 * n:3 * n])
    if adapt and flags[2] == 1:
        project_into(theta, parent_links(iws), f1(ws, iws, _FLOOR))
    acc = 0.0
    for j in range(theta.shape[0]):
        d = theta[j] - theta0[j]
        acc += d * d
    for i in range(n):
        diag[i] = ref[0, i]
        diag[n + i] = ref[1, i]
        drive[0, i] = 0.0
        tau[i] += armature[i] * ref[3, i]
        drive[1, i] = tau[i] - g0[i]
        drive[2, i] = 0.0
    diag[3 * n] = math.sqrt(acc)
