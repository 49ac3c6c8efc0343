"""Fused per-step arithmetic of the simulator (numba).

The simulator keeps a run's velocity-sized vectors as the rows of one state
table ``S`` of shape (:data:`N_ROWS`, n) (row names below), so that each
plant evaluation is one ``pin.aba`` call plus one kernel call: the kernel
takes ABA's acceleration, forms the next stage's state and accumulates the
integrator, and computes the plant's total torque for the next evaluation,
``S[TOT] = sat(S[TAU]) + τ_d − τ_f(q̇)`` (:func:`afcontrol.plant.plant.joint_torque`),
with τ_d a row of the disturbance table ``td`` (one row per stage time).
``trow < 0`` means "no further evaluation in this control period": the next
period's first total torque uses the controller's new τ and is computed by
:func:`begin_period`.

For a vector-space robot the configuration rows Q (q) and QS (the stage's
q) are used; otherwise q lives in nq-vectors outside S, the kernels write the
increment to integrate in DQ, and the simulator calls ``pin.integrate``.

With a measurement model (:mod:`afcontrol.simulation.sensing`) S has more
rows: the stage clock (row :data:`CLOCK`) and the run's sensor state X (from
row :data:`SENSOR` on, the sensing module's layout). Each control step then
makes one call before the controller, :func:`measure`, and one after,
:func:`actuate` (command, delay, actuator, hold, log); the stage kernels set
the held torque to the actuator's lagging torque at the next stage time
themselves (:func:`~afcontrol.simulation.sensing.lag_into`), so the sensing
path makes no further call. The arithmetic is the sensing module's one-member
functions, the ones the batch's compiled step calls for each member.
"""

from __future__ import annotations

import numba
import numpy as np

from afcontrol.plant.plant import joint_torque
from afcontrol.simulation import sensing as se

#: Rows of the state table S: velocity v, the RK4 stage velocities v2..v4 and accelerations a1..a3,
#: the held torque τ, the total torque of the next plant evaluation, the increment to integrate (manifolds),
#: the reference q_d (coordinates), q̇_d, q̈_d, the plant's torque limits, viscous and Coulomb
#: coefficients, and, on vector spaces, q and the stage's q. Then the run's scalars, each in every entry
#: of its row (read at [row, 0]): friction smoothing (rad/s), the step h (s), the runaway limits of
#: :func:`state_bad` on |q̇| and |q|, and 1.0 when q lives in S (vector space) else 0.0.
(V, V2, V3, V4, A1, A2, A3, TAU, TOT, DQ, QD, VD, AD, LIMIT, VISCOUS, COULOMB, Q, QS,
 SMOOTHING, H, V_LIMIT, Q_LIMIT, VECTOR_SPACE) = range(23)
N_ROWS = 23
#: With a measurement model (S taller than N_ROWS): row CLOCK, a scalar, counts the half steps h/2 from the control
#: instant t_k to the current substep's start; the rows from SENSOR on are the run's sensor state X
#: (:data:`afcontrol.simulation.sensing.N_FIXED` + delay rows).
CLOCK, SENSOR = N_ROWS, N_ROWS + 1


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
def state_bad(q, v, v_limit, q_limit):
    """-1 if the state is fine; i if velocity i is non-finite or beyond ±v_limit; nv + j for position entry j."""
    for i in range(v.shape[0]):
        if not (abs(v[i]) <= v_limit):
            return i
    for j in range(q.shape[0]):
        if not (abs(q[j]) <= q_limit):
            return v.shape[0] + j
    return -1


@numba.njit(cache=True, inline="always")
def _next_torque(S, vrow, td, trow):  # pragma: no cover - compiled
    """S[TOT] = sat(S[TAU]) + td[trow] − τ_f(S[vrow]): the plant's total torque at the next evaluation."""
    smoothing = S[SMOOTHING, 0]
    for i in range(S.shape[1]):
        S[TOT, i] = joint_torque(S[TAU, i], td[trow, i], S[vrow, i], S[LIMIT, i], S[VISCOUS, i], S[COULOMB, i],
                                 smoothing)


