"""The compiled step: one numba call advances a tile of members over a block of control steps.

Every per-step operation is numba: the controller's own law on each member's
workspace (the law of :data:`afcontrol.controllers.laws.LAWS`), τ = h0 + M0 u (eq. 4) by
:func:`~afcontrol.simulation.aba.rnea_lanes` on the nominal tree, the plant torque
and :func:`~afcontrol.simulation.aba.aba_lanes` on the plants' trees, the
integrator, the checks and the logs. So one call of :func:`advance` runs a
whole block of control steps without returning to Python. It is the same
compiled function whatever the controller: the law, the ABA and the RNEA are
passed to it as function values (:class:`~afcontrol.function_value.FunctionValue`),
each compiled and cached on its own, once, and only when a run uses it (numba
would otherwise compile every callee a second time inside the step, and every
law into every batch). :func:`run_members` runs B members on it
(:func:`afcontrol.batch.simulate_batch`).

The members are split into tiles of at most :data:`TILE` (at least one tile
per thread, the tiles of equal size to one member); each tile is
advanced over a block of :data:`BLOCK` steps before the next: the adaptive
controller's weights of a tile (20 KB per member for the paper's 2-link grid)
then stay in the core's cache across the block instead of streaming through
it at every step. Tiles are independent, so ``threads`` > 1 advances them on
worker threads (the kernels release the GIL).

Each member's arithmetic is that of the single simulator's step (the same
order of operations; the same law and plant-torque kernels), with RNEA and
ABA in lanes instead of ``pin.rnea`` / ``pin.aba`` (agreeing to rounding,
tested) and f computed at each logged row instead of after the run. A
stopped member is skipped by the law and keeps its last τ, so its final
controller state is the single run's; its plant state goes on being
integrated (unused: its results end at its stop).

A single run of a registered controller (:func:`afcontrol.simulation.simulate`'s compiled loop) is a batch
of one on this same step (``single``): its leaves are the one-member ABA and RNEA of
:mod:`~afcontrol.simulation.aba_one` (the lanes ones cost 12 µs a call for one Panda, these 1.8 µs), it
advances a whole disturbance table (:data:`~afcontrol.simulation.stops.TABLE_STEPS` control steps) per call,
and its f is computed after the run, as the Python loop's is. The compiled entry point of :func:`advance` is
called directly (:meth:`Tile.prepare`), and the step, the plant step and every leaf are compiled without
numba's reference counting (``_nrt=False``: they allocate nothing, and the counts of the hundred arrays they
pass on cost about 1.5 µs a control step); so the Panda's computed-torque run takes about 6.5 µs a control
step, against 12.5 µs on the Python loop and 18 µs for a plain loop of Pinocchio calls.

With a measurement model (:mod:`afcontrol.simulation.sensing`, any member's
options not at their defaults) the law and the RNEA of eq. (4) run on each
member's measured state, and the plant gets the actuator's torque (the same
per-member functions as the single run's); an ideal member's measurement is
its state and its actuator torque its command, bit for bit.
"""

from __future__ import annotations

import mmap
from collections import namedtuple
import time
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np

from afcontrol.controllers.laws import law_rows
from afcontrol.function_value import FunctionValue
from afcontrol.simulation import lane_kernels as bk
from afcontrol.simulation import sensing as se
from afcontrol.simulation.aba import TreeModel
from afcontrol.simulation.aba_one import dynamics_functions
from afcontrol.simulation.members import BatchController
from afcontrol.simulation.precompile import leaves_alongside
from afcontrol.simulation.stops import POSITION_LIMIT, TABLE_STEPS, divergence_message, torque_message

#: The step's kernels, passed to :func:`_plant_step` as function values (each compiled on its own, once).
Kernels = namedtuple("Kernels", ["hold", "plant_torque", "applied_torque", "rk4_stage", "rk4_update", "euler_update",
                                 "log_rows", "measure", "actuate", "lag", "log_sensing"])

