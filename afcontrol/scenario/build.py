"""Turn a checked :class:`Scenario` into objects and run it."""

from __future__ import annotations

import math

from pathlib import Path
from dataclasses import dataclass

import numpy as np

from afcontrol.controllers import Controller, controller_class, unknown_parameters
from afcontrol.controllers.presets import PAPER, preset_settings
from afcontrol.controllers.registry import names as controller_names
from afcontrol.controllers.tuning import DESIGN_KEYS, Tuning
from afcontrol.errors import AfcontrolError, ConfigError
from afcontrol.fuzzy import GaussianSets
from afcontrol.model import RobotModel
from afcontrol.plant import Plant
from afcontrol.scenario.design import tuned_settings
from afcontrol.scenario.parts import build_plant, build_trajectory, initial_state, load_robot_of
from afcontrol.scenario.schema import Scenario
from afcontrol.scenario.sensing import build_sensing
from afcontrol.simulation import Result, Timing, simulate
from afcontrol.simulation.sensing import Sensing
from afcontrol.simulation.simulator import log_row_size
from afcontrol.trajectories import Trajectory, check_limits

#: Controller parameters that take membership-set specifications.
SET_PARAMS = ("q_sets", "qd_sets", "qdd_sets")


@dataclass
class Setup:
    """Everything a run needs, built from a scenario."""

    scenario: Scenario
    robot: RobotModel
    plant: Plant
    controller: Controller
    trajectory: Trajectory
    timing: Timing
    q0: np.ndarray
    v0: np.ndarray
    integrator: str
    tuning: Tuning | None = None  # the tuned preset's derivation, when the controller was made from it
    sensing: Sensing | None = None  # [sensing] and [actuation]; None: the controller sees the exact state


def build_robot(sc: Scenario) -> RobotModel:
    """The nominal model named by [robot] (paths relative to the scenario file).

    ``robot.armature`` goes into it unless ``robot.armature_in_model = false``;
    ``robot.gravity`` always does.
    """
    r = sc.robot
    return load_robot_of(sc, r.source, r.armature if r.armature_in_model else None, joints=r.joints,
                         locked=r.locked, pose=r.pose)


def with_robot_options(sc: Scenario, package_dirs=(), missing_meshes: str | None = None) -> Scenario:
    """``sc`` with extra ``package://`` folders (searched after the scenario's own) and/or another ``missing_meshes``.

    For the command line's ``--package-dir`` and ``--missing-meshes``: the
    folders (relative to the current directory) are stored absolute, so the
    result's metadata rebuilds the same robot from anywhere.
    """
    overrides = {}
    if package_dirs:
        overrides["robot.package_dirs"] = [str(sc.resolve(d)) for d in sc.robot.package_dirs] + \
            [str(Path(d).resolve()) for d in package_dirs]
    if missing_meshes is not None:
        overrides["robot.missing_meshes"] = missing_meshes
    return sc.with_overrides(overrides) if overrides else sc


def reference_ranges(trajectory: Trajectory, duration: float, samples: int = 2001):
    """Sampled (min, max) per joint of q_d, q̇_d, q̈_d over [0, duration]: three (2, n) arrays."""
    ts = np.linspace(0.0, duration, samples)
    s = trajectory.sample(ts)
    return tuple(np.stack([x.min(axis=0), x.max(axis=0)]) for x in (s.qd, s.vd, s.ad))


def _sets_param(spec, key: str, rng_minmax, n: int, o: str):
    if isinstance(spec, GaussianSets) or (isinstance(spec, (list, tuple)) and spec
                                          and all(isinstance(x, GaussianSets) for x in spec)):
        return spec  # already built (e.g. by a preset)
    if isinstance(spec, str) and spec == "paper":
        return GaussianSets.paper()
    if isinstance(spec, str) and spec == "auto":
        lo, hi = rng_minmax
        span = np.maximum(hi - lo, 0.2)
        mid = 0.5 * (hi + lo)
        return [GaussianSets.spread(mid[i] - 0.55 * span[i], mid[i] + 0.55 * span[i], 5) for i in range(n)]
    if isinstance(spec, dict):
        allowed = {"lo", "hi", "levels", "centres", "widths"}
        bad = sorted(set(spec) - allowed)
        if bad:
            raise ConfigError(f"{o}: controller.params.{key}: unknown key {bad[0]!r}; allowed: {', '.join(sorted(allowed))}")
        if "centres" in spec:
            return GaussianSets(np.asarray(spec["centres"], float), np.asarray(spec.get("widths", 1.0), float))
        return GaussianSets.spread(float(spec["lo"]), float(spec["hi"]), int(spec.get("levels", 5)))
    raise ConfigError(f"{o}: controller.params.{key} must be 'paper', 'auto' or a table "
                      f"{{lo, hi, levels}} / {{centres, widths}}, got {spec!r}")


