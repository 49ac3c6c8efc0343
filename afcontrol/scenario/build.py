"""Turn a checked :class:`Scenario` into objects and run it."""

from __future__ import annotations

import inspect
from dataclasses import dataclass

import numpy as np

from afcontrol.controllers import REGISTRY, Controller
from afcontrol.errors import AfcontrolError, ConfigError, ModelError, UnknownNameError
from afcontrol.fuzzy import GaussianSets
from afcontrol.model import RobotModel, load_robot
from afcontrol.model.structure import joint_mismatch
from afcontrol.plant import (BandLimitedNoise, Constant, Friction, PaperDisturbance, Payload, Plant, RandomError,
                             ScaleError, Scaled, Sinusoidal, Step, Sum, Zero)
from afcontrol.scenario.schema import Scenario
from afcontrol.simulation import Result, Timing, simulate
from afcontrol.trajectories import (CsvTrajectory, PaperTrajectory, Quintic, Sinusoid, Spline, SumOfSines,
                                    Trajectory, check_limits)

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


def _source(sc: Scenario, src: str) -> str:
    """A robot source of the scenario: a path (relative to the scenario file) or a robot name."""
    return str(sc.resolve(src)) if src.endswith((".urdf", ".xml")) or "/" in src else src


def _gravity(sc: Scenario):
    g = sc.robot.gravity
    if g is not None and not (len(g) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in g)):
        raise ConfigError(f"{sc.origin}: robot.gravity must be 3 numbers (m/s², world frame), got {g!r}")
    return g


def _load(sc: Scenario, src: str, armature, **kwargs) -> RobotModel:
    """load_robot with [robot]'s meshes and gravity; an armature problem is named as robot.armature."""
    r = sc.robot
    try:
        return load_robot(_source(sc, src), package_dirs=[str(sc.resolve(d)) for d in r.package_dirs],
                          armature=armature, gravity=_gravity(sc), **kwargs)
    except ModelError as exc:
        if armature is not None and str(exc).startswith("armature"):
            raise ConfigError(f"{sc.origin}: robot.{exc}") from None
        raise


def build_robot(sc: Scenario) -> RobotModel:
    """The nominal model named by [robot] (paths relative to the scenario file).

    ``robot.armature`` goes into it unless ``robot.armature_in_model = false``;
    ``robot.gravity`` always does.
    """
    r = sc.robot
    return _load(sc, r.source, r.armature if r.armature_in_model else None, joints=r.joints, locked=r.locked,
                 pose=r.pose)


def build_plant_base(sc: Scenario, robot: RobotModel) -> RobotModel | None:
    """The true robot's own model before [plant.error], or ``None`` for the nominal model.

    It is ``plant.source`` (its joints must be the nominal arm's: the same
    controlled ones, checked by :func:`~afcontrol.model.structure.joint_mismatch`,
    and the same locked ones, held where the nominal model holds them; with
    the nominal arm's armature), or, with ``robot.armature_in_model = false``, the
    nominal arm with the armature only the plant has.
    """
    r, p, o = sc.robot, sc.plant, sc.origin
    hidden = r.armature is not None and not r.armature_in_model
    if p.source is None:
        return _load(sc, r.source, r.armature, joints=r.joints, locked=r.locked, pose=r.pose) if hidden else None
    try:
        truth = _load(sc, p.source, None, locked=list(robot.locked), pose=dict(robot.locked))
    except UnknownNameError as exc:
        raise ConfigError(f"{o}: plant.source {p.source!r} does not have the joints of {robot.name}: {exc}") from None
    mismatch = joint_mismatch(robot.model, truth.model)
    if mismatch:
        raise ConfigError(f"{o}: plant.source {p.source!r} does not have the joints of {robot.name}: {mismatch}")
    if hidden:
        armature = _load(sc, r.source, r.armature, joints=r.joints, locked=r.locked, pose=r.pose).model.armature
    else:
        armature = robot.model.armature
    truth.model.armature = np.array(armature, dtype=float)  # the freshly loaded model, shared with nobody
    return truth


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
    if tr.kind == SumOfSines.kind:
        return _sum_of_sines(tr, n, o, pose)
    if tr.kind == "quintic":
        if tr.goal is None:
            raise ConfigError(f"{o}: trajectory.kind = 'quintic' needs goal (a list of {n} positions)")
        start = pose if tr.start == "pose" else _vec(tr.start, n, o, "trajectory.start")
        return Quintic(start, _vec(tr.goal, n, o, "trajectory.goal"), float(tr.duration), float(tr.t_start))
    if tr.kind == "spline":
        if tr.times is None or tr.waypoints is None:
            raise ConfigError(f"{o}: trajectory.kind = 'spline' needs times and waypoints")
        try:
            return Spline(np.asarray(tr.times, float), np.asarray(tr.waypoints, float), degree=tr.degree,
                          end=tr.end_condition)
        except ConfigError as exc:
            raise ConfigError(f"{o}: trajectory: {exc}") from None
    if tr.file is None:
        raise ConfigError(f"{o}: trajectory.kind = 'csv' needs file (a CSV path relative to the scenario)")
    traj = CsvTrajectory.from_file(sc.resolve(tr.file), end=tr.end_condition)
    if traj.n != n:
        raise ConfigError(f"{o}: trajectory file {tr.file!r} has {traj.n} joint columns, the robot has {n}")
    return traj


