"""Featherstone's articulated-body algorithm and RNEA for B members at once, members innermost (numba).

Pinocchio evaluates one configuration per call (``abaInParallel`` loops over
columns, one model per *thread*); for small arms its per-column cost is about
the whole budget of a batched step. This module evaluates

    q̈_b = ABA_b(q_b, q̇_b, τ_b) = M_b(q_b)⁻¹ (τ_b − h_b(q_b, q̇_b)),   b = 1..B

and (:func:`rnea_lanes`) τ_b = RNEA_b(q_b, q̇_b, q̈_b) = M_b q̈_b + h_b,
with every spatial quantity stored as (..., B) so the innermost loops run
across members and vectorize, and each member may have its own inertias
(parameter errors): one pass serves a whole batch of different plants.

Scope: kinematic trees of 1-DoF revolute and prismatic joints (Pinocchio's
RX, RY, RZ, RevoluteUnaligned, PX, PY, PZ, PrismaticUnaligned), the models of
``robot.is_vector_space``; the joint placements, axes and gravity must be the
same for every member (the inertias and, through :meth:`TreeModel.damped`, the armature may differ). Spatial
conventions are Pinocchio's (motion = [v; ω], force = [f; n], each joint's
quantities in its own frame). The results agree with ``pin.aba`` to rounding
(``tests/test_batch.py`` checks 1e-12 on the 2-link arm and the Panda).

Algorithm (Featherstone, Rigid Body Dynamics Algorithms, Table 7.1), with
ⁱXₚ the motion transform from the parent's frame to joint i's, S_i its axis:

    1. v_i = ⁱXₚ v_p + S_i q̇_i,   c_i = v_i × S_i q̇_i,   Y_i = I_i,   p_i = v_i ×* I_i v_i
    2. (i = n..1) U_i = Y_i S_i, D_i = S_iᵀ U_i + armature_i, u_i = τ_i − S_iᵀ p_i;
       Y_p += ⁱXₚᵀ (Y_i − U_i U_iᵀ / D_i) ⁱXₚ,  p_p += ⁱXₚᵀ (p_i + (Y_i − U_i U_iᵀ/D_i) c_i + U_i u_i / D_i)
    3. a_0 = −g;  a_i = ⁱXₚ a_p + c_i,  q̈_i = (u_i − U_iᵀ a_i) / D_i,  a_i += S_i q̈_i

Compile time: the loops over the 6 rows of a spatial vector and the 3 of a
rotation take their bounds from array shapes (``m6.shape[0]``, ``T.shape[0]``),
not from constants. With constant bounds LLVM unrolls them fully around each
vectorized loop over the members (aba_lanes had 157 vectorized loops, 58 000
lines of IR and took about 30 s of CPU to compile from an empty cache); as
loops, 23 vectorized loops and 16 000 lines, compiled in about 12 s, the same
arithmetic in the same order (bit for bit) and no slower. The helpers are plain
numba functions that LLVM inlines, not ``inline="always"`` (numba's own
inlining copies and re-types each helper at every call).
"""

from __future__ import annotations

import numba
import numpy as np

from afcontrol.errors import SimulationError
from afcontrol.model.mimic import refuse_mimic
from afcontrol.model.spatial import axis_rotation

#: Pinocchio joint types this module evaluates: name -> (kind, fixed axis or None for "Unaligned").
JOINTS = {"JointModelRX": (0, (1.0, 0.0, 0.0)), "JointModelRY": (0, (0.0, 1.0, 0.0)),
          "JointModelRZ": (0, (0.0, 0.0, 1.0)), "JointModelRevoluteUnaligned": (0, None),
          "JointModelPX": (1, (1.0, 0.0, 0.0)), "JointModelPY": (1, (0.0, 1.0, 0.0)),
          "JointModelPZ": (1, (0.0, 0.0, 1.0)), "JointModelPrismaticUnaligned": (1, None)}