#: Gains every error-feedback controller shares; a baseline inherits them from the scenario.
SHARED_GAINS = ("alpha", "beta")


def controller_params(sc: Scenario, name: str, own: str | None = None) -> dict:
    """Parameters of controller ``name`` in scenario ``sc``.

    The scenario's own controller (``own``, default [controller].name) gets
    [controller.params]; another one gets [controller.baselines.<name>] if
    present, else the paper preset (where one exists) with the scenario's
    alpha and beta, else its class's defaults (and its ``default_preset``).
    """
    c = sc.controller
    own = c.name if own is None else own
    for key, value in c.baselines.items():
        if key not in controller_names():
            raise ConfigError(f"{sc.origin}: controller.baselines.{key}: unknown controller; "
                              f"choose from {', '.join(controller_names())}")
        if not isinstance(value, dict):
            raise ConfigError(f"{sc.origin}: controller.baselines.{key} must be a table of parameters")
    if name == own:
        return dict(c.params)
    if name in c.baselines:
        return dict(c.baselines[name])
    out = {"preset": "paper"} if name in PAPER else {}
    if name in PAPER:
        out.update({k: c.params[k] for k in SHARED_GAINS if k in c.params})
    return out


def build_controller(sc: Scenario, robot: RobotModel, trajectory: Trajectory, timing: Timing,
                     name: str | None = None, params: dict | None = None) -> Controller:
    """The controller named by [controller] (or ``name``/``params`` overrides)."""
    return controller_and_tuning(sc, robot, trajectory, timing, name, params)[0]


def controller_and_tuning(sc: Scenario, robot: RobotModel, trajectory: Trajectory, timing: Timing,
                          name: str | None = None, params: dict | None = None):
    """The controller, and the :class:`~afcontrol.controllers.tuning.Tuning` it was made from (None unless
    ``preset = "tuned"``): the settings that run, derived once."""
    o = sc.origin
    name = name or sc.controller.name
    if params is None:
        params = controller_params(sc, name)
    params = dict(params)
    try:
        cls = controller_class(name)
    except ConfigError as exc:
        raise ConfigError(f"{o}: {exc}") from None
    unknown, allowed = unknown_parameters(name, params, scenario=True)
    if unknown:
        raise ConfigError(f"{o}: controller.params: unknown parameter {unknown[0]!r} for {name}; "
                          f"allowed: {', '.join(allowed)}")
    preset = params.pop("preset", getattr(cls, "default_preset", None))
    design = {k: params.pop(k) for k in DESIGN_KEYS if k in params}
    if design and preset is None:
        raise ConfigError(f"{o}: controller.params.{sorted(design)[0]} is a design bound of preset = 'tuned'")
    unused = sorted(k for k in cls.tuning_keys if k in params) if preset != "tuned" else []
    if unused:
        raise ConfigError(f"{o}: controller.params.{unused[0]} is read by preset = 'tuned' only (for {name})")
    tuning = None
    if preset is not None:
        try:
            if design and preset != "tuned":
                raise ConfigError(f"{', '.join(sorted(design))}: design bounds belong to preset 'tuned', "
                                  f"not {preset!r}")
            if preset == "tuned":
                derived, tuning = tuned_settings(cls, sc, robot, trajectory, timing, design, params)
            else:
                derived, tuning = preset_settings(preset, name, robot, trajectory, timing)
        except ConfigError as exc:
            raise ConfigError(f"{o}: controller.params: {exc}") from None
        params = {**derived, **{k: v for k, v in params.items() if k not in cls.tuning_keys}}
    if any(k in params for k in SET_PARAMS):
        ranges = reference_ranges(trajectory, timing.duration)
        for key, rng in zip(SET_PARAMS, ranges[0:1] + ranges[1:2] + ranges[2:3]):
            if key in params:
                params[key] = _sets_param(params[key], key, rng, robot.nv, o)
    try:
        return cls(robot, timing.dt_control, **params), tuning
    except AfcontrolError as exc:
        raise ConfigError(f"{o}: controller.params: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{o}: controller.params: {exc}") from None