def _sum_of_sines(tr, n: int, o: str, pose) -> SumOfSines:
    """[trajectory] kind = "sum_of_sines": per joint lists of amplitudes, frequencies (Hz), phases; offset."""
    for key in ("amplitude", "frequency"):
        value = getattr(tr, key)
        if not isinstance(value, list) or len(value) != n:
            raise ConfigError(f"{o}: trajectory.{key} of kind 'sum_of_sines' must be a list of {n} entries "
                              f"(one per joint, each a number or a list of numbers)")
    if isinstance(tr.offset, str) and tr.offset != "pose":
        raise ConfigError(f"{o}: trajectory.offset must be 'pose' or numbers, got {tr.offset!r}")
    offset = pose if tr.offset == "pose" else _vec(tr.offset, n, o, "trajectory.offset")
    try:
        return SumOfSines(tr.amplitude, tr.frequency, tr.phase, offset)
    except AfcontrolError as exc:
        raise ConfigError(f"{o}: trajectory: {exc}") from None


def build_plant(sc: Scenario, robot: RobotModel) -> Plant:
    """The true plant named by [plant]; random draws come from the scenario's seed."""
    p, n, o = sc.plant, robot.nv, sc.origin
    seeds = np.random.SeedSequence(sc.seed).spawn(2)
    err = {"none": lambda: None, "scale": lambda: ScaleError(float(p.error.p)),
           "random": lambda: RandomError(float(p.error.mass), float(p.error.com), float(p.error.inertia))}[p.error.kind]()
    truth = build_plant_base(sc, robot)
    fr = p.friction
    if fr.source == "urdf":  # the true robot's URDF: plant.source where given
        friction = Friction.from_urdf(truth or robot, fr.smoothing)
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
    return Plant(robot, base=None if truth is None else truth.model, error=err, friction=friction, disturbance=dist, torque_limit=limit, payloads=payloads,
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


def controller_params(sc: Scenario, name: str) -> dict:
    """Parameters of controller ``name`` in scenario ``sc``.

    The scenario's own controller gets [controller.params]; another one gets
    [controller.baselines.<name>] if present, else the paper preset (where one
    exists) with the scenario's alpha and beta.
    """
    c = sc.controller
    for key, value in c.baselines.items():
        if key not in REGISTRY:
            raise ConfigError(f"{sc.origin}: controller.baselines.{key}: unknown controller; "
                              f"choose from {', '.join(sorted(REGISTRY))}")
        if not isinstance(value, dict):
            raise ConfigError(f"{sc.origin}: controller.baselines.{key} must be a table of parameters")
    if name == c.name:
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
    cls = REGISTRY.get(name)
    if cls is None:
        raise ConfigError(f"{o}: unknown controller {name!r}; choose from {', '.join(sorted(REGISTRY))}")
    preset = params.pop("preset", None)
    from afcontrol.controllers.tuning import DESIGN_KEYS

    design = {k: params.pop(k) for k in DESIGN_KEYS if k in params}
    if design and preset is None:
        raise ConfigError(f"{o}: controller.params.{sorted(design)[0]} is a design bound of preset = 'tuned'")
    if preset is not None:
        from afcontrol.controllers.presets import preset_params

        try:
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