class TreeModel:
    """The kinematic tree of a Pinocchio model, as arrays, with one inertia set per member.

    Args:
        model: The nominal ``pin.Model`` (placements, axes, armature, gravity).
        inertia_models: B models (e.g. the plants') whose inertias are used,
            member by member; they must share everything else with ``model``.

    Raises:
        SimulationError: A joint type this module does not evaluate, or
            members whose models differ in more than their inertias.
        MimicError: The model has mimic joints (named).
    """

    def __init__(self, model, inertia_models):
        refuse_mimic(model, "the batch's lanes ABA", "run these scenarios one by one")
        nj = model.njoints - 1
        kind = np.zeros(nj + 1, dtype=np.int64)
        axis = np.zeros((nj + 1, 3))
        for i in range(1, nj + 1):
            j = model.joints[i]
            name = j.shortname()
            if name not in JOINTS or j.nq != 1 or j.nv != 1:
                raise SimulationError(f"the batched ABA handles revolute and prismatic joints only; joint "
                                      f"{model.names[i]!r} is {name}")
            kind[i], fixed = JOINTS[name]
            axis[i] = fixed if fixed is not None else np.asarray(j.extract().axis, dtype=float)
        self.nj, self.kind, self.axis = nj, kind, axis
        self.parent = np.array(list(model.parents), dtype=np.int64)
        self.leaf = np.ones(nj + 1, dtype=np.bool_)  # joints no other joint hangs from
        self.leaf[self.parent[1:]] = False
        self.idx = np.array([0] + [model.joints[i].idx_v for i in range(1, nj + 1)], dtype=np.int64)
        self.Rp = np.stack([np.asarray(model.jointPlacements[i].rotation) for i in range(nj + 1)])
        self.pp = np.stack([np.asarray(model.jointPlacements[i].translation) for i in range(nj + 1)])
        self.gravity = np.asarray(model.gravity.linear, dtype=float).copy()
        B = len(inertia_models)
        self.Y0 = np.zeros((nj + 1, 6, 6, B))
        for b, m in enumerate(inertia_models):
            same = (m.njoints == model.njoints and list(m.parents) == list(model.parents)
                    and all(m.joints[i].shortname() == model.joints[i].shortname() for i in range(1, nj + 1))
                    and all(np.array_equal(m.jointPlacements[i].homogeneous, model.jointPlacements[i].homogeneous)
                            for i in range(nj + 1))
                    and np.array_equal(m.gravity.linear, model.gravity.linear))
            if not same:
                raise SimulationError(f"member {b}'s plant differs from the nominal model in more than its inertias")
            if not np.array_equal(m.armature, model.armature):
                raise SimulationError(f"member {b}'s plant has another armature ({np.asarray(m.armature).tolist()}) "
                                      f"than the nominal model ({np.asarray(model.armature).tolist()}): the batch "
                                      f"needs them equal (robot.armature_in_model = true), or run it on its own")
            for i in range(1, nj + 1):
                self.Y0[i, :, :, b] = m.inertias[i].matrix()
        #: Armature per member, (nv, B) (all the nominal model's here; :meth:`damped` raises it).
        self.armature = np.ascontiguousarray(np.tile(np.asarray(model.armature, dtype=float)[:, None], (1, B)))
        self.B = B
        self._scratch = _scratch(nj, B)

    def select(self, b0: int, b1: int) -> "TreeModel":
        """Members b0 .. b1 − 1 as a TreeModel of their own (copied inertias, own scratch), without re-checking."""
        sub = object.__new__(TreeModel)
        sub.__dict__.update(self.__dict__)
        sub.Y0 = np.ascontiguousarray(self.Y0[..., b0:b1])
        sub.armature = np.ascontiguousarray(self.armature[:, b0:b1])
        sub.B = b1 - b0
        sub._scratch = _scratch(self.nj, sub.B)
        return sub

    def damped(self, h: float, viscous) -> "TreeModel":
        """The members' trees with armature raised by h b: their mass matrices are M_b + h B_b.

        viscous: (B, nv) damping coefficients (N·m·s/rad); the implicit-damping
        step's matrix (:mod:`afcontrol.simulation.damping`), as ``damped_model``.
        """
        out = self.select(0, self.B)
        out.armature = np.ascontiguousarray(self.armature + h * np.asarray(viscous, dtype=float).T)
        return out

    @property
    def arrays(self) -> tuple:
        """The tree and scratch arrays, in the order :func:`aba_lanes` and :func:`rnea_lanes` take them."""
        return (self.parent, self.kind, self.axis, self.idx, self.Rp, self.pp, self.Y0, self.armature,
                self.gravity, self.leaf, *self._scratch)

    def aba_into(self, Q, V, TAU, A) -> None:
        """A[b] = ABA_b(Q[b], V[b], TAU[b]) for every member; all (B, n), rad/s²."""
        aba_lanes(Q, V, TAU, A, *self.arrays)

    def rnea_into(self, Q, V, QDD, TAU) -> None:
        """TAU[b] = RNEA_b(Q[b], V[b], QDD[b]) = M_b(q) q̈ + h_b(q, q̇) for every member; all (B, n), N·m."""
        rnea_lanes(Q, V, QDD, TAU, *self.arrays)


