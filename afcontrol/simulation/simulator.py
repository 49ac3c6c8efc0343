"""Fixed-step simulation of a controlled arm with an explicit zero-order hold.

The plant is integrated at ``dt_sim`` (RK4, semi-implicit Euler, or
semi-implicit Euler with the joint damping implicit, chosen by "auto" when the
damping is stiff: :mod:`afcontrol.simulation.damping`); the controller runs
every ``dt_control`` (an integer multiple of ``dt_sim``) and its torque is
held in between. The disturbance is evaluated at the
integrator's stage times. An optional measurement and actuation model
(:mod:`afcontrol.simulation.sensing`) sits between the plant and the
controller: encoder readings, a velocity estimate, delay and an actuator lag.
The run returns a :class:`Result`; a non-finite or
runaway state stops it with a message, keeping what was computed.

Each plant evaluation is one ``pin.aba`` call on the plant's own model and
data plus one numba kernel (:mod:`afcontrol.simulation.kernels`) that takes
the acceleration, advances the integrator and leaves the plant's total torque
sat(τ) + τ_d − τ_f(q̇) for the next evaluation.
"""

from __future__ import annotations

import math
import numbers
import platform
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from afcontrol.controllers.laws import law_code
from afcontrol.errors import SimulationError
from afcontrol.model.mimic import forward_dynamics, has_mimic, mimic_aba
from afcontrol.simulation import kernels as sk
from afcontrol.simulation import sensing as se
from afcontrol.simulation.aba import TreeModel
from afcontrol.simulation.aba_one import aba_at_rows
from afcontrol.simulation.damping import (check_integrator, damped_model, resolve_integrator, stiff_joints_note,
                                          stiffness, time_constants, with_cause)
from afcontrol.simulation.fused import run_members
from afcontrol.simulation.kernels import begin_period, euler_stage, log_step, rk4_stage, state_bad
from afcontrol.simulation.plants import PlantBatch
from afcontrol.simulation.result import JOINT_FIELDS, LOG_BUDGET, Result, _bytes  # peak memory: about 2 × LOG_BUDGET
from afcontrol.simulation.stops import (POSITION_LIMIT, TABLE_STEPS, disturbance_table, divergence_message,
                                        torque_message)


#: Integration steps one run may take (about a day at 1e5 steps/s); a longer run is refused.
MAX_STEPS = 10**10