#: The :class:`Kernels` a cold batch compiles in its own process; the helper process of
#: :mod:`~afcontrol.simulation.precompile` compiles the other leaves meanwhile (so that the two take about as long).
LOCAL_KERNELS = ("measure", "actuate")


def local_kernels(single: bool) -> tuple:
    """:data:`LOCAL_KERNELS` for a batch; none for a single run, whose helper compiles the cheaper one-member ABA
    and RNEA and so also these (and the ABA at rows of f after the run, :func:`~afcontrol.simulation.leaves.compile_leaves`)
    while the run compiles its law, step and plant step."""
    return () if single else LOCAL_KERNELS

#: Most members per tile.
TILE = 64

#: Control steps per call of an advance kernel in a batch (a single run's: :data:`TABLE_STEPS`).
BLOCK = 256

#: Indices of the active-member mask and of the drive rows W, C in a tile's state tuple S (see :func:`advance`).
_ACTIVE, _W, _C = 17, 20, 21

# Stop codes in ST[b, 2]: why member b stopped.
RUNNING, TORQUE_STOP, DIVERGED_STOP = -1, 0, 1


@numba.njit(cache=True, nogil=True, inline="always")
def _stop(b, row, k, code, joint, value, ST):  # pragma: no cover - compiled
    """Record member b's stop: ST[0][b] = [row, steps done, code, joint], ST[1][b] = the value at fault."""
    STI, STV = ST
    STI[b, 0] = row
    STI[b, 1] = k
    STI[b, 2] = code
    STI[b, 3] = joint
    STV[b] = value


@numba.njit(cache=True, nogil=True, no_cpython_wrapper=True, _nrt=False)
def _plant_step(k, kk, row, table, cfg, S, P, T, N, L, ST, SE, QI, VI, aba, rnea, K):  # pragma: no cover - compiled
    """Everything of control step k after the law: τ, the hold, the plant over n_sub steps, logs, checks.

    QI, VI: the state the controller saw (the measured one with sensing, else Q, V); aba, rnea: function values
    of :func:`~afcontrol.simulation.aba.aba_lanes` and :func:`~afcontrol.simulation.aba.rnea_lanes`.
    Returns (row, active members). See :func:`advance` for the arguments.
    """
    n_sub, log_every, rk4 = int(cfg[0]), int(cfg[1]), cfg[2] == 1.0
    sensing, lag, log_f = cfg[6] == 1.0, cfg[7] == 1.0, cfg[8] == 1.0
    XB, _, _, _, TC, TA, LQM, LVM, LTC = SE
    h, v_limit, q_limit = cfg[3], cfg[4], cfg[5]
    hh = 0.5 * h
    Q, V, DIAG, U, TAU, TAUH, A1, A2, A3, A4, V2, V3, V4, QS, TT, APP, FA, active, bad, VR, W, C = S
    PP, SM, didx = P
    LQ, LV, LA, LTAU, LTD, LDIAG, LF = L
    B, n = Q.shape
    # τ = rnea0(q, c q̇, u) + w = h0 + M0 u (eq. 4; c = 1, w = 0) or g0 + w (c = 0, u = 0);
    # a stopped member keeps its last τ (its law is skipped too)
    for b in range(B):
        for i in range(n):
            VR[b, i] = C[b, i] * VI[b, i]
    rnea(QI, VR, U, TAU, *N)
    for b in range(B):
        for i in range(n):
            TAU[b, i] = TAU[b, i] + W[b, i] if active[b] else TAUH[b, i]
    if K.hold(TAU, TAUH, active, bad):
        for b in range(B):
            if bad[b] >= 0:
                _stop(b, row, k, TORQUE_STOP, bad[b], TAU[b, bad[b]], ST)
                active[b] = False
        if not active.any():
            return row, 0
    TP = TAUH  # the torque the plant gets (before its limit): the held command, or the actuator's
    if sensing:
        K.actuate(TAUH, XB, n_sub, TC, TA, active)
        TP = TA
    for s in range(n_sub):
        ts = table[kk, s]
        if lag and s > 0 and not rk4:  # RK4 set it at its last stage
            K.lag(XB, 2 * s, TA)
        K.plant_torque(TP, ts[0], didx, V, PP, SM, TT)
        aba(Q, V, TT, A1, *T)
        if s == 0 and k % log_every == 0:
            K.log_rows(row, Q, V, A1, TP, ts[0], didx, DIAG, LQ, LV, LA, LTAU, LTD, LDIAG)
            if sensing:
                K.log_sensing(row, QI, VI, TC, LQM, LVM, LTC)
            if log_f:  # f = q̈ − ABA0(q, q̇, sat(τ) + τ_d)   (eq. 6)
                K.applied_torque(TP, ts[0], didx, PP, APP)
                aba(Q, V, APP, FA, *N)
                for b in range(B):
                    for i in range(n):
                        LF[b, row, i] = A1[b, i] - FA[b, i]
            row += 1
        if rk4:
            if lag:  # the actuator's torque at t_k + (s + 1/2) h
                K.lag(XB, 2 * s + 1, TA)
            K.rk4_stage(Q, V, A1, V, hh, hh, QS, V2, TP, ts[1], didx, PP, SM, TT)
            aba(QS, V2, TT, A2, *T)
            K.rk4_stage(Q, V, A2, V2, hh, hh, QS, V3, TP, ts[1], didx, PP, SM, TT)
            aba(QS, V3, TT, A3, *T)
            if lag:  # ... at t_k + (s + 1) h
                K.lag(XB, 2 * s + 2, TA)
            K.rk4_stage(Q, V, A3, V3, h, h, QS, V4, TP, ts[2], didx, PP, SM, TT)
            aba(QS, V4, TT, A4, *T)
            count = K.rk4_update(Q, V, V2, V3, V4, A1, A2, A3, A4, h, v_limit, q_limit, active, bad)
            check = s == n_sub - 1
        else:
            count = K.euler_update(Q, V, A1, h, v_limit, q_limit, active, bad)
            check = True
        if count and check:
            for b in range(B):
                if bad[b] >= 0:
                    i = bad[b]
                    _stop(b, row, k + 1, DIVERGED_STOP, i, V[b, i] if i < n else np.nan, ST)
                    active[b] = False
    return row, int(active.sum())