def _scratch(nj: int, B: int):
    R = np.zeros((nj + 1, 3, 3, B))
    p = np.zeros((nj + 1, 3, B))
    v = np.zeros((nj + 1, 6, B))
    c = np.zeros((nj + 1, 6, B))
    Y = np.zeros((nj + 1, 6, 6, B))
    pa = np.zeros((nj + 1, 6, B))
    U = np.zeros((nj + 1, 6, B))
    dinv = np.zeros((nj + 1, B))
    u = np.zeros((nj + 1, B))
    acc = np.zeros((nj + 1, 6, B))
    m6 = np.zeros((6, B))
    f6 = np.zeros((6, B))
    S33 = np.zeros((8, 3, 3, B))
    return R, p, v, c, Y, pa, U, dinv, u, acc, m6, f6, S33


@numba.njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def _act_inv_motion(R, p, m, out, B):  # pragma: no cover - compiled
    """out = ⁱXₚ m: the motion m (parent frame) in the joint frame; (R, p) = liMi. out must not alias m."""
    # ω' = Rᵀ ω,  v' = Rᵀ (v − p × ω)
    for b in range(B):
        w0, w1, w2 = m[3, b], m[4, b], m[5, b]
        x0 = m[0, b] - (p[1, b] * w2 - p[2, b] * w1)
        x1 = m[1, b] - (p[2, b] * w0 - p[0, b] * w2)
        x2 = m[2, b] - (p[0, b] * w1 - p[1, b] * w0)
        for k in range(3):
            out[k, b] = R[0, k, b] * x0 + R[1, k, b] * x1 + R[2, k, b] * x2
            out[3 + k, b] = R[0, k, b] * w0 + R[1, k, b] * w1 + R[2, k, b] * w2


@numba.njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def _act_force(R, p, f, out, B):  # pragma: no cover - compiled
    """out = ⁱXₚᵀ f: the force f (joint frame) in the parent frame. out must not alias f."""
    # f' = R f,  n' = R n + p × f'
    for b in range(B):
        f0 = R[0, 0, b] * f[0, b] + R[0, 1, b] * f[1, b] + R[0, 2, b] * f[2, b]
        f1 = R[1, 0, b] * f[0, b] + R[1, 1, b] * f[1, b] + R[1, 2, b] * f[2, b]
        f2 = R[2, 0, b] * f[0, b] + R[2, 1, b] * f[1, b] + R[2, 2, b] * f[2, b]
        out[0, b] = f0
        out[1, b] = f1
        out[2, b] = f2
        for k in range(3):
            out[3 + k, b] = R[k, 0, b] * f[3, b] + R[k, 1, b] * f[4, b] + R[k, 2, b] * f[5, b]
        out[3, b] += p[1, b] * f2 - p[2, b] * f1
        out[4, b] += p[2, b] * f0 - p[0, b] * f2
        out[5, b] += p[0, b] * f1 - p[1, b] * f0


