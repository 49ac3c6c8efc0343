"""Batched fixed-step simulation: B rollouts of one robot advanced in lock-step.

Same scheme as :func:`afcontrol.simulation.simulate` (zero-order hold over
``dt_control``, RK4, semi-implicit Euler or the implicit-damping step at ``dt_sim``, "auto" choosing as
:mod:`afcontrol.simulation.damping` says, for the whole batch), the disturbance
tabulated at the stage times, divergence detection), with every per-member
operation done in numba for the whole batch: the controllers' own laws on
their stacked workspaces (:mod:`afcontrol.simulation.members`), τ = rnea0(q,
q̇, u) (eq. 4), the plant torque sat(τ) + τ_d − τ_f, ABA, the integrator, the
logs, the checks and the lumped uncertainty f (eq. 6), RNEA and ABA in lanes
(:mod:`afcontrol.simulation.aba`). :mod:`afcontrol.simulation.fused` runs all of it
without returning to Python: one call of one compiled function advances a
tile of up to 64 members over up to 256 control steps; ``threads`` > 1
advances the tiles on that many threads.

Each member's result equals the single simulator's to about 1e-12 (ABA
conventions and rounding, see :mod:`afcontrol.simulation.plants` and
:mod:`afcontrol.simulation.lane_kernels`), whatever the tiles, blocks and threads
(those change no number); a member that diverges stops there, with the
single simulator's message, while the others go on.

Memory: the logs take about 8 · K · B · (6n + D) bytes (K logged rows, D the
controller's diagnostics size); use ``timing.log_every`` for long runs. The
results' arrays are views of these logs (one block per batch, never copied,
mapped in one call: see :func:`afcontrol.simulation.fused.prefaulted_zeros`); t, q_d, v_d, a_d are
shared, read-only.
"""

from __future__ import annotations

import numpy as np

from afcontrol.simulation.fused import run_members
from afcontrol.simulation.members import check_controllers
from afcontrol.simulation.plants import PlantBatch
from afcontrol.errors import SimulationError
from afcontrol.simulation.result import Result
from afcontrol.simulation.damping import check_integrator, resolve_integrator, stiff_joints_note, stiffness, \
    time_constants, with_cause
from afcontrol.simulation.simulator import Timing, check_sensing, software_versions


def _initial(values, B: int, n: int, default: np.ndarray, what: str) -> np.ndarray:
    if values is None:
        return np.ascontiguousarray(np.tile(default, (B, 1)))
    a = np.array(values, dtype=float)
    if a.shape == (n,):
        a = np.tile(a, (B, 1))
    if a.shape != (B, n) or not np.all(np.isfinite(a)):
        raise SimulationError(f"{what} must be {B} x {n} finite numbers (one row per member), "
                              f"got shape {np.shape(values)}")
    return np.ascontiguousarray(a)