@numba.njit(cache=True, nogil=True, no_cfunc_wrapper=True, _nrt=False)
def advance(k0, k1, row, REF, table, cfg, S, P, T, N, L, ST, law, SE, F):  # pragma: no cover - compiled
    """Control steps k0 .. k1 − 1 of a tile, whatever its controllers' law; returns (row, next step).

    REF (k1 − k0, 3, n): q_d, q̇_d, q̈_d at each step; table: the disturbance
    table of :meth:`~afcontrol.batch.PlantBatch.disturbance_table`, row kk =
    k − k0; cfg: [n_sub, log_every, rk4 (1) or Euler (0: "euler", and "implicit" on trees of M + h B),
    h, runaway velocity, q limit, sensing (1/0), actuator lag (1/0), f logged here (1) or left to the caller (0)];
    S: the tile's state and scratch (Q, V, DIAG, U, τ, held τ, 4 accelerations,
    3 stage velocities, stage q, plant torque, applied torque, ABA0, active,
    bad, c ⊙ q̇, W, C); P: plant constants (PP, smoothing, disturbance index); T, N:
    the plants' and the nominal tree arrays (:attr:`TreeModel.arrays`); L:
    the tile's logs (q, q̇, q̈, τ, τ_d, diagnostics, f); ST: stop records,
    (B, 4) [row, steps done, code, joint] (code −1: running) and (B,) the
    faulty value; law: (stacked workspaces, layout) of
    :attr:`BatchController.law`; SE: the sensing arrays (sensor states X (B, rows, n),
    noise W (B, k1 − k0, 2, n), measured q and q̇, command, actuator torque (B, n),
    their logs (B, K, n); placeholders without sensing); F: function values of
    :meth:`Tile.kernels`: (the controllers' law, :func:`~afcontrol.simulation.aba.aba_lanes`,
    :func:`~afcontrol.simulation.aba.rnea_lanes`, :func:`_plant_step`, :class:`Kernels`). Stops early when no
    member is active.

    One kernel for every registered law: the law comes in F, compiled on its
    own, so this step is compiled and cached once. Every other callee comes in
    F too (:func:`_plant_step` and the :class:`Kernels` it calls): numba links a
    directly called function's code into its caller and optimizes and emits it
    again there, at every level, so as function values each is compiled once
    (the step's cold compile: 17.5 s of CPU inlined, 7.4 s so).
    """
    WS, layout = law
    law_fn, aba, rnea, plant_step, K = F
    Q, V, DIAG, U = S[0], S[1], S[2], S[3]
    W, C = S[_W], S[_C]
    sensing = cfg[6] == 1.0
    XB, WB, QM, VM = SE[0], SE[1], SE[2], SE[3]
    QI, VI = (QM, VM) if sensing else (Q, V)  # what the controller sees
    for k in range(k0, k1):
        ref = REF[k - k0]
        if sensing:
            K.measure(k, k - k0, Q, V, WB, XB, QM, VM, S[_ACTIVE])
        law_rows(law_fn, QI, VI, ref, WS, layout, S[_ACTIVE], DIAG, U, W, C)
        row, alive = plant_step(k, k - k0, row, table, cfg, S, P, T, N, L, ST, SE, QI, VI, aba, rnea, K)
        if alive == 0:
            return row, k + 1
    return row, k1