@numba.njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def _rotate_block(R, Ia, r0, s0, T, out, B):  # pragma: no cover - compiled
    """out = R X Rᵀ for the 3x3 block X = Ia[r0:r0+3, s0:s0+3] (all (.., B)); T is scratch (3, 3, B)."""
    for i in range(T.shape[0]):
        for j in range(T.shape[0]):
            for b in range(B):
                T[i, j, b] = R[i, 0, b] * Ia[r0, s0 + j, b] + R[i, 1, b] * Ia[r0 + 1, s0 + j, b] \
                    + R[i, 2, b] * Ia[r0 + 2, s0 + j, b]
    for i in range(T.shape[0]):
        for j in range(T.shape[0]):
            for b in range(B):
                out[i, j, b] = T[i, 0, b] * R[j, 0, b] + T[i, 1, b] * R[j, 1, b] + T[i, 2, b] * R[j, 2, b]


@numba.njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def _times_hat(X, p, out, B):  # pragma: no cover - compiled
    """out = X p̂ (3x3 X), p̂ = [[0, −p2, p1], [p2, 0, −p0], [−p1, p0, 0]]."""
    for i in range(X.shape[0]):
        for b in range(B):
            out[i, 0, b] = X[i, 1, b] * p[2, b] - X[i, 2, b] * p[1, b]
            out[i, 1, b] = X[i, 2, b] * p[0, b] - X[i, 0, b] * p[2, b]
            out[i, 2, b] = X[i, 0, b] * p[1, b] - X[i, 1, b] * p[0, b]


@numba.njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def _hat_times(X, p, out, B):  # pragma: no cover - compiled
    """out = p̂ X (3x3 X)."""
    for j in range(X.shape[0]):
        for b in range(B):
            out[0, j, b] = p[1, b] * X[2, j, b] - p[2, b] * X[1, j, b]
            out[1, j, b] = p[2, b] * X[0, j, b] - p[0, b] * X[2, j, b]
            out[2, j, b] = p[0, b] * X[1, j, b] - p[1, b] * X[0, j, b]


@numba.njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def _parent_acceleration(i, par, R, p, acc, gravity, m6, out, B):  # pragma: no cover - compiled
    """out = ⁱXₚ a_p, the parent's acceleration in joint i's frame; a_0 = −g for a joint on the base (m6: scratch)."""
    if par > 0:
        _act_inv_motion(R[i], p[i], acc[par], out, B)
        return
    for b in range(B):
        m6[0, b] = -gravity[0]
        m6[1, b] = -gravity[1]
        m6[2, b] = -gravity[2]
        m6[3, b] = 0.0
        m6[4, b] = 0.0
        m6[5, b] = 0.0
    _act_inv_motion(R[i], p[i], m6, out, B)


@numba.njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def _transform_inertia(R, p, Ia, Yp, S, B):  # pragma: no cover - compiled
    """Yp += Xᵀ Ia X, X = ⁱXₚ = [[Rᵀ, −Rᵀ p̂], [0, Rᵀ]] for the joint's placement (R, p) in its parent.

    With Ia = [[P, Q], [Qᵀ, W]] and P' = R P Rᵀ, Q' = R Q Rᵀ, W' = R W Rᵀ:
    Xᵀ Ia X = [[P', Q' − P' p̂], [Q'ᵀ + p̂ P', W' + p̂ Q' − Q'ᵀ p̂ − p̂ P' p̂]].
    S is scratch (8, 3, 3, B).
    """
    T, P, Q, W, Pp, pQ, Qtp, pPp = S[0], S[1], S[2], S[3], S[4], S[5], S[6], S[7]
    _rotate_block(R, Ia, 0, 0, T, P, B)
    _rotate_block(R, Ia, 0, 3, T, Q, B)
    _rotate_block(R, Ia, 3, 3, T, W, B)
    _times_hat(P, p, Pp, B)
    _hat_times(Q, p, pQ, B)
    for i in range(T.shape[0]):  # T = Q'ᵀ
        for j in range(T.shape[0]):
            for b in range(B):
                T[i, j, b] = Q[j, i, b]
    _times_hat(T, p, Qtp, B)
    _hat_times(Pp, p, pPp, B)
    for i in range(T.shape[0]):
        for j in range(T.shape[0]):
            for b in range(B):
                Yp[i, j, b] += P[i, j, b]
            for b in range(B):
                tr = Q[i, j, b] - Pp[i, j, b]
                Yp[i, 3 + j, b] += tr
                Yp[3 + j, i, b] += tr
            for b in range(B):
                Yp[3 + i, 3 + j, b] += W[i, j, b] + pQ[i, j, b] - Qtp[i, j, b] - pPp[i, j, b]


