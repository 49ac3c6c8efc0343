"""Batched runs of scenarios: B scenarios that share robot, reference and timing, simulated together."""

from __future__ import annotations

import json

from afcontrol.batch.simulator import simulate_batch
from afcontrol.errors import SimulationError


def batch_key(setup) -> str:
    """What members of one batch must share: robot model, reference, timing, integrator, controller class.

    Two built setups with equal keys can be simulated together by :func:`run_setups_batched`
    (the robot model is compared by its Pinocchio data when batching).
    """
    robot = setup.robot
    return json.dumps({"robot": [robot.name, robot.origin, robot.nq, robot.nv, list(robot.joint_names)],
                       "trajectory": setup.trajectory.to_dict(),
                       "timing": [setup.timing.duration, setup.timing.dt_sim, setup.timing.dt_control,
                                  setup.timing.log_every],
                       "integrator": setup.integrator, "controller": type(setup.controller).__name__},
                      sort_keys=True, default=str)


def run_setups_batched(setups, *, dynamics: str = "auto", threads: int = 1, progress="auto") -> list:
    """Simulate built :class:`~afcontrol.scenario.Setup` objects together; one Result each, as ``run_setup``.

    Raises:
        SimulationError: When the setups do not share robot, reference, timing,
            integrator and controller class, or use an unsupported feature.
    """
    setups = list(setups)
    if not setups:
        raise SimulationError("a batch needs at least one scenario")
    s0 = setups[0]
    key0 = batch_key(s0)
    for i, s in enumerate(setups):
        if batch_key(s) != key0 or not (s.robot.model == s0.robot.model):
            raise SimulationError(f"scenario {i} ({s.scenario.name}) cannot join the batch of "
                                  f"{s0.scenario.name}: robot, reference, timing, integrator and controller "
                                  f"class must be the same")
    metas = [{"scenario": {"name": s.scenario.name, "path": s.scenario.path, "description": s.scenario.description,
                           "data": s.scenario.raw}, "seed": s.scenario.seed} for s in setups]
    return simulate_batch(s0.robot, [s.plant for s in setups], [s.controller for s in setups], s0.trajectory,
                          s0.timing, q0s=[s.q0 for s in setups], v0s=[s.v0 for s in setups],
                          integrator=s0.integrator, dynamics=dynamics, threads=threads, progress=progress,
                          metadata=metas, sensings=[s.sensing for s in setups])


def run_batch(scenarios, *, dynamics: str = "auto", threads: int = 1, progress="auto") -> list:
    """Build and run scenarios (Scenario objects or TOML paths) as one batch; equals ``run_scenario`` on each.

    Args:
        scenarios: Scenarios sharing robot, reference, timing, integrator and controller class.
        dynamics: ABA route (:mod:`afcontrol.simulation.plants`).
        threads: Threads (see :func:`~afcontrol.batch.simulate_batch`).
        progress: As :func:`~afcontrol.batch.simulate_batch`.
    """
    from afcontrol.scenario import Scenario, build, load_scenario

    setups = [build(sc if isinstance(sc, Scenario) else load_scenario(sc)) for sc in scenarios]
    return run_setups_batched(setups, dynamics=dynamics, threads=threads, progress=progress)