def simulate_batch(robot, plants, controllers, trajectory, timing: Timing, *, q0s=None, v0s=None,
                   integrator: str = "auto", runaway_velocity: float = 1e4, dynamics: str = "auto",
                   threads: int = 1, progress="auto", metadata=None, sensings=None) -> list[Result]:
    """Run B tracking simulations of one robot together.

    Args:
        robot: Nominal :class:`~afcontrol.model.RobotModel`, vector-space joints only.
        plants: B :class:`~afcontrol.plant.Plant` objects (parameter errors,
            friction, limits and disturbances may differ; no payloads).
        controllers: B controllers of one registered class (any parameters), or a callable ``f(b)``
            returning member b's controller. They are reset, and hold the
            final state afterwards.
        trajectory: The shared reference, n = robot.nv.
        timing: The shared :class:`~afcontrol.simulation.Timing`.
        q0s, v0s: Initial coordinates / velocities, (B, n) or (n,) for all;
            default the reference at t = 0 and zero.
        integrator: "auto" (default), "rk4", "euler" or "implicit", as :func:`~afcontrol.simulation.simulate`;
            "auto" picks "implicit" for the whole batch when any member's damping is stiff.
        runaway_velocity: |q̇| (rad/s) beyond which a member is declared diverged.
        dynamics: ABA route, "auto" or "lanes" (the one route, :mod:`afcontrol.simulation.plants`).
        threads: Threads that advance the tiles of members in parallel.
        progress: True, False or "auto" (a bar when the batch takes more than ~3 s).
        metadata: None, one dict for all, or a list of B dicts, merged into each result's metadata.
        sensings: None, or B :class:`~afcontrol.simulation.sensing.Sensing` (or None: ideal) measurement
            models, one per member (as ``simulate``'s ``sensing``).

    Returns:
        B :class:`~afcontrol.simulation.Result` objects, in member order.

    Raises:
        SimulationError: An unsupported or inconsistent configuration.
    """
    check_integrator(integrator)
    plants = list(plants)
    B = len(plants)
    if B == 0:
        raise SimulationError("a batch needs at least one plant")
    controllers = [controllers(b) for b in range(B)] if callable(controllers) else list(controllers)
    if len(controllers) != B:
        raise SimulationError(f"a batch needs one controller per plant, got {len(controllers)} for {B} plants")
    if not robot.is_vector_space:
        raise SimulationError(f"batched simulation supports vector-space joints only (revolute/prismatic); "
                              f"{robot.name} has nq = {robot.nq}, nv = {robot.nv}")
    n = robot.nv
    if trajectory.n != n:
        raise SimulationError(f"trajectory has {trajectory.n} joints, the robot has {n}")
    metas = [dict(metadata or {}) for _ in range(B)] if not isinstance(metadata, (list, tuple)) \
        else [dict(m or {}) for m in metadata]
    if len(metas) != B:
        raise SimulationError(f"metadata must be one dict or {B} dicts, got {len(metas)}")
    names = robot.joint_names

    qd_c, vd, ad = np.zeros(n), np.zeros(n), np.zeros(n)
    trajectory.evaluate_into(0.0, qd_c, vd, ad)
    Q = _initial(q0s, B, n, qd_c.copy(), "q0s")
    V = _initial(v0s, B, n, np.zeros(n), "v0s")
    Q0 = Q.copy()  # Q is advanced in place

    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise SimulationError(f"threads must be an integer >= 1, got {threads!r}")
    for p in plants:
        p.reset()
    check_controllers(controllers, robot)  # before any work
    if sensings is not None:
        sensings = list(sensings)
        if len(sensings) != B:
            raise SimulationError(f"sensings must be one per plant, got {len(sensings)} for {B} plants")
        sensings = [check_sensing(s, robot, timing) for s in sensings]
        if all(s is None for s in sensings):
            sensings = None
    extra = 3 * n if sensings is not None else 0
    timing.check_log(B * (6 * n + extra + len(controllers[0].diag)) + 3 * n + 1)  # the logs run_members keeps
    pb = PlantBatch(robot, plants, dynamics)
    h = timing.dt_sim
    stiff = [stiffness(p.model, robot.configuration(Q[b]), p.friction.viscous, h) for b, p in enumerate(plants)]
    integrator = resolve_integrator(integrator, stiff)
    t_log, LR, LM, LDIAG, rows, k_done, messages, wall = run_members(robot, plants, controllers, trajectory, timing,
                                                                     pb, Q, V, integrator, runaway_velocity,
                                                                     threads, progress, sensings)
    for b, p in enumerate(plants):  # a diverged member's likely cause, as the single run names it
        if not messages[b].startswith("simulation diverged"):
            continue
        taus = time_constants(p.model, robot.configuration(Q0[b]), p.friction.viscous)
        messages[b] = with_cause(messages[b], stiff_joints_note(names, taus, h, integrator))
    layout = controllers[0].diag_layout
    for arr in (t_log, *LR.values()):  # shared by every member's result: read-only
        arr.setflags(write=False)
    versions = software_versions()
    return [_result(b, rows[b], k_done[b], messages[b], t_log, LR, LM, LDIAG, controllers[b], layout, robot,
                    plants[b], trajectory, timing, integrator, stiff[b], wall, B, pb.route, versions, metas[b],
                    None if sensings is None else sensings[b])
            for b in range(B)]


def _result(b, r, k_done, message, t_log, LR, LM, LDIAG, c, layout, robot, plant, trajectory, timing, integrator,
            stiff, wall, B, route, versions, extra, sensing=None) -> Result:
    """Member b's Result: views of the logs (LM, LDIAG member-major: (B, K, ...); t and LR shared: (K, ...))."""
    share = wall / B
    meta = {
        "robot": {"name": robot.name, "origin": robot.origin, "nq": robot.nq, "nv": robot.nv, "locked": robot.locked},
        "plant": plant.to_dict(),
        "controller": {"name": c.name, "params": c.params(), "repr": repr(c)},
        "trajectory": trajectory.to_dict(),
        "timing": {"duration": timing.duration, "dt_sim": timing.dt_sim, "dt_control": timing.dt_control,
                   "log_every": timing.log_every, "integrator": integrator, "damping_stiffness": stiff,
                   "control_steps_done": int(k_done)},
        "events": [],
        "wall_time": share,
        "real_time_factor": (k_done * timing.dt_control) / share if share > 0 else float("inf"),
        "versions": versions,
        "diag_layout": {key: [off, list(shape)] for key, (off, shape) in layout.items()},
        "batch": {"size": B, "index": b, "dynamics": route, "wall_time": wall},
    }
    if sensing is not None:
        meta["sensing"] = sensing.to_dict()
    meta.update(extra)
    diagnostics = {}
    for key, (off, shape) in layout.items():
        size = int(np.prod(shape)) if shape else 1
        diagnostics[key] = LDIAG[b, :r, off:off + size].reshape((r, *shape))
    arrays = {k: v[:r] for k, v in LR.items()}
    arrays.update({k: LM[k][b, :r] for k in ("q", "v", "a", "tau", "tau_d", "f")})
    if sensing is not None:  # the log's τ is the actuator's; the command is the controller's
        arrays.update(tau_applied=arrays["tau"], tau=LM["tau_cmd"][b, :r], q_measured=LM["q_measured"][b, :r],
                      v_measured=LM["v_measured"][b, :r])
    return Result(t=t_log[:r], **arrays, diagnostics=diagnostics, joint_names=robot.joint_names,
                  success=message == "completed", message=message, metadata=meta)