def check_window(window, duration: float, origin: str) -> None:
    """Refuse an ``outputs.window`` [t0, t1] (s) that is not inside [0, duration] (the CLI calls it before any run:
    a window that does not fit, e.g. after ``--set timing.duration``, was found only after the run)."""
    try:
        duration = float(duration)
    except (TypeError, ValueError):
        return  # build() refuses the timing itself
    if window is None or not (math.isfinite(duration) and duration > 0):
        return
    try:
        t0, t1 = (float(x) for x in window)
    except (TypeError, ValueError):
        raise ConfigError(f"{origin}: outputs.window must be a pair [t0, t1] of times in s, got {window!r}") from None
    if not (math.isfinite(t0) and math.isfinite(t1) and 0.0 <= t0 < t1 <= duration * (1 + 1e-12)):
        raise ConfigError(f"{origin}: outputs.window [{t0:g}, {t1:g}] s must satisfy 0 <= t0 < t1 <= "
                          f"timing.duration = {duration:g} s")


def check_startup(startup, duration: float, origin: str) -> None:
    """Refuse an ``outputs.startup_window`` S (s) that is not a time in (0, duration] (the CLI calls it before any
    run, as :func:`check_window`); None is the default of :func:`afcontrol.metrics.compute_metrics` (1 s)."""
    if startup is None:
        return
    if isinstance(startup, bool) or not isinstance(startup, (int, float)) or not (
            math.isfinite(startup) and startup > 0):
        raise ConfigError(f"{origin}: outputs.startup_window must be a time > 0 s (the start-up window [0, S] of "
                          f"the start-up metrics), got {startup!r}")
    try:
        duration = float(duration)
    except (TypeError, ValueError):
        return  # build() refuses the timing itself
    if math.isfinite(duration) and duration > 0 and startup > duration * (1 + 1e-12):
        raise ConfigError(f"{origin}: outputs.startup_window = {startup:g} s must be at most "
                          f"timing.duration = {duration:g} s")


def build(sc: Scenario, controller: str | None = None, params: dict | None = None) -> Setup:
    """Build robot, plant, controller, trajectory and timing; checks the reference against the limits."""
    o = sc.origin
    robot = build_robot(sc)
    tm = sc.timing
    try:
        timing = Timing(float(tm.duration), float(tm.dt_sim),
                        None if tm.dt_control is None else float(tm.dt_control), int(tm.log_every))
        timing.check_log(log_row_size(robot.nv, robot.nq, 0))  # before any work; the diagnostics are added below
    except AfcontrolError as exc:
        raise ConfigError(f"{o}: timing: {exc}") from None
    trajectory = build_trajectory(sc, robot)
    if trajectory.n != robot.nv:
        raise ConfigError(f"{o}: the trajectory has {trajectory.n} joints, the robot has {robot.nv}")
    if sc.trajectory.check_limits:
        check_limits(trajectory, timing.duration, robot.lower, robot.upper, robot.velocity_limit, robot.joint_names)
    plant = build_plant(sc, robot)
    sensing = build_sensing(sc, robot, timing.dt_control)
    q0, v0 = initial_state(sc, robot, trajectory.evaluate(0.0).qd.copy())
    ctrl, tuning = controller_and_tuning(sc, robot, trajectory, timing, controller, params)
    try:
        timing.check_log(log_row_size(robot.nv, robot.nq, ctrl.diag.size))
    except AfcontrolError as exc:
        raise ConfigError(f"{o}: timing: {exc}") from None
    return Setup(sc, robot, plant, ctrl, trajectory, timing, q0, v0, tm.integrator, tuning, sensing)


def run_setup(setup: Setup, *, progress="auto", callback=None, callback_every: int = 0, step: str = "auto") -> Result:
    """Simulate a built setup (``step``: the step loop, as :func:`~afcontrol.simulation.simulate`'s)."""
    sc = setup.scenario
    meta = {"scenario": {"name": sc.name, "path": sc.path, "description": sc.description, "data": sc.raw},
            "seed": sc.seed}
    return simulate(setup.robot, setup.plant, setup.controller, setup.trajectory, setup.timing, q0=setup.q0,
                    v0=setup.v0, integrator=setup.integrator, progress=progress, callback=callback,
                    callback_every=callback_every, metadata=meta, sensing=setup.sensing, step=step)


def run_scenario(scenario, *, controller: str | None = None, params: dict | None = None, overrides=None,
                 progress="auto", step: str = "auto") -> Result:
    """Load (if a path), build and run a scenario; returns the :class:`Result`.

    Args:
        scenario: A :class:`Scenario` or a TOML path.
        controller: Registry name replacing [controller].name.
        params: Replaces [controller].params.
        overrides: Dotted-key overrides, e.g. ``{"plant.error.p": 0.5}``.
        step: The step loop, as :func:`~afcontrol.simulation.simulate`'s.
    """
    from afcontrol.scenario.schema import load_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if overrides:
        sc = sc.with_overrides(overrides)
    return run_setup(build(sc, controller, params), progress=progress, step=step)