def leaf_functions(tile, table) -> tuple:
    """The leaves of a tile's step, declared (not compiled): ABA and RNEA (:func:`dynamics_functions`), and the
    :class:`Kernels`.

    ``tile``: a :class:`Tile` (its arrays give the types); ``table``: a disturbance table. The helper process of
    :mod:`~afcontrol.simulation.precompile` (:mod:`afcontrol.simulation.leaves`) compiles the same declarations
    for a tile of its own.
    """
    S, P, L, SE = tile.S, tile.P, tile.L, tile.SE
    Q, V, TAU, TAUH, active, bad = S[0], S[1], S[4], S[5], S[_ACTIVE], S[_ACTIVE + 1]
    PP, SM, didx = P
    TD = table[0, 0][0]
    XB, WB, QM, VM, TC, TA, LQM, LVM, LTC = SE
    none, count = numba.types.none, numba.types.int64
    aba_fn, rnea_fn = dynamics_functions(tile.single)
    aba = FunctionValue(aba_fn, Q, Q, Q, Q, *tile.tree.arrays, restype=none)
    rnea = FunctionValue(rnea_fn, Q, Q, Q, Q, *tile.tree.arrays, restype=none)
    K = Kernels(
        FunctionValue(bk.hold_torque, TAU, TAUH, active, bad, restype=count),
        FunctionValue(bk.plant_torque, TAU, TD, didx, V, PP, SM, TAU, restype=none),
        FunctionValue(bk.applied_torque, TAU, TD, didx, PP, TAU, restype=none),
        FunctionValue(bk.rk4_stage, Q, V, Q, V, 0.5, 0.5, Q, V, TAU, TD, didx, PP, SM, TAU, restype=none),
        FunctionValue(bk.rk4_update, Q, V, V, V, V, Q, Q, Q, Q, 0.5, 0.5, 0.5, active, bad, restype=count),
        FunctionValue(bk.euler_update_rows, Q, V, Q, 0.5, 0.5, 0.5, active, bad, restype=count),
        FunctionValue(bk.log_rows, 0, Q, V, Q, TAU, TD, didx, S[2], *L[:6], restype=none),
        FunctionValue(se.measure_rows, 0, 0, Q, V, WB, XB, QM, VM, active, restype=none),
        FunctionValue(se.actuate_rows, TAUH, XB, 0, TC, TA, active, restype=none),
        FunctionValue(se.lag_rows, XB, 0, TA, restype=none),
        FunctionValue(se.log_sensing_rows, 0, QM, VM, TC, LQM, LVM, LTC, restype=none))
    return aba, rnea, K


