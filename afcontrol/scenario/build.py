"""Turn a checked :class:`Scenario` into objects and run it."""

from __future__ import annotations

import inspect
from dataclasses import dataclass

import numpy as np

from afcontrol.controllers import Controller, controller_class
from afcontrol.controllers.registry import names as controller_names
from afcontrol.errors import AfcontrolError, ConfigError
from afcontrol.fuzzy import GaussianSets
from afcontrol.model import RobotModel, load_robot
from afcontrol.plant import (BandLimitedNoise, Constant, Friction, PaperDisturbance, Payload, Plant, RandomError,
                             ScaleError, Scaled, Sinusoidal, Step, Sum, Zero)
from afcontrol.scenario.schema import Scenario
from afcontrol.simulation import Result, Timing, simulate
from afcontrol.trajectories import (CsvTrajectory, PaperTrajectory, Quintic, Sinusoid, Spline, Trajectory,
                                    check_limits)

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


def build_robot(sc: Scenario) -> RobotModel:
    """The nominal model named by [robot] (paths relative to the scenario file)."""
    r = sc.robot
    src = r.source
    if src.endswith((".urdf", ".xml")) or "/" in src:
        src = str(sc.resolve(src))
    return load_robot(src, joints=r.joints, locked=r.locked, pose=r.pose,
                      package_dirs=[str(sc.resolve(d)) for d in r.package_dirs])


def _vec(value, n: int, origin: str, key: str) -> np.ndarray:
    a = np.atleast_1d(np.asarray(value, dtype=float))
    if a.shape == (1,):
        a = np.full(n, a[0])
    if a.shape != (n,):
        raise ConfigError(f"{origin}: {key} must be a number or a list of {n} numbers (one per joint), "
                          f"got {a.shape[0]} values")
    return a


def build_trajectory(sc: Scenario, robot: RobotModel) -> Trajectory:
    """The reference named by [trajectory]."""
    tr, n, o = sc.trajectory, robot.nv, sc.origin
    pose = robot.coordinates(robot.q_ref)
    if tr.kind == "paper":
        if n != 2:
            raise ConfigError(f"{o}: trajectory.kind = 'paper' needs a 2-joint robot, {robot.name} has {n}")
        return PaperTrajectory()
    if tr.kind == "sinusoid":
        offset = pose if tr.offset == "pose" else _vec(tr.offset, n, o, "trajectory.offset")
        if isinstance(tr.offset, str) and tr.offset != "pose":
            raise ConfigError(f"{o}: trajectory.offset must be 'pose' or numbers, got {tr.offset!r}")
        return Sinusoid(_vec(tr.amplitude, n, o, "trajectory.amplitude"), _vec(tr.frequency, n, o, "trajectory.frequency"),
                        _vec(tr.phase, n, o, "trajectory.phase"), offset)
    if tr.kind == "quintic":
        if tr.goal is None:
            raise ConfigError(f"{o}: trajectory.kind = 'quintic' needs goal (a list of {n} positions)")
        start = pose if tr.start == "pose" else _vec(tr.start, n, o, "trajectory.start")
        return Quintic(start, _vec(tr.goal, n, o, "trajectory.goal"), float(tr.duration), float(tr.t_start))
    if tr.kind == "spline":
        if tr.times is None or tr.waypoints is None:
            raise ConfigError(f"{o}: trajectory.kind = 'spline' needs times and waypoints")
        return Spline(np.asarray(tr.times, float), np.asarray(tr.waypoints, float), degree=tr.degree)
    if tr.file is None:
        raise ConfigError(f"{o}: trajectory.kind = 'csv' needs file (a CSV path relative to the scenario)")
    traj = CsvTrajectory.from_file(sc.resolve(tr.file))
    if traj.n != n:
        raise ConfigError(f"{o}: trajectory file {tr.file!r} has {traj.n} joint columns, the robot has {n}")
    return traj


