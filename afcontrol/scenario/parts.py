"""A scenario's plant parts and reference: each kinded section built through its registry (:mod:`afcontrol.kinds`)."""

from __future__ import annotations

import numpy as np

from afcontrol.errors import ConfigError, ModelError, UnknownNameError
from afcontrol.model import RobotModel, load_robot
from afcontrol.model.structure import joint_mismatch
from afcontrol.plant import DISTURBANCES, ERRORS, FRICTIONS, Disturbance, Friction, Payload, Plant, Scaled, Sum, Zero
from afcontrol.scenario.schema import Scenario, _describe
from afcontrol.trajectories import TRAJECTORIES, Trajectory


def joint_vector(value, n: int, origin: str, key: str) -> np.ndarray:
    items = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
    if not all(isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) for x in items):
        raise ConfigError(f"{origin}: {key} must be a number or a list of {n} numbers (one per joint), "
                          f"got {_describe(value)}")
    a = np.atleast_1d(np.asarray(value, dtype=float))
    if a.shape == (1,):
        a = np.full(n, a[0])
    if a.shape != (n,):
        raise ConfigError(f"{origin}: {key} must be a number or a list of {n} numbers (one per joint), "
                          f"got {a.shape[0]} values")
    return a


def _pose_or_joints(value, sc: Scenario, robot: RobotModel, key: str, seed):
    if not isinstance(value, str):
        return joint_vector(value, robot.nv, sc.origin, key)
    if value != "pose":
        raise ConfigError(f"{sc.origin}: {key} must be 'pose' or numbers, got {value!r}")
    return robot.coordinates(robot.q_ref)


#: Key form -> (value, scenario, robot, dotted key, default seed) -> the plain value the kind receives.
FORM_VALUES = {
    "number": lambda v, sc, robot, key, seed: float(v),
    "integer": lambda v, sc, robot, key, seed: int(v),
    "per_joint": lambda v, sc, robot, key, seed: joint_vector(v, robot.nv, sc.origin, key),
    "per_joint_or_pose": _pose_or_joints,
    "list": lambda v, sc, robot, key, seed: np.asarray(v, float),
    "path": lambda v, sc, robot, key, seed: sc.resolve(v),
    "seed": lambda v, sc, robot, key, seed: int(v) if v is not None else seed,
    "choice": lambda v, sc, robot, key, seed: v,  # the schema checked it against the key's choices
    "terms": lambda v, sc, robot, key, seed: v,  # the class checks the per-joint layout
}


def make_kind(registry, section, sc: Scenario, robot: RobotModel, key: str, tag: str = "kind", seed=None):
    """The object of a kinded section: its registered class's ``from_keys`` on the converted values.

    Args:
        registry: An :class:`afcontrol.kinds.Registry`.
        section: The checked section (a dataclass with ``tag`` and the kind's keys).
        key: Dotted name of the section, for messages ("plant.disturbance[0]").
        seed: Value of a ``"seed"`` key the scenario leaves out.
    """
    kind = getattr(section, tag)
    cls = registry[kind]
    if cls.joints is not None and robot.nv != cls.joints:
        raise ConfigError(f"{sc.origin}: {key}.{tag} = {kind!r} needs a {cls.joints}-joint robot, "
                          f"{robot.name} has {robot.nv}")
    values = {name: FORM_VALUES[k.form](getattr(section, name), sc, robot, f"{key}.{name}", seed)
              for name, k in cls.keys.items()}
    try:
        return cls.from_keys(robot, **values)
    except ConfigError as exc:
        raise ConfigError(f"{sc.origin}: {exc}") from None


def build_trajectory(sc: Scenario, robot: RobotModel) -> Trajectory:
    """The reference named by [trajectory]."""
    return make_kind(TRAJECTORIES, sc.trajectory, sc, robot, "trajectory")


def build_error(sc: Scenario, robot: RobotModel):
    """The parameter error named by [plant.error] (None for "none"); no draw is made here."""
    return make_kind(ERRORS, sc.plant.error, sc, robot, "plant.error")


def build_friction(sc: Scenario, robot: RobotModel) -> Friction | None:
    """The friction named by [plant.friction] (None for "none")."""
    return make_kind(FRICTIONS, sc.plant.friction, sc, robot, "plant.friction", tag="source")