def _is_real(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _is_finite(x) -> bool:
    """A real number that is finite as a float (a Python int beyond the float range is not)."""
    try:
        return _is_real(x) and math.isfinite(x)
    except OverflowError:
        return False


@dataclass(frozen=True)
class Timing:
    """Timing of a run.

    Attributes:
        duration: Simulated time T (s), > 0.
        dt_sim: Integration step (s), > 0.
        dt_control: Control period (s), an integer multiple of dt_sim.
        log_every: Record every k-th control step (k >= 1).
    """

    duration: float
    dt_sim: float
    dt_control: float | None = None
    log_every: int = 1

    def __post_init__(self):
        for name in ("duration", "dt_sim"):
            x = getattr(self, name)
            if not (_is_finite(x) and x > 0):
                raise SimulationError(f"{name} must be a positive number of seconds, got {x!r}")
        dtc = self.dt_sim if self.dt_control is None else self.dt_control
        if not (_is_finite(dtc) and dtc > 0):
            raise SimulationError(f"dt_control must be a positive number of seconds, got {dtc!r}")
        ratio = dtc / self.dt_sim
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise SimulationError(f"dt_control = {dtc:g} s must be an integer multiple of dt_sim = {self.dt_sim:g} s "
                                  f"(ratio {ratio:.6g})")
        object.__setattr__(self, "dt_control", float(dtc))
        if isinstance(self.log_every, bool) or not isinstance(self.log_every, (int, np.integer)) or self.log_every < 1:
            raise SimulationError(f"log_every must be an integer >= 1, got {self.log_every!r}")
        steps = self.duration / dtc
        if not (steps * round(ratio) <= MAX_STEPS):
            raise SimulationError(f"duration = {self.duration:g} s at dt_sim = {self.dt_sim:g} s is "
                                  f"{steps * round(ratio):.3g} integration steps, more than the {MAX_STEPS:.0e} a run "
                                  f"may take (about a day at 1e5 steps/s); shorten the duration or raise dt_sim")
        # relative 1e-9, like the ratio check: float error is ~1e-16, and 1e-6 let a whole period slip past 1e6 steps
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            raise SimulationError(f"duration = {self.duration!r} s must be a whole number of control periods "
                                  f"dt_control = {dtc:g} s")

    @property
    def substeps(self) -> int:
        """Integration steps per control period."""
        return int(round(self.dt_control / self.dt_sim))

    @property
    def control_steps(self) -> int:
        """Number of controller calls, duration / dt_control."""
        return int(round(self.duration / self.dt_control))

    def logged_before(self, k: int) -> int:
        """Rows logged by control steps 0 .. k − 1 (every ``log_every``-th step, from step 0)."""
        return -(-k // self.log_every)

    def check_log(self, values_per_row: int, budget: int = LOG_BUDGET) -> int:
        """Bytes of a log of every logged row × ``values_per_row`` float64; raise beyond ``budget`` bytes.

        Raises:
            SimulationError: With the estimate and the fix (a larger ``log_every``, a shorter run).
        """
        N = self.control_steps
        rows = self.logged_before(N)
        need = rows * values_per_row * 8
        if need > budget:
            fit = max(budget // (values_per_row * 8), 1)
            every = -(-N // fit)
            raise SimulationError(
                f"the log of this run would take {_bytes(need)} ({rows} rows of {values_per_row} numbers), more "
                f"than the {_bytes(budget)} allowed; log every k-th control step with log_every >= {every}, or "
                f"shorten the run (duration = {self.duration:g} s at dt_control = {self.dt_control:g} s)")
        return need


def simulate(robot, plant, controller, trajectory, timing: Timing, *, q0=None, v0=None, integrator: str = "auto",
             runaway_velocity: float = 1e4, progress="auto", callback=None, callback_every: int = 0,
             metadata: dict | None = None, log_budget: int = LOG_BUDGET, sensing=None, step: str = "auto") -> Result:
    """Run one tracking simulation.

    Three stages: :func:`_prepare` (checks, initial state), a step loop and
    :func:`_finish` (the Result). Two step loops: :func:`_compiled_loop`, the
    batch's compiled step (:mod:`afcontrol.simulation.fused`) for a batch of
    one, with the one-member ABA and RNEA of :mod:`afcontrol.simulation.aba_one`
    (the whole run in numba: a registered controller's law, the plant, the
    integrator, the logs), and :func:`_python_loop` (Pinocchio's ABA, the
    controller's ``compute``: any controller, registered or written in Python,
    and every robot and plant). ``step="auto"`` takes the compiled loop
    whenever :func:`compiled_refusal` finds nothing it cannot run; the two agree
    to rounding (``tests/test_single_compiled.py``: 1e-9 with every controller and option). Rounding is all
    they differ by, but a quantized measurement (``sensing``'s encoders) can turn a rounding difference at a
    quantization step's edge into a different reading and so a slightly different run: with sensing, pass
    ``step`` explicitly where runs must match bit for bit (``metadata["step"]`` records the loop that ran).

    Args:
        robot: Nominal :class:`~afcontrol.model.RobotModel` (for the reference
            configuration and the lumped uncertainty f; the controller has its own).
        plant: :class:`~afcontrol.plant.Plant` (the truth).
        controller: A :class:`~afcontrol.controllers.Controller` on ``robot``.
        trajectory: A :class:`~afcontrol.trajectories.Trajectory` with n = robot.nv.
        timing: :class:`Timing`.
        q0: Initial joint coordinates (nv,), rad; default: the reference at t = 0.
        v0: Initial velocity (nv,); default: zero.
        integrator: "auto" (default: "rk4", or "implicit" where the joint damping is stiff for dt_sim),
            "rk4", "euler" (semi-implicit) or "implicit" (semi-implicit Euler with the damping implicit);
            see :mod:`afcontrol.simulation.damping`.
        runaway_velocity: |q̇| (rad/s) beyond which the run is declared diverged.
        progress: True, False or "auto" (a tqdm bar when the run takes more than ~3 s).
        callback: Optional ``callback(t, q_config, q_d_config)`` called every
            ``callback_every`` control steps (for live viewers; it must not
            change the arrays).
        metadata: Extra JSON-able metadata stored in the result.
        log_budget: Bytes the log may take (:meth:`Timing.check_log`); a larger run is refused before it starts.
        sensing: Optional :class:`~afcontrol.simulation.sensing.Sensing`: the controller sees the
            measured state and the plant gets the actuator's torque. None, or every option at its
            default: the ideal run (exact state, exact torque).
        step: The step loop (:data:`STEPS`): "auto" (default: "compiled" unless
            :func:`compiled_refusal` names a reason, then "python"), "compiled" (refused with that
            reason) or "python". The result's ``metadata["step"]`` says which ran.

    Returns:
        A :class:`Result`; ``success`` is False if the run diverged.

    Raises:
        SimulationError: Inconsistent inputs, or a log beyond ``log_budget``.
    """
    if step not in STEPS:
        raise SimulationError(f"step must be one of {', '.join(map(repr, STEPS))}, got {step!r}")
    run = _prepare(robot, plant, controller, trajectory, timing, q0, v0, integrator, runaway_velocity, log_budget,
                   sensing)
    plants, refusal = _compiled_plan(run.robot, run.plant, run.controller, callback) if step != "python" \
        else (None, "asked")
    if step == "compiled" and refusal:
        raise SimulationError(f"step='compiled' cannot run this simulation: {refusal}; use step='auto' or 'python'")
    if refusal is None:
        return _finish(run, _compiled_loop(run, plants, progress), metadata, "compiled")
    return _finish(run, _python_loop(run, progress, callback, callback_every), metadata, "python")


#: The step loops of :func:`simulate` (its ``step`` argument).
STEPS = ("auto", "compiled", "python")


def compiled_refusal(robot, plant, controller, callback=None) -> str | None:
    """Why a run cannot take the compiled step loop (:func:`_compiled_loop`), or None if it can.

    It can when the controller's class has a compiled law (:data:`afcontrol.controllers.laws.LAWS`) and does not
    override the ``compute`` of the class that declares it, the controller is built on ``robot``'s model, the
    robot's joints are revolute or prismatic (no mimic joints), the plant has no payload events, its armature is
    the model's and it differs from the model in its inertias only (the step's trees,
    :class:`~afcontrol.simulation.aba.TreeModel`), and no ``callback`` is asked for (a live viewer's: the
    Python loop calls it).
    """
    return _compiled_plan(robot, plant, controller, callback)[1]


def _compiled_plan(robot, plant, controller, callback):
    """(the plant as a :class:`~afcontrol.simulation.plants.PlantBatch` of one, None), or (None, why not)."""
    if callback is not None:
        return None, "a callback (a live viewer) is called from the Python loop"
    kind = type(controller)
    if law_code(controller) < 0:
        return None, f"{kind.__name__} has no compiled law"
    owner = next(c for c in kind.__mro__ if "law" in c.__dict__)
    if kind.compute is not owner.compute:
        return None, f"{kind.__name__} overrides {owner.__name__}.compute"
    if controller.n != robot.nv or not (controller.robot.model == robot.model):
        return None, f"the controller is not built on the robot's model ({robot.name})"
    if not robot.is_vector_space:
        return None, f"{robot.name} has joints that are not revolute or prismatic (nq = {robot.nq}, nv = {robot.nv})"
    if has_mimic(robot.model) or has_mimic(plant.model):
        return None, f"{robot.name} has mimic joints"
    if plant.payloads:
        return None, f"the plant has payload events ({len(plant.payloads)})"
    if not np.array_equal(plant.model.armature, robot.model.armature):
        return None, "the plant's armature is not the model's"
    try:  # the joint types, and a plant that differs in more than its inertias
        return PlantBatch(robot, [plant]), None
    except SimulationError as e:
        return None, str(e)


@dataclass
class _Run:
    """What a run is about, checked: the objects, the timing and the initial state (configuration q, velocity v)."""

    robot: object
    plant: object
    controller: object
    trajectory: object
    timing: Timing
    integrator: str
    runaway_velocity: float
    q: np.ndarray
    v: np.ndarray
    stiffness: float = 0.0
    note: str = ""
    sensing: se.Sensing | None = None


@dataclass
class _Loop:
    """What a loop leaves: the logged fields (t (K,), JOINT_FIELDS (K, n)), diagnostics (K, D) and the outcome."""

    fields: dict
    diag: np.ndarray
    success: bool
    message: str
    k_done: int
    events: list
    wall: float


def _prepare(robot, plant, controller, trajectory, timing, q0, v0, integrator, runaway_velocity,
             log_budget: int = LOG_BUDGET, sensing=None) -> _Run:
    """Check the run's pieces, form the initial configuration and velocity, resolve the integrator."""
    check_integrator(integrator)
    n = robot.nv
    if trajectory.n != n:
        raise SimulationError(f"trajectory has {trajectory.n} joints, the robot has {n}")
    if controller.n != n or plant.nv != n:
        raise SimulationError(f"controller ({controller.n}) and plant ({plant.nv}) joint counts must equal the "
                              f"robot's ({n})")
    sensing = check_sensing(sensing, robot, timing)
    timing.check_log(log_row_size(n, robot.nq, controller.diag.size) + (3 * n if sensing else 0), log_budget)
    qd_c, vd, ad = np.zeros(n), np.zeros(n), np.zeros(n)
    trajectory.evaluate_into(0.0, qd_c, vd, ad)
    q_coords0 = qd_c.copy() if q0 is None else np.asarray(q0, dtype=float)
    if q_coords0.shape != (n,) or not np.all(np.isfinite(q_coords0)):
        raise SimulationError(f"q0 must be {n} finite joint coordinates, got {np.asarray(q0).tolist()}")
    q = robot.configuration(q_coords0)
    v = np.zeros(n) if v0 is None else np.array(v0, dtype=float)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise SimulationError(f"v0 must be {n} finite joint velocities, got {np.asarray(v0).tolist()}")
    plant.reset()
    stiff = stiffness(plant.model, q, plant.friction.viscous, timing.dt_sim)
    used = resolve_integrator(integrator, [stiff])
    note = stiff_joints_note(robot.joint_names, time_constants(plant.model, q, plant.friction.viscous),
                             timing.dt_sim, used)
    return _Run(robot, plant, controller, trajectory, timing, used, runaway_velocity, q, v, stiff, note, sensing)


def check_sensing(sensing, robot, timing):
    """The run's measurement model, or None for the ideal one (None, or every option at its default).

    Raises:
        SimulationError: Not a Sensing, or another joint count.
        ConfigError: A velocity cutoff at or above the control rate's Nyquist frequency.
    """
    if sensing is None:
        return None
    if not isinstance(sensing, se.Sensing):
        raise SimulationError(f"sensing must be an afcontrol.simulation.sensing.Sensing or None, got "
                              f"{type(sensing).__name__}")
    if sensing.n != robot.nv:
        raise SimulationError(f"sensing is for {sensing.n} joints, the robot has {robot.nv}")
    sensing.check(timing.dt_control)
    return None if sensing.is_ideal else sensing


def _python_loop(run: _Run, progress, callback, callback_every) -> _Loop:
    """The step loop in Python: one ``pin.aba`` and one kernel per plant evaluation, the controller's ``compute``."""
    robot, plant, controller, trajectory, timing = run.robot, run.plant, run.controller, run.trajectory, run.timing
    runaway_velocity = run.runaway_velocity
    n, nq = robot.nv, robot.nq
    vs = robot.is_vector_space
    h = timing.dt_sim
    dtc = timing.dt_control
    n_sub = timing.substeps
    N = timing.control_steps
    K = timing.logged_before(N)
    names = robot.joint_names
    q = run.q.copy()

    sense = run.sensing  # None: the ideal path, the controller sees (q, v) and τ is applied as computed
    # state: the velocity-sized rows of S (see afcontrol.simulation.kernels), q in S on a vector space; with a
    # measurement model also the stage clock and the sensor state
    S = np.zeros((sk.N_ROWS if sense is None else sk.SENSOR + se.N_FIXED + sense.delay, n))
    qd_c, vd, ad = S[sk.QD], S[sk.VD], S[sk.AD]
    S[sk.V] = run.v
    v, v2, v3, v4, tot, dq = S[sk.V], S[sk.V2], S[sk.V3], S[sk.V4], S[sk.TOT], S[sk.DQ]
    if vs:
        S[sk.Q] = q
        q, qs = S[sk.Q], S[sk.QS]
    else:
        qs = q.copy()
    S[sk.LIMIT], S[sk.VISCOUS], S[sk.COULOMB] = plant.torque_limit, plant.friction.viscous, plant.friction.coulomb
    S[sk.SMOOTHING], S[sk.H], S[sk.VECTOR_SPACE] = plant.friction.smoothing, h, float(vs)
    S[sk.V_LIMIT], S[sk.Q_LIMIT] = runaway_velocity, POSITION_LIMIT
    # logs: one (K, 9n + D + 1) table: JOINT_FIELDS (f is filled after the run), the controller's diag, t
    D = controller.diag.size
    LOG = np.zeros((K, 9 * n + D + 1))
    QCFG = None if vs else np.zeros((K, nq))
    nominal = robot.model
    events: list[str] = []
    plant.reset()
    controller.reset()
    # each plant evaluation: its ABA on the total torque the previous kernel left in S[TOT]
    pmodel, pdata = plant.model, plant.data
    aba = forward_dynamics(pmodel)  # pin.aba, or CRBA + RNEA for a model with mimic joints
    integrate = pin.integrate
    compute = controller.compute
    evaluate = trajectory.evaluate_into
    cdiag = controller.diag
    log_every = timing.log_every
    rk4 = run.integrator == "rk4"
    implicit = run.integrator == "implicit"  # the Euler step on M + h B (afcontrol.simulation.damping)
    if implicit:
        pmodel = damped_model(plant.model, plant.friction.viscous, h)
        pdata = pmodel.createData()
    message, success, k_done = "completed", True, 0
    start = time.perf_counter()
    bar, next_check, t200 = None, min(N, 1000), start
    row = 0
    table = None
    next_event = plant.next_event_time
    if sense is not None:  # the actuator's lag is applied by the stage kernels (the sensor state is in S)
        S[sk.SENSOR:] = sense.state(dtc, h, run.v, continuous=[j.continuous for j in robot.joints])
        noise, W = sense.noise(), None
        M = np.zeros((4, n))
        qm, vm = M[0], M[1]  # the reading and the velocity estimate (then the command, the actuator's torque)
        SLOG = np.zeros((K, 3 * n))
        measure, actuate = sk.measure, sk.actuate
    for k in range(N):
        t = k * dtc
        kk = k % TABLE_STEPS
        if kk == 0:  # τ_d at the stage times, row 3 (kk n_sub + s) + c for times t + (s + c/2) h
            table = disturbance_table(plant, t, min(TABLE_STEPS, N - k), n_sub, h).reshape(-1, n)
            if sense is not None:
                W = noise.block(min(TABLE_STEPS, N - k))
        if next_event <= t + 1e-12:
            events.extend(plant.apply_events(t + 1e-12))
            next_event = plant.next_event_time
            if implicit:  # the payload's inertia into the damped copy
                pmodel = damped_model(plant.model, plant.friction.viscous, h)
                pdata = pmodel.createData()
        evaluate(t, qd_c, vd, ad)
        qd = qd_c if vs else robot.configuration(qd_c)
        r = 3 * n_sub * kk
        if sense is None:
            bad = begin_period(compute(t, q, v, qd, vd, ad), S, table, r)
        else:  # the controller sees the measurement; the plant gets the actuator's torque
            lrow = -1 if k % log_every else row
            if vs:
                measure(k, kk, q, W, S, M)
                qin = qm
            else:  # read the joint coordinates (a continuous joint's angle in (−π, π]); hand over a configuration
                measure(k, kk, robot.coordinates(q), W, S, M)
                qin = robot.configuration(qm)
                if lrow >= 0:  # the reading is logged in the coordinates of q (next to q_d on continuous joints)
                    qm[:] = qd_c + pin.difference(nominal, qd, qin)
            bad = actuate(compute(t, qin, vm, qd, vd, ad), S, M, n_sub, table, r, SLOG, lrow)
        if bad >= 0:
            message = torque_message(t, names[bad])
            success = False
            break
        for s in range(n_sub):
            r = 3 * (n_sub * kk + s)
            r_next = r + 3 if s + 1 < n_sub else -1
            acc = aba(pmodel, pdata, q, v, tot)
            if s == 0 and k % log_every == 0:
                if vs:
                    log_step(LOG, row, t, q, acc, S, table, r, cdiag)
                else:
                    # coordinates q_d + (q ⊖ q_d): q stays next to q_d across the ±π wrap of continuous joints
                    log_step(LOG, row, t, qd_c + pin.difference(nominal, qd, q), acc, S, table, r, cdiag)
                    QCFG[row] = q
                row += 1
            if rk4:
                rk4_stage(1, acc, S, table, r + 1)
                if not vs:
                    qs[:] = integrate(nominal, q, dq)
                rk4_stage(2, aba(pmodel, pdata, qs, v2, tot), S, table, r + 1)
                if not vs:
                    qs[:] = integrate(nominal, q, dq)
                rk4_stage(3, aba(pmodel, pdata, qs, v3, tot), S, table, r + 2)
                if not vs:
                    qs[:] = integrate(nominal, q, dq)
                bad = rk4_stage(4, aba(pmodel, pdata, qs, v4, tot), S, table, r_next)
                if not vs:
                    q[:] = integrate(nominal, q, dq)
            else:
                bad = euler_stage(acc, S, table, r_next)
                if bad >= 0:
                    break
                if not vs:
                    q[:] = integrate(nominal, q, dq)
        k_done = k + 1
        if not vs:
            bad = state_bad(q, v, runaway_velocity, POSITION_LIMIT)
        if bad >= 0:
            t_end = (k + 1) * dtc
            if bad < n:
                message = divergence_message(t_end, names[bad], v[bad], runaway_velocity)
            else:
                message = divergence_message(t_end, names[_joint_of_q(nominal, bad - n)])
            message = with_cause(message, run.note)
            success = False
            break
        if callback is not None and callback_every and k % callback_every == 0:
            callback(t, q, qd)
        if k + 1 == 200:
            t200 = time.perf_counter()  # the first steps include one-off costs (numba cache loads)
        if k + 1 == next_check:
            next_check = -1
            rate = (time.perf_counter() - t200) / max(k + 1 - 200, 1)
            if progress is True or (progress and rate * (N - k - 1) > 3.0):
                from tqdm import tqdm

                bar = tqdm(total=N, initial=k + 1, unit="step", desc="simulating", leave=False, mininterval=0.5)
        elif bar is not None and (k + 1) % 500 == 0:
            bar.update(k + 1 - bar.n)
    if bar is not None:
        bar.close()
    LOG = LOG[:row]
    _lumped_uncertainty(LOG, QCFG[:row] if QCFG is not None else None, plant, nominal, n)
    wall = time.perf_counter() - start
    fields = {name: np.ascontiguousarray(LOG[:, i * n:(i + 1) * n]) for i, name in enumerate(JOINT_FIELDS)}
    fields["t"] = LOG[:, 9 * n + D].copy()
    if sense is not None:  # LOG's τ is the torque the plant got: the actuator's; the command is the controller's
        SLOG = SLOG[:row]
        fields["tau_applied"] = fields["tau"]
        fields.update(q_measured=SLOG[:, :n].copy(), v_measured=SLOG[:, n:2 * n].copy(), tau=SLOG[:, 2 * n:].copy())
    diag = LOG[:, 9 * n:9 * n + D].copy()  # row blocks: one pass; the diagnostics are views of it
    return _Loop(fields, diag, success, message, k_done, events, wall)


def _compiled_loop(run: _Run, plants, progress) -> _Loop:
    """The step loop in numba: the batch's compiled step (:func:`~afcontrol.simulation.fused.run_members`) for a
    batch of one (its leaves the one-member ABA and RNEA); a run :func:`compiled_refusal` accepts, ``plants``
    its :class:`~afcontrol.simulation.plants.PlantBatch`."""
    robot, plant, timing, n = run.robot, run.plant, run.timing, run.robot.nv
    Q, V = run.q.reshape(1, n).copy(), run.v.reshape(1, n).copy()
    t, LR, LM, LDIAG, rows, k_done, messages, wall = run_members(
        robot, [plant], [run.controller], run.trajectory, timing, plants, Q, V, run.integrator,
        run.runaway_velocity, 1, progress, None if run.sensing is None else [run.sensing], single=True)
    r = int(rows[0])
    fields = {k: LR[k][:r] for k in ("q_d", "v_d", "a_d")}
    fields.update({k: LM[k][0, :r] for k in ("q", "v", "a", "tau", "tau_d")}, t=t[:r])
    start = time.perf_counter()  # f after the run, as the Python loop's (its time counted in the wall time)
    fields["f"] = lumped_uncertainty(fields["q"], fields["v"], fields["a"], fields["tau"], fields["tau_d"], plant,
                                     robot.model, TreeModel(robot.model, [robot.model]))
    wall += time.perf_counter() - start
    if run.sensing is not None:  # the log's τ is the actuator's; the command is the controller's
        fields.update(tau_applied=fields["tau"], tau=LM["tau_cmd"][0, :r], q_measured=LM["q_measured"][0, :r],
                      v_measured=LM["v_measured"][0, :r])
    message = messages[0]
    if message.startswith("simulation diverged"):
        message = with_cause(message, run.note)
    return _Loop(fields, LDIAG[0, :r], message == "completed", message, int(k_done[0]), [], wall)


def _finish(run: _Run, out: _Loop, metadata, step: str) -> Result:
    """The frozen Result of a loop's logs: fields, diagnostics by name, metadata."""
    robot, plant, controller, timing = run.robot, run.plant, run.controller, run.timing
    dtc, wall, row = timing.dt_control, out.wall, out.fields["t"].shape[0]
    meta = {
        "robot": {"name": robot.name, "origin": robot.origin, "nq": robot.nq, "nv": robot.nv, "locked": robot.locked},
        "plant": plant.to_dict(),
        "controller": {"name": controller.name, "params": controller.params(), "repr": repr(controller)},
        "trajectory": run.trajectory.to_dict(),
        "timing": {"duration": timing.duration, "dt_sim": timing.dt_sim, "dt_control": dtc,
                   "log_every": timing.log_every, "integrator": run.integrator,
                   "damping_stiffness": run.stiffness, "control_steps_done": out.k_done},
        "events": out.events,
        "wall_time": wall,
        "real_time_factor": (out.k_done * dtc) / wall if wall > 0 else float("inf"),
        "versions": software_versions(),
        "diag_layout": {key: [off, list(shape)] for key, (off, shape) in controller.diag_layout.items()},
        "step": step,
    }
    if run.sensing is not None:
        meta["sensing"] = run.sensing.to_dict()
    meta.update(metadata or {})
    diagnostics = {}
    for key, (off, shape) in controller.diag_layout.items():
        size = int(np.prod(shape)) if shape else 1
        diagnostics[key] = out.diag[:, off:off + size].reshape((row, *shape))
    return Result(**out.fields, diagnostics=diagnostics, joint_names=robot.joint_names, success=out.success,
                  message=out.message, metadata=meta)


def log_row_size(nv: int, nq: int, diag_size: int) -> int:
    """Numbers :func:`simulate` logs per row: the nine joint fields, the diagnostics, t (and q for nq ≠ nv)."""
    return 9 * nv + diag_size + 1 + (nq if nq != nv else 0)


def _joint_of_q(model, iq: int) -> int:
    """Index (in velocity order) of the joint that owns configuration entry iq."""
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.idx_q <= iq < jm.idx_q + jm.nq:
            return jm.idx_v
    return model.nv - 1


def _lumped_uncertainty(LOG, qcfg, plant, nominal, n) -> None:
    """Fill the f columns of the Python loop's LOG (:func:`lumped_uncertainty` of its columns)."""
    q = LOG[:, 0:n] if qcfg is None else qcfg
    LOG[:, 8 * n:9 * n] = lumped_uncertainty(q, LOG[:, n:2 * n], LOG[:, 2 * n:3 * n], LOG[:, 6 * n:7 * n],
                                             LOG[:, 7 * n:8 * n], plant, nominal)


def lumped_uncertainty(q, v, a, tau, tau_d, plant, nominal, tree=None) -> np.ndarray:
    """f = q̈ − M0⁻¹(sat(τ) + τ_d − h0) = q̈ − ABA0(q, q̇, sat(τ) + τ_d) at K logged rows (eq. 6), (K, n).

    q (K, nq) configurations, v, a (K, n) the plant's velocity and acceleration, tau (K, n) the torque the
    plant got (before its limit), tau_d (K, n) the disturbance. One batched ABA on the nominal model over
    all rows, on two threads: Pinocchio's ``abaInParallel`` (column-major arrays), or with ``tree`` (the nominal
    model's one-member :class:`~afcontrol.simulation.aba.TreeModel`: the compiled loop's) the one-member ABA of
    :func:`~afcontrol.simulation.aba_one.aba_at_rows` (1.8 µs a row for the Panda against 2.4 µs).
    """
    K = a.shape[0]
    if K == 0:
        return np.zeros_like(a)
    if plant.has_torque_limit:
        lim = np.where(plant.torque_limit > 0, plant.torque_limit, np.inf)
        tau = np.clip(tau, -lim, lim)
    total = tau + tau_d
    if tree is not None:
        return a - aba_at_rows(tree, q, v, total)
    acc = np.zeros((nominal.nv, K), order="F")
    if has_mimic(nominal):  # Pinocchio's ABA refuses mimic joints: CRBA + RNEA row by row
        data = nominal.createData()
        for k in range(K):
            acc[:, k] = mimic_aba(nominal, data, q[k], v[k], total[k])
    else:
        pool = pin.ModelPool(nominal, 2)
        pin.abaInParallel(2, pool, np.asfortranarray(q.T), np.asfortranarray(v.T), np.asfortranarray(total.T), acc)
    return a - acc.T


def software_versions() -> dict:
    """Versions of afcontrol, Pinocchio, numpy, scipy, numba and Python, for a result's metadata."""
    import numba
    import scipy

    import afcontrol

    return {"afcontrol": afcontrol.__version__, "pinocchio": pin.__version__, "numpy": np.__version__,
            "scipy": scipy.__version__, "numba": numba.__version__, "python": platform.python_version()}