def build_plant(sc: Scenario, robot: RobotModel) -> Plant:
    """The true plant named by [plant]; random draws come from the scenario's seed."""
    p, n, o = sc.plant, robot.nv, sc.origin
    seeds = np.random.SeedSequence(sc.seed).spawn(2)
    err = {"none": lambda: None, "scale": lambda: ScaleError(float(p.error.p)),
           "random": lambda: RandomError(float(p.error.mass), float(p.error.com), float(p.error.inertia))}[p.error.kind]()
    fr = p.friction
    if fr.source == "urdf":
        friction = Friction.from_urdf(robot, fr.smoothing)
    elif fr.source == "params":
        friction = Friction(_vec(fr.viscous, n, o, "plant.friction.viscous"), _vec(fr.coulomb, n, o, "plant.friction.coulomb"),
                            float(fr.smoothing))
    else:
        friction = None
    parts = []
    for i, d in enumerate(p.disturbance):
        key = f"plant.disturbance[{i}]"
        if d.kind == "paper":
            if n != 2:
                raise ConfigError(f"{o}: {key}.kind = 'paper' needs a 2-joint robot, {robot.name} has {n}")
            parts.append(PaperDisturbance())
        elif d.kind == "sinusoidal":
            parts.append(Sinusoidal(_vec(d.amplitude, n, o, key + ".amplitude"), _vec(d.frequency, n, o, key + ".frequency"),
                                    _vec(d.phase, n, o, key + ".phase")))
        elif d.kind == "constant":
            parts.append(Constant(_vec(d.value, n, o, key + ".value")))
        elif d.kind == "step":
            parts.append(Step(_vec(d.value, n, o, key + ".value"), float(d.t_on)))
        else:
            seed = d.seed if d.seed is not None else int(seeds[1].generate_state(1)[0]) + i
            parts.append(BandLimitedNoise(_vec(d.std, n, o, key + ".std"), float(d.cutoff), seed))
    dist = Zero(n) if not parts else (parts[0] if len(parts) == 1 else Sum(tuple(parts)))
    scale = p.disturbance_scale
    if isinstance(scale, str):
        if scale != "inertia":
            raise ConfigError(f"{o}: plant.disturbance_scale must be 'inertia', a number or a list, got {scale!r}")
        dist = Scaled(dist, np.diag(robot.mass_matrix(robot.q_ref)))
    elif not (np.ndim(scale) == 0 and float(scale) == 1.0):
        dist = Scaled(dist, _vec(scale, n, o, "plant.disturbance_scale"))
    limit = p.torque_limit
    payloads = [Payload(pl.link, float(pl.mass), tuple(float(x) for x in pl.offset), float(pl.radius), float(pl.t_on))
                for pl in p.payload]
    return Plant(robot, error=err, friction=friction, disturbance=dist, torque_limit=limit, payloads=payloads,
                 rng=np.random.default_rng(seeds[0]))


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
    from afcontrol.controllers.presets import PAPER

    out = {"preset": "paper"} if name in PAPER else {}
    if name in PAPER:
        out.update({k: c.params[k] for k in SHARED_GAINS if k in c.params})
    return out


def build_controller(sc: Scenario, robot: RobotModel, trajectory: Trajectory, timing: Timing,
                     name: str | None = None, params: dict | None = None) -> Controller:
    """The controller named by [controller] (or ``name``/``params`` overrides)."""
    o = sc.origin
    name = name or sc.controller.name
    if params is None:
        params = controller_params(sc, name)
    params = dict(params)
    try:
        cls = controller_class(name)
    except ConfigError as exc:
        raise ConfigError(f"{o}: {exc}") from None
    preset = params.pop("preset", getattr(cls, "default_preset", None))
    from afcontrol.controllers.tuning import DESIGN_KEYS

    design = {k: params.pop(k) for k in DESIGN_KEYS if k in params}
    if design and preset is None:
        raise ConfigError(f"{o}: controller.params.{sorted(design)[0]} is a design bound of preset = 'tuned'")
    if preset is not None:
        from afcontrol.controllers.presets import preset_params

        try:
            if name == "slotine_li" and preset == "tuned":
                from afcontrol.scenario.slotine_li import slotine_li_tuning

                derived = slotine_li_tuning(sc, robot, trajectory, timing, params, design=design).params
            else:
                derived = preset_params(preset, name, sc, robot, trajectory, timing, design=design)
        except ConfigError as exc:
            raise ConfigError(f"{o}: controller.params: {exc}") from None
        params = {**derived, **params}
    if any(k in params for k in SET_PARAMS):
        ranges = reference_ranges(trajectory, timing.duration)
        for key, rng in zip(SET_PARAMS, ranges[0:1] + ranges[1:2] + ranges[2:3]):
            if key in params:
                params[key] = _sets_param(params[key], key, rng, robot.nv, o)
    allowed = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "robot", "dt")]
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise ConfigError(f"{o}: controller.params: unknown parameter {unknown[0]!r} for {name}; "
                          f"allowed: {', '.join(allowed)}")
    try:
        return cls(robot, timing.dt_control, **params)
    except AfcontrolError as exc:
        raise ConfigError(f"{o}: controller.params: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{o}: controller.params: {exc}") from None