@numba.njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)
def _velocity_pass(Q, V, parent, kind, axis, idx, Rp, pp, Y0, R, p, v, c, pa, m6):  # pragma: no cover
    """Pass 1 of ABA and RNEA: placements (R, p), velocities v, c = v × S q̇ and bias forces pa = v ×* I v."""
    B = Q.shape[0]
    nj = parent.shape[0] - 1
    for i in range(1, nj + 1):
        ax0, ax1, ax2 = axis[i, 0], axis[i, 1], axis[i, 2]
        k = idx[i]
        par = parent[i]
        Ri, pi = R[i], p[i]
        for b in range(B):
            q = Q[b, k]
            if kind[i] == 0:
                # R = Rp (cos I + sin [a]x + (1 − cos) a aᵀ),  p = pp
                J = axis_rotation(ax0, ax1, ax2, q)
                for r in range(3):
                    a0, a1, a2 = Rp[i, r, 0], Rp[i, r, 1], Rp[i, r, 2]
                    Ri[r, 0, b] = a0 * J[0] + a1 * J[3] + a2 * J[6]
                    Ri[r, 1, b] = a0 * J[1] + a1 * J[4] + a2 * J[7]
                    Ri[r, 2, b] = a0 * J[2] + a1 * J[5] + a2 * J[8]
                    pi[r, b] = pp[i, r]
            else:
                # R = Rp,  p = pp + Rp a q
                for r in range(3):
                    Ri[r, 0, b] = Rp[i, r, 0]
                    Ri[r, 1, b] = Rp[i, r, 1]
                    Ri[r, 2, b] = Rp[i, r, 2]
                    pi[r, b] = pp[i, r] + (Rp[i, r, 0] * ax0 + Rp[i, r, 1] * ax1 + Rp[i, r, 2] * ax2) * q
        vi = v[i]
        if par > 0:
            _act_inv_motion(Ri, pi, v[par], vi, B)
        else:
            for r in range(m6.shape[0]):
                for b in range(B):
                    vi[r, b] = 0.0
        ci = c[i]
        for b in range(B):
            qd = V[b, k]
            s0, s1, s2 = ax0 * qd, ax1 * qd, ax2 * qd
            if kind[i] == 0:
                vi[3, b] += s0
                vi[4, b] += s1
                vi[5, b] += s2
                # c = v × (0, s) = (v_lin × s, ω × s)
                ci[0, b] = vi[1, b] * s2 - vi[2, b] * s1
                ci[1, b] = vi[2, b] * s0 - vi[0, b] * s2
                ci[2, b] = vi[0, b] * s1 - vi[1, b] * s0
                ci[3, b] = vi[4, b] * s2 - vi[5, b] * s1
                ci[4, b] = vi[5, b] * s0 - vi[3, b] * s2
                ci[5, b] = vi[3, b] * s1 - vi[4, b] * s0
            else:
                vi[0, b] += s0
                vi[1, b] += s1
                vi[2, b] += s2
                # c = v × (s, 0) = (ω × s, 0)
                ci[0, b] = vi[4, b] * s2 - vi[5, b] * s1
                ci[1, b] = vi[5, b] * s0 - vi[3, b] * s2
                ci[2, b] = vi[3, b] * s1 - vi[4, b] * s0
                ci[3, b] = 0.0
                ci[4, b] = 0.0
                ci[5, b] = 0.0
        # p = v ×* (I v): with h = I v = (f, n), v ×* h = (ω × f, ω × n + v_lin × f)
        for r in range(m6.shape[0]):
            for b in range(B):
                m6[r, b] = 0.0
        for r in range(m6.shape[0]):
            for s in range(m6.shape[0]):
                for b in range(B):
                    m6[r, b] += Y0[i, r, s, b] * vi[s, b]
        pai = pa[i]
        for b in range(B):
            w0, w1, w2 = vi[3, b], vi[4, b], vi[5, b]
            l0, l1, l2 = vi[0, b], vi[1, b], vi[2, b]
            f0, f1, f2 = m6[0, b], m6[1, b], m6[2, b]
            n0, n1, n2 = m6[3, b], m6[4, b], m6[5, b]
            pai[0, b] = w1 * f2 - w2 * f1
            pai[1, b] = w2 * f0 - w0 * f2
            pai[2, b] = w0 * f1 - w1 * f0
            pai[3, b] = w1 * n2 - w2 * n1 + l1 * f2 - l2 * f1
            pai[4, b] = w2 * n0 - w0 * n2 + l2 * f0 - l0 * f2
            pai[5, b] = w0 * n1 - w1 * n0 + l0 * f1 - l1 * f0