def build_disturbance(sc: Scenario, robot: RobotModel) -> Disturbance:
    """The sum of the [[plant.disturbance]] components, times plant.disturbance_scale (N·m)."""
    p, n, o = sc.plant, robot.nv, sc.origin
    noise_seed = int(np.random.SeedSequence(sc.seed).spawn(2)[1].generate_state(1)[0])
    parts = [make_kind(DISTURBANCES, d, sc, robot, f"plant.disturbance[{i}]", seed=noise_seed + i)
             for i, d in enumerate(p.disturbance)]
    dist = Zero(n) if not parts else (parts[0] if len(parts) == 1 else Sum(tuple(parts)))
    scale = p.disturbance_scale
    if isinstance(scale, str):
        if scale != "inertia":
            raise ConfigError(f"{o}: plant.disturbance_scale must be 'inertia', a number or a list, got {scale!r}")
        dist = Scaled(dist, np.diag(robot.mass_matrix(robot.q_ref)))
    elif not (np.ndim(scale) == 0 and float(scale) == 1.0):
        dist = Scaled(dist, joint_vector(scale, n, o, "plant.disturbance_scale"))
    return dist


def _source(sc: Scenario, src: str) -> str:
    """A robot source of the scenario: a path (relative to the scenario file) or a robot name
    (:func:`afcontrol.model.is_robot_path`, from the scenario's folder)."""
    from afcontrol.model import is_robot_path

    return str(sc.resolve(src)) if is_robot_path(src, base_dir=sc.base_dir) else src


def _gravity(sc: Scenario):
    g = sc.robot.gravity
    if g is not None and not (len(g) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in g)):
        raise ConfigError(f"{sc.origin}: robot.gravity must be 3 numbers (m/s², world frame), got {g!r}")
    return g


def load_robot_of(sc: Scenario, src: str, armature, **kwargs) -> RobotModel:
    """load_robot with [robot]'s meshes and gravity; an armature problem is named as robot.armature."""
    r = sc.robot
    try:
        return load_robot(_source(sc, src), package_dirs=[str(sc.resolve(d)) for d in r.package_dirs],
                          missing_meshes=r.missing_meshes, armature=armature, gravity=_gravity(sc), **kwargs)
    except ModelError as exc:
        if armature is not None and str(exc).startswith("armature"):
            raise ConfigError(f"{sc.origin}: robot.{exc}") from None
        raise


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
        return load_robot_of(sc, r.source, r.armature, joints=r.joints, locked=r.locked, pose=r.pose) if hidden else None
    try:
        truth = load_robot_of(sc, p.source, None, locked=list(robot.locked), pose=dict(robot.locked))
    except UnknownNameError as exc:
        raise ConfigError(f"{o}: plant.source {p.source!r} does not have the joints of {robot.name}: {exc}") from None
    mismatch = joint_mismatch(robot.model, truth.model)
    if mismatch:
        raise ConfigError(f"{o}: plant.source {p.source!r} does not have the joints of {robot.name}: {mismatch}")
    if hidden:
        armature = load_robot_of(sc, r.source, r.armature, joints=r.joints, locked=r.locked, pose=r.pose).model.armature
    else:
        armature = robot.model.armature
    truth.model.armature = np.array(armature, dtype=float)  # the freshly loaded model, shared with nobody
    return truth


def build_plant(sc: Scenario, robot: RobotModel) -> Plant:
    """The true plant named by [plant]; random draws come from the scenario's seed."""
    p = sc.plant
    seeds = np.random.SeedSequence(sc.seed).spawn(2)
    err = build_error(sc, robot)
    truth = build_plant_base(sc, robot)
    friction = build_friction(sc, truth or robot)  # source = "urdf": the true robot's URDF
    dist = build_disturbance(sc, robot)
    payloads = [Payload(pl.link, float(pl.mass), tuple(float(x) for x in pl.offset), float(pl.radius), float(pl.t_on))
                for pl in p.payload]
    return Plant(robot, base=None if truth is None else truth.model, error=err, friction=friction, disturbance=dist,
                 torque_limit=p.torque_limit, payloads=payloads, rng=np.random.default_rng(seeds[0]))


def initial_state(sc: Scenario, robot: RobotModel, qd0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(q0, v0), (n,) each in joint coordinates (rad or m, rad/s or m/s), as [initial] states them.

    ``qd0`` is the reference's q_d(0) (for ``q = "reference"``).
    """
    n, o, init = robot.nv, sc.origin, sc.initial
    if init.q == "reference":
        q0 = np.array(qd0, dtype=float)
    elif init.q == "pose":
        q0 = robot.coordinates(robot.q_ref)
    elif isinstance(init.q, str):
        raise ConfigError(f"{o}: initial.q must be 'reference', 'pose' or a list of {n} numbers, got {init.q!r}")
    else:
        q0 = joint_vector(init.q, n, o, "initial.q")
    if isinstance(init.v, str):
        if init.v != "zero":
            raise ConfigError(f"{o}: initial.v must be 'zero' or a list of {n} numbers, got {init.v!r}")
        v0 = np.zeros(n)
    else:
        v0 = joint_vector(init.v, n, o, "initial.v")
    return q0, v0