def build(sc: Scenario, controller: str | None = None, params: dict | None = None) -> Setup:
    """Build robot, plant, controller, trajectory and timing; checks the reference against the limits."""
    o = sc.origin
    robot = build_robot(sc)
    tm = sc.timing
    try:
        timing = Timing(float(tm.duration), float(tm.dt_sim),
                        None if tm.dt_control is None else float(tm.dt_control), int(tm.log_every))
    except AfcontrolError as exc:
        raise ConfigError(f"{o}: timing: {exc}") from None
    trajectory = build_trajectory(sc, robot)
    if trajectory.n != robot.nv:
        raise ConfigError(f"{o}: the trajectory has {trajectory.n} joints, the robot has {robot.nv}")
    if sc.trajectory.check_limits:
        check_limits(trajectory, timing.duration, robot.lower, robot.upper, robot.velocity_limit, robot.joint_names)
    plant = build_plant(sc, robot)
    ctrl = build_controller(sc, robot, trajectory, timing, controller, params)
    n = robot.nv
    init = sc.initial
    if init.q == "reference":
        q0 = trajectory.evaluate(0.0).qd.copy()
    elif init.q == "pose":
        q0 = robot.coordinates(robot.q_ref)
    elif isinstance(init.q, str):
        raise ConfigError(f"{o}: initial.q must be 'reference', 'pose' or a list of {n} numbers, got {init.q!r}")
    else:
        q0 = _vec(init.q, n, o, "initial.q")
    if isinstance(init.v, str):
        if init.v != "zero":
            raise ConfigError(f"{o}: initial.v must be 'zero' or a list of {n} numbers, got {init.v!r}")
        v0 = np.zeros(n)
    else:
        v0 = _vec(init.v, n, o, "initial.v")
    return Setup(sc, robot, plant, ctrl, trajectory, timing, q0, v0, tm.integrator)


def run_setup(setup: Setup, *, progress="auto", callback=None, callback_every: int = 0) -> Result:
    """Simulate a built setup."""
    sc = setup.scenario
    meta = {"scenario": {"name": sc.name, "path": sc.path, "description": sc.description, "data": sc.raw},
            "seed": sc.seed}
    return simulate(setup.robot, setup.plant, setup.controller, setup.trajectory, setup.timing, q0=setup.q0,
                    v0=setup.v0, integrator=setup.integrator, progress=progress, callback=callback,
                    callback_every=callback_every, metadata=meta)


def run_scenario(scenario, *, controller: str | None = None, params: dict | None = None, overrides=None,
                 progress="auto") -> Result:
    """Load (if a path), build and run a scenario; returns the :class:`Result`.

    Args:
        scenario: A :class:`Scenario` or a TOML path.
        controller: Registry name replacing [controller].name.
        params: Replaces [controller].params.
        overrides: Dotted-key overrides, e.g. ``{"plant.error.p": 0.5}``.
    """
    from afcontrol.scenario.schema import load_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if overrides:
        sc = sc.with_overrides(overrides)
    return run_setup(build(sc, controller, params), progress=progress)