@numba.njit(cache=True)
def aba_lanes(Q, V, TAU, OUT, parent, kind, axis, idx, Rp, pp, Y0, armature, gravity, leaf,
              R, p, v, c, Y, pa, U, dinv, u, acc, m6, f6, S33):  # pragma: no cover - compiled
    """OUT[b] = ABA_b(Q[b], V[b], TAU[b]) (see the module docstring); Q, V, TAU, OUT (B, n)."""
    B = Q.shape[0]
    nj = parent.shape[0] - 1
    # 1. forward: placements, velocities, bias terms
    _velocity_pass(Q, V, parent, kind, axis, idx, Rp, pp, Y0, R, p, v, c, pa, m6)
    for i in range(1, nj + 1):  # Y = I for the joints with children (theirs are added to it); a leaf's Y is I
        if leaf[i]:
            continue
        Yi = Y[i]
        for r in range(m6.shape[0]):
            for s in range(m6.shape[0]):
                for b in range(B):
                    Yi[r, s, b] = Y0[i, r, s, b]
    # 2. backward: articulated inertias and bias forces
    for i in range(nj, 0, -1):
        ax0, ax1, ax2 = axis[i, 0], axis[i, 1], axis[i, 2]
        off = 3 if kind[i] == 0 else 0
        k = idx[i]
        Yi, Ui, pai, ci = Y[i], U[i], pa[i], c[i]
        Ys = Y0[i] if leaf[i] else Yi
        for r in range(m6.shape[0]):
            for b in range(B):
                Ui[r, b] = Ys[r, off, b] * ax0 + Ys[r, off + 1, b] * ax1 + Ys[r, off + 2, b] * ax2
        for b in range(B):
            d = ax0 * Ui[off, b] + ax1 * Ui[off + 1, b] + ax2 * Ui[off + 2, b] + armature[k, b]
            dinv[i, b] = 1.0 / d
            u[i, b] = TAU[b, k] - (ax0 * pai[off, b] + ax1 * pai[off + 1, b] + ax2 * pai[off + 2, b])
        par = parent[i]
        if par == 0:
            continue
        # Ia = Y − U Uᵀ / D (into Y[i]); pa_i += Ia c + U u / D, row by row
        for r in range(m6.shape[0]):
            for s in range(m6.shape[0]):
                for b in range(B):
                    y = Ys[r, s, b] - Ui[r, b] * Ui[s, b] * dinv[i, b]
                    Yi[r, s, b] = y
                    pai[r, b] += y * ci[s, b]
            for b in range(B):
                pai[r, b] += Ui[r, b] * (u[i, b] * dinv[i, b])
        Ri, pi = R[i], p[i]
        _act_force(Ri, pi, pai, f6, B)
        for r in range(m6.shape[0]):
            for b in range(B):
                pa[par, r, b] += f6[r, b]
        # Y_parent += Xᵀ Ia X (block formula, see _transform_inertia)
        _transform_inertia(Ri, pi, Yi, Y[par], S33, B)
    # 3. forward: accelerations
    for i in range(1, nj + 1):
        ax0, ax1, ax2 = axis[i, 0], axis[i, 1], axis[i, 2]
        off = 3 if kind[i] == 0 else 0
        k = idx[i]
        par = parent[i]
        ai, ci, Ui = acc[i], c[i], U[i]
        _parent_acceleration(i, par, R, p, acc, gravity, m6, ai, B)
        for r in range(m6.shape[0]):
            for b in range(B):
                ai[r, b] += ci[r, b]
        for b in range(B):
            ua = 0.0
            for r in range(m6.shape[0]):
                ua += Ui[r, b] * ai[r, b]
            qdd = dinv[i, b] * (u[i, b] - ua)
            OUT[b, k] = qdd
            ai[off, b] += ax0 * qdd
            ai[off + 1, b] += ax1 * qdd
            ai[off + 2, b] += ax2 * qdd