#: (the law, one member or more, :func:`structure` of advance's arguments) -> (F, advance's compiled entry point).
_PREPARED: dict = {}


def structure(x):
    """What numba's type of ``x`` depends on, read cheaply: an array's ndim, dtype, contiguity (its layout),
    writeability and alignment; a tuple's elements; anything else its Python type."""
    if isinstance(x, np.ndarray):
        f = x.flags
        return x.ndim, x.dtype.str, f.c_contiguous, f.f_contiguous, f.writeable, f.aligned
    if isinstance(x, tuple):
        return tuple(structure(e) for e in x)
    return type(x)


class Tile:
    """Members b0 .. b1 − 1 of a batch: their stacked workspaces, trees, state and logs (views)."""

    def __init__(self, b0, b1, robot, controllers, pb, tree, nominal, Q, V, logs, LDIAG, sensors, block=BLOCK,
                 single=False):
        self.b0, self.b1 = b0, b1
        self.single = single  # a single run's tile: the one-member ABA and RNEA (dynamics_functions)
        B, n = b1 - b0, robot.nv
        self.ctrl = ctrl = BatchController(controllers[b0:b1], robot)
        self.tree = tree.select(b0, b1)
        self.nominal = nominal.select(0, B)
        sl = slice(b0, b1)
        scratch = tuple(np.zeros((B, n)) for _ in range(12))  # held τ, A1-A4, V2-V4, QS, TT, APP, FA
        self.active = np.ones(B, dtype=np.bool_)
        self.S = (Q[sl], V[sl], ctrl.DIAG, ctrl.U, ctrl.TAU, *scratch, self.active, np.zeros(B, dtype=np.int64),
                  np.zeros((B, n)), ctrl.W, ctrl.C)
        self.P = (np.ascontiguousarray(pb.PP[:, sl]), pb.SMOOTH[sl].copy(), pb.didx[sl].copy())
        self.L = (*(logs[k][sl] for k in ("q", "v", "a", "tau", "tau_d")), LDIAG[sl], logs["f"][sl])
        self.ST = (np.full((B, 4), RUNNING, dtype=np.int64), np.zeros(B))
        self.law = ctrl.law
        self.F = None
        self._advance = advance  # then the compiled entry point of :meth:`prepare`
        self.row, self.done = 0, False
        self.sensors = sensors
        if sensors is None:  # placeholders of the compiled step's types
            self.noises = []
            self.SE = (np.zeros((B, se.N_FIXED, n)), np.zeros((B, 1, 2, n)), *(np.zeros((B, n)) for _ in range(4)),
                       *(np.zeros((B, 1, n)) for _ in range(3)))
        else:
            X, noises = sensors
            self.noises = noises[b0:b1]
            self.SE = (X[sl], np.zeros((B, block, 2, n)), *(np.zeros((B, n)) for _ in range(4)),
                       *(logs[k][sl] for k in ("q_measured", "v_measured", "tau_cmd")))

    def kernels(self, table) -> tuple:
        """F of :func:`advance` for this tile (``table``: a disturbance table of the run's shape, for its type).

        Compiles the law and :func:`_plant_step` (or loads them from numba's cache); the leaves (ABA, RNEA and
        the :class:`Kernels`) are declared, compiled at the first call of :func:`advance` unless
        :mod:`~afcontrol.simulation.precompile`'s helper process has cached them by then.
        """
        if self.F is None:
            row = self.S[0][0]
            law = FunctionValue(self.ctrl.function, row, row, row, row, row, row)
            aba, rnea, K = leaf_functions(self, table)
            for name in local_kernels(self.single):  # compiled here (the helper compiles the other leaves meanwhile)
                getattr(K, name).__wrapper_address__()
            Q, V = self.S[0], self.S[1]
            step = FunctionValue(_plant_step, 0, 0, 0, table, np.zeros(9), self.S, self.P, self.tree.arrays,
                                 self.nominal.arrays, self.L, self.ST, self.SE, Q, V, aba, rnea, K)
            self.F = (law, aba, rnea, step, K)
        return self.F

    def prepare(self, REF, table, cfg) -> None:
        """Compile :func:`advance` for this tile's types (or load it), before its leaves exist; :meth:`run` then
        calls that compiled version directly.

        numba's dispatcher would type every argument again at each call (for the function values in F about
        0.6 ms a call, 3 µs a control step of a single run; the entry point takes 0.09 ms). Typing the
        arguments and making the function values takes about 20 ms, so what a tile of this law and these
        argument structures (:func:`structure`) was given is kept in :data:`_PREPARED` for the next.
        """
        args = (0, 1, 0, REF, table, cfg, self.S, self.P, self.tree.arrays, self.nominal.arrays, self.L, self.ST,
                self.law, self.SE)
        key = (self.ctrl.function, self.single, structure(args))
        if key not in _PREPARED:
            F = self.kernels(table)
            types = tuple(numba.typeof(a) for a in (*args, F))
            advance.compile(types)
            _PREPARED[key] = (F, advance.overloads[types].entry_point)
        self.F, self._advance = _PREPARED[key]
        # the entry point does not check its arguments (a wrong layout would be read as this one): run() does
        self._block_types = numba.typeof(REF), numba.typeof(table)

    def run(self, k0, k1, REF, table, cfg) -> None:
        if self.done:
            return
        if (numba.typeof(REF), numba.typeof(table)) != self._block_types:
            raise TypeError(f"the compiled step was prepared for {self._block_types}, given "
                            f"{(numba.typeof(REF), numba.typeof(table))}")
        WB = self.SE[1]
        for j, noise in enumerate(self.noises):  # each member's draws, in the single run's order
            noise.block(k1 - k0, WB[j])
        self.row, k_next = self._advance(k0, k1, self.row, REF, table, cfg, self.S, self.P, self.tree.arrays,
                                         self.nominal.arrays, self.L, self.ST, self.law, self.SE, self.kernels(table))
        self.done = k_next < k1 or not self.active.any()