@numba.njit(cache=True, inline="always")
def _actuator_torque(S, half):  # pragma: no cover - compiled
    """With a lagging actuator (a sensor state in S, ω_b > 0): the held torque S[TAU] = τ_a at ``half`` half steps
    past the current substep's start (:func:`~afcontrol.simulation.sensing.lag_into`); nothing otherwise."""
    if S.shape[0] > N_ROWS and S[SENSOR + se.OMEGA, 0] != 0.0:
        se.lag_into(S[SENSOR:], S[CLOCK, 0] + half, S[TAU])


@numba.njit(cache=True, inline="always")
def _clock_step(S):  # pragma: no cover - compiled
    """With a sensor state in S: the stage clock on by one step h (two half steps)."""
    if S.shape[0] > N_ROWS:
        S[CLOCK, 0] += 2.0


@numba.njit(cache=True)
def begin_period(tau, S, td, trow):  # pragma: no cover - compiled
    """Hold the controller's torque, S[TAU] = τ, and compute the first evaluation's total torque (at v).

    Returns:
        The index of the first non-finite entry of τ (then nothing else is
        done), or -1.
    """
    for i in range(tau.shape[0]):
        S[TAU, i] = tau[i]
        if not np.isfinite(tau[i]):
            return i
    _next_torque(S, V, td, trow)
    return -1


@numba.njit(cache=True)
def rk4_stage(stage, acc, S, td, trow):  # pragma: no cover - compiled
    """Classical RK4, after the plant's acceleration ``acc`` at stage 1, 2, 3 or 4 of a step of h = S[H] (s).

    Stage 1 (acc = a1 at (q, v)): v2 = v + h/2 a1, q2 = q + h/2 v; stage 2:
    v3 = v + h/2 a2, q3 = q + h/2 v2; stage 3: v4 = v + h a3, q4 = q + h v3
    (the stage's q in QS, or its increment in DQ); stage 4: q += h/6 (v + 2 v2 +
    2 v3 + v4) (or that increment in DQ), v += h/6 (a1 + 2 a2 + 2 a3 + a4).
    Then, if trow >= 0, the total torque of the next evaluation at the new
    stage velocity (stage 4: the new v). With a lagging actuator (a sensor
    state in S) the held torque is first moved to the actuator's at the next
    stage time: t_s + h/2 after stage 1, t_s + h after stage 3 (t_s the
    substep's start; stages 2 and 4 are followed by an evaluation at the
    same time as the stage before them).

    Args:
        stage: 1, 2, 3 or 4.
        acc: The plant's acceleration at this stage, (n,).
        S: State table, updated.
        td: Disturbance table, one row per stage time.
        trow: Row of τ_d for the next evaluation, or -1 for none.

    Returns:
        After stage 4 on a vector space, :func:`state_bad` of the new (q, v)
        with the limits in S; otherwise -1.
    """
    n = S.shape[1]
    h = S[H, 0]
    vs = S[VECTOR_SPACE, 0] != 0.0
    if stage == 4:
        c = h / 6.0
        for i in range(n):
            dq = c * (S[V, i] + 2.0 * S[V2, i] + 2.0 * S[V3, i] + S[V4, i])
            if vs:
                S[Q, i] += dq
            else:
                S[DQ, i] = dq
            S[V, i] += c * (S[A1, i] + 2.0 * S[A2, i] + 2.0 * S[A3, i] + acc[i])
        _clock_step(S)  # S[TAU] is already the actuator's torque at the new substep's start (stage 3)
        if trow >= 0:
            _next_torque(S, V, td, trow)
        return state_bad(S[Q], S[V], S[V_LIMIT, 0], S[Q_LIMIT, 0]) if vs else -1
    c = h if stage == 3 else 0.5 * h
    a_row, v_in, v_out = (A1, V, V2) if stage == 1 else ((A2, V2, V3) if stage == 2 else (A3, V3, V4))
    for i in range(n):
        S[a_row, i] = acc[i]
        S[v_out, i] = S[V, i] + c * acc[i]
        if vs:
            S[QS, i] = S[Q, i] + c * S[v_in, i]
        else:
            S[DQ, i] = c * S[v_in, i]
    if stage != 2:  # (stage 2's next evaluation is at stage 1's time)
        _actuator_torque(S, 2.0 if stage == 3 else 1.0)
    _next_torque(S, v_out, td, trow)
    return -1