@numba.njit(cache=True)
def rnea_lanes(Q, V, QDD, OUT, parent, kind, axis, idx, Rp, pp, Y0, armature, gravity, leaf,
               R, p, v, c, Y, pa, U, dinv, u, acc, m6, f6, S33):  # pragma: no cover - compiled
    """OUT[b] = RNEA_b(Q[b], V[b], QDD[b]) = M_b q̈ + h_b, N·m (Featherstone Table 5.1); all (B, n).

    1. v_i = ⁱXₚ v_p + S_i q̇_i,  a_i = ⁱXₚ a_p + S_i q̈_i + v_i × S_i q̇_i (a_0 = −g),
       f_i = I_i a_i + v_i ×* I_i v_i;
    2. (i = n..1) τ_i = S_iᵀ f_i + armature_i q̈_i,  f_p += ⁱXₚᵀ f_i.
    Same arguments as :func:`aba_lanes` (leaf, Y, U, dinv, u, S33 unused).
    """
    B = Q.shape[0]
    nj = parent.shape[0] - 1
    _velocity_pass(Q, V, parent, kind, axis, idx, Rp, pp, Y0, R, p, v, c, pa, m6)
    for i in range(1, nj + 1):
        ax0, ax1, ax2 = axis[i, 0], axis[i, 1], axis[i, 2]
        off = 3 if kind[i] == 0 else 0
        k = idx[i]
        par = parent[i]
        ai, ci, fi = acc[i], c[i], pa[i]
        _parent_acceleration(i, par, R, p, acc, gravity, m6, ai, B)
        for b in range(B):
            qdd = QDD[b, k]
            ai[off, b] += ax0 * qdd
            ai[off + 1, b] += ax1 * qdd
            ai[off + 2, b] += ax2 * qdd
        for r in range(m6.shape[0]):
            for b in range(B):
                ai[r, b] += ci[r, b]
        # f = I a + v ×* I v  (pa holds the second term)
        for r in range(m6.shape[0]):
            for s in range(m6.shape[0]):
                for b in range(B):
                    fi[r, b] += Y0[i, r, s, b] * ai[s, b]
    for i in range(nj, 0, -1):
        ax0, ax1, ax2 = axis[i, 0], axis[i, 1], axis[i, 2]
        off = 3 if kind[i] == 0 else 0
        k = idx[i]
        fi = pa[i]
        for b in range(B):
            OUT[b, k] = ax0 * fi[off, b] + ax1 * fi[off + 1, b] + ax2 * fi[off + 2, b] + armature[k, b] * QDD[b, k]
        par = parent[i]
        if par > 0:
            _act_force(R[i], p[i], fi, f6, B)
            for r in range(m6.shape[0]):
                for b in range(B):
                    pa[par, r, b] += f6[r, b]