def run_lanes(robot, plants, controllers, trajectory, timing, pb, Q, V, logs, LDIAG, t_log, LR, integrator,
              runaway_velocity, threads, progress, q_limit, sensors=None, single=False):
    """Advance the whole batch on the lanes route; returns (tiles, rows logged, wall time).

    ``sensors``: None (ideal), or (X (B, rows, n) sensor states, B noise sources) of the members.
    ``single``: a single run (one member): the one-member ABA and RNEA, one call of the step per disturbance
    table, and f not logged (``logs["f"]`` a one-row placeholder; computed after the run, as the Python loop does); a batch's numbers
    never depend on its tiles, so a batch's tiles of one keep the lanes ABA.

    The controllers were checked over the whole batch (:func:`~afcontrol.simulation.members.check_controllers`).

    The logs, Q and V are filled in place; each tile's ST holds its members' stop records.
    """
    B, n = len(plants), robot.nv
    h, dtc, n_sub, N = timing.dt_sim, timing.dt_control, timing.substeps, timing.control_steps
    count = max(-(-B // TILE), min(threads, B))  # at least one tile per thread, tiles of equal size
    size = -(-B // count)
    nominal = TreeModel(robot.model, [robot.model] * size)
    # "implicit" is the Euler step on the plants' M + h B: their trees with the armature raised by h b
    tree = pb.tree.damped(h, pb.PP[1]) if integrator == "implicit" else pb.tree
    per_call = TABLE_STEPS if single else BLOCK  # one member: no other tile's data to keep in the caches
    tiles = [Tile(b0, min(b0 + size, B), robot, controllers, pb, tree, nominal, Q, V, logs, LDIAG, sensors, per_call,
                  single) for b0 in range(0, B, size)]
    lag = sensors is not None and bool((sensors[0][:, se.OMEGA, 0] != 0.0).any())
    cfg = np.array([n_sub, timing.log_every, 1.0 if integrator == "rk4" else 0.0, h, runaway_velocity, q_limit,
                    1.0 if sensors is not None else 0.0, 1.0 if lag else 0.0, 0.0 if single else 1.0])
    with leaves_alongside(single):  # from a cold cache: the leaves on a second core, the rest here
        for t in tiles:
            t.prepare(np.zeros((1, 3, n)), pb.disturbance_table(0.0, 1, n_sub, h), cfg)
    pool = ThreadPoolExecutor(threads) if threads > 1 and len(tiles) > 1 else None
    start = time.perf_counter()
    bar, k0 = None, 0
    try:
        table, c0 = None, 0
        while k0 < N and not all(t.done for t in tiles):
            if k0 % TABLE_STEPS == 0:  # the single simulator's disturbance tables: the same stage times, bit for bit
                table, c0 = pb.disturbance_table(k0 * dtc, min(TABLE_STEPS, N - k0), n_sub, h), k0
            k1 = min(N, k0 + per_call, c0 + TABLE_STEPS)
            REF = np.stack(trajectory.sample(np.arange(k0, k1) * dtc), axis=1)  # (k1 − k0, 3, n): evaluate_into's
            logged = np.arange(k0, k1)
            logged = logged[logged % timing.log_every == 0]
            r0 = timing.logged_before(k0)
            t_log[r0:r0 + logged.size] = logged * dtc
            for j, key in enumerate(("q_d", "v_d", "a_d")):
                LR[key][r0:r0 + logged.size] = REF[logged - k0, j]
            block = table[k0 - c0:]
            if pool is None:
                for t in tiles:
                    t.run(k0, k1, REF, block, cfg)
            else:
                list(pool.map(lambda t: t.run(k0, k1, REF, block, cfg), tiles))
            first, k0 = k0 == 0, k1
            if first and k0 < N:  # decide once, from the first block, whether the run deserves a bar
                elapsed = time.perf_counter() - start
                if progress is True or (progress and elapsed / k0 * N > 3.0):
                    from tqdm import tqdm

                    bar = tqdm(total=N, initial=k0, unit="step", desc=f"simulating x{B}", leave=False,
                               mininterval=0.5)
            elif bar is not None:
                bar.update(k0 - bar.n)
    finally:
        if pool is not None:
            pool.shutdown()
        if bar is not None:
            bar.close()
    return tiles, max(t.row for t in tiles), time.perf_counter() - start


def prefaulted_zeros(shape) -> np.ndarray:
    """``np.zeros(shape)`` (float64) whose memory is mapped at once (``mmap`` with ``MAP_POPULATE``, Linux).

    A fresh array's pages are otherwise mapped one fault at a time as they are
    first written; in a virtual machine each fault is a trap to the
    hypervisor, about 12 µs per 4 KB page here, and the batch's logs are
    written once, row by row: populating them in one call is 6-8x cheaper.
    Small arrays, and systems without ``MAP_POPULATE``, get plain ``np.zeros``.
    """
    size = int(np.prod(shape)) * 8
    populate = getattr(mmap, "MAP_POPULATE", None)
    if populate is None or size < (1 << 20):
        return np.zeros(shape)
    buf = mmap.mmap(-1, size, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | populate)
    return np.frombuffer(buf, dtype=np.float64).reshape(shape)  # anonymous pages are zero


def run_members(robot, plants, controllers, trajectory, timing, pb, Q, V, integrator, runaway_velocity, threads,
                progress, sensings=None, single=False):
    """Run B members (checked, :func:`~afcontrol.simulation.members.check_controllers`) on the compiled step.

    Args:
        robot, plants, controllers, trajectory, timing: As
            :func:`~afcontrol.batch.simulate_batch` (the controllers are
            reset, and hold their final state afterwards).
        pb: The members' :class:`~afcontrol.simulation.plants.PlantBatch`.
        Q, V: Initial coordinates and velocities (B, n), advanced in place.
        integrator, runaway_velocity, threads, progress: As ``simulate_batch``.
        sensings: None, or B checked :class:`~afcontrol.simulation.sensing.Sensing` or None (ideal members).
        single: A single run (B = 1, :func:`~afcontrol.simulation.simulate`'s compiled loop), see
            :func:`run_lanes`.

    Returns:
        (t (K,), {q_d, v_d, a_d: (K, n)}, {q, v, a, tau, tau_d, f: (B, K, n)} (f (B, 1, n), unused, for a single
        run; with sensing also q_measured,
        v_measured and tau_cmd; tau is then the actuator's torque), diagnostics (B, K, D),
        rows logged per member (B,), control steps done (B,), B messages, wall time (s)).
    """
    B, n = Q.shape
    dtc, N = timing.dt_control, timing.control_steps
    K = timing.logged_before(N)
    names = robot.joint_names
    D = len(controllers[0].diag)
    # logs: member-major, so that each member's result arrays are views of contiguous rows (fresh memory is
    # expensive: first-touch page faults; the logs are written once and never copied)
    t_log = np.zeros(K)
    LR = {k: np.zeros((K, n)) for k in ("q_d", "v_d", "a_d")}
    sensors = None
    if sensings is not None and any(s is not None for s in sensings):
        ideal = se.Sensing(n)
        members = [ideal if s is None else s for s in sensings]
        height = se.N_FIXED + max(s.delay for s in members)
        sensors = (np.ascontiguousarray(np.stack([s.state(dtc, timing.dt_sim, V[b], height)
                                                  for b, s in enumerate(members)])),
                   [s.noise() for s in members])
    keys = ("q", "v", "a", "tau", "tau_d", "f") + (("q_measured", "v_measured", "tau_cmd") if sensors else ())
    # a single run's f is computed after the run (run_lanes): its log is a one-row placeholder of the step's type
    LM = {k: prefaulted_zeros((B, 1 if single and k == "f" else K, n)) for k in keys}
    LDIAG = prefaulted_zeros((B, K, D))
    rows = np.full(B, -1)
    k_done = np.full(B, N)
    messages = ["completed"] * B
    tiles, row, wall = run_lanes(robot, plants, controllers, trajectory, timing, pb, Q, V, LM, LDIAG, t_log, LR,
                                 integrator, runaway_velocity, threads, progress, POSITION_LIMIT, sensors, single)
    for tile in tiles:
        tile.ctrl.write_back()
        STI, STV = tile.ST
        for j in np.flatnonzero(STI[:, 2] >= 0):
            b = tile.b0 + j
            rows[b], k_done[b] = STI[j, 0], STI[j, 1]
            messages[b] = _message(STI[j, 2], STI[j, 3], STV[j], STI[j, 1], dtc, names, n, runaway_velocity)
    rows[rows < 0] = row
    return t_log, LR, LM, LDIAG, rows, k_done, messages, wall


def _message(code, joint, value, k_done, dtc, names, n, runaway_velocity) -> str:
    """The single simulator's message for a member stopped after ``k_done`` control steps with ``code``
    (TORQUE_STOP: non-finite torque on ``joint``; DIVERGED_STOP: ``joint`` < n its velocity ``value``, else
    position ``joint`` − n; see :mod:`afcontrol.simulation.fused`)."""
    t = k_done * dtc
    if code == TORQUE_STOP:
        return torque_message(t, names[joint])
    if joint < n:
        return divergence_message(t, names[joint], value, runaway_velocity)
    return divergence_message(t, names[min(joint - n, n - 1)])