@numba.njit(cache=True)
def euler_stage(acc, S, td, trow):  # pragma: no cover - compiled
    """Semi-implicit Euler after the plant's acceleration ``acc``: v += h a, then q += h v (or DQ = h v).

    Then, if trow >= 0, the total torque of the next evaluation at the new v
    (with a lagging actuator, on the actuator's torque at the new time).

    Returns:
        On a vector space, :func:`state_bad` of the new (q, v) with the limits
        in S (nothing else is done when it is >= 0); otherwise -1.
    """
    n = S.shape[1]
    h = S[H, 0]
    vs = S[VECTOR_SPACE, 0] != 0.0
    for i in range(n):
        S[V, i] += h * acc[i]
    if vs:
        for i in range(n):
            S[Q, i] += h * S[V, i]
        bad = state_bad(S[Q], S[V], S[V_LIMIT, 0], S[Q_LIMIT, 0])
        if bad >= 0:
            return bad
    else:
        for i in range(n):
            S[DQ, i] = h * S[V, i]
    _clock_step(S)
    if trow >= 0:
        _actuator_torque(S, 0.0)
        _next_torque(S, V, td, trow)
    return -1


@numba.njit(cache=True)
def log_step(log, row, t, q, acc, S, td, trow, diag):  # pragma: no cover - compiled
    """log[row] = [q, v, a, q_d, v_d, a_d, τ, τ_d, (f left as is), diag, t] (see the simulator's LOG).

    v, q_d, v_d, a_d and the held τ come from S, a = acc, τ_d = td[trow];
    q is given (n,) (joint coordinates).
    """
    n = S.shape[1]
    for i in range(n):
        log[row, i] = q[i]
        log[row, n + i] = S[V, i]
        log[row, 2 * n + i] = acc[i]
        log[row, 3 * n + i] = S[QD, i]
        log[row, 4 * n + i] = S[VD, i]
        log[row, 5 * n + i] = S[AD, i]
        log[row, 6 * n + i] = S[TAU, i]
        log[row, 7 * n + i] = td[trow, i]
    off = 9 * n
    for j in range(diag.shape[0]):
        log[row, off + j] = diag[j]
    log[row, off + diag.shape[0]] = t


# ------------------------------------------------------------------------------------ with a measurement model
# M (4, n): the reading, the velocity estimate, the command and the actuator's torque at t_k of the current step.


@numba.njit(cache=True)
def measure(k, kk, q, W, S, M):  # pragma: no cover - compiled
    """The reading M[0] and velocity estimate M[1] at control step k from the true (q, S[V]) and the noise W[kk]
    (:func:`~afcontrol.simulation.sensing.measure_into` on the sensor state in S).

    ``q``: the joint coordinates (n,) (a continuous joint's angle in (−π, π]).
    """
    se.measure_into(k, kk, q, S[V], W, S[SENSOR:], M[0], M[1])


@numba.njit(cache=True)
def log_sensing(log, row, M):  # pragma: no cover - compiled
    """log[row] = [q measured, v measured, τ commanded] (M[0], M[1], M[2])."""
    n = M.shape[1]
    for i in range(n):
        log[row, i] = M[0, i]
        log[row, n + i] = M[1, i]
        log[row, 2 * n + i] = M[2, i]


@numba.njit(cache=True)
def actuate(tau, S, M, n_sub, td, trow, log, row):  # pragma: no cover - compiled
    """The controller's τ (n,) of this step to the plant: command M[2] = τ, quantized and delayed, the actuator's
    torque at t_k in M[3] (:func:`~afcontrol.simulation.sensing.actuate_into` over periods of ``n_sub`` steps),
    the stage clock at t_k, :func:`begin_period` on that torque, and, if row >= 0, :func:`log_sensing` into
    ``log[row]`` (one call: a numba call costs about as much as this work).

    Returns:
        The index of the first non-finite entry of τ (then nothing else is done), or -1.
    """
    for i in range(tau.shape[0]):
        if not np.isfinite(tau[i]):
            return i
    se.actuate_into(tau, S[SENSOR:], n_sub, M[2], M[3])
    S[CLOCK, 0] = 0.0
    if row >= 0:
        log_sensing(log, row, M)
    return begin_period(M[3], S, td, trow)
