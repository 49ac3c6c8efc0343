"""Load a robot from a URDF file, a URDF string or an example-robot-data name."""

from __future__ import annotations

import difflib
import logging
import os
from pathlib import Path

import numpy as np
import pinocchio as pin

from afcontrol.errors import MimicError, ModelError, UnknownNameError
from afcontrol.model.mimic import MimicJoint, mass_matrix
from afcontrol.model.robot import RobotModel
from afcontrol.model.robots import ARMS, robot_files
from afcontrol.model.urdf_source import UrdfSource, parse_urdf, read_urdf_file

log = logging.getLogger("afcontrol.model")


def load_robot(source: str | os.PathLike, *, joints=None, locked=None, pose=None, package_dirs=(),
               missing_meshes: str = "error", base_dir=None, armature=None, gravity=None) -> RobotModel:
    """Build the nominal model of an arm.

    Args:
        source: A URDF file path, a URDF XML string (starting with ``<``), or
            an example-robot-data name (``"panda"``, ``"ur5"``, ...; see
            :data:`afcontrol.model.robots.ARMS`).
        joints: Names of the joints to control; every other movable joint is
            locked. Default: all movable joints except the robot's default
            locked ones (panda's fingers, ...).
        locked: Names of joints to lock (alternative to ``joints``).
        pose: ``{joint name: value}`` overriding the reference pose (rad or m)
            at which locked joints are held and runs start by default.
        package_dirs: Extra folders searched first for ``package://`` meshes
            (then the URDF's ancestors, ``ROS_PACKAGE_PATH``, ``AMENT_PREFIX_PATH``:
            see :mod:`afcontrol.model.urdf_source`).
        missing_meshes: What a mesh that is missing or not a mesh file does:
            ``"error"`` (default: raise, naming all of them), ``"warn"`` (drop
            it, one warning on the ``afcontrol.model`` logger naming all of
            them) or ``"skip"`` (drop it silently). Dropped meshes are listed
            in ``RobotModel.missing_meshes`` / ``rejected_meshes``; viewers
            draw simple geometry instead; dynamics need no meshes.
        base_dir: Folder for relative mesh paths of an XML string.
        armature: Rotor inertia added to each controlled joint's diagonal of
            M(q) (kg·m² or kg): a number (every joint), a list of nv numbers, or
            ``"srdf"`` for the rotor parameters of an example-robot-data SRDF
            (armature = rotor inertia × gear ratio², Pinocchio's convention).
            Default: what the Pinocchio model carries (zero from a URDF).
        gravity: Gravity vector (3,), m/s², in the world frame; default
            Pinocchio's (0, 0, −9.81).

    Raises:
        ModelFileNotFoundError, MeshNotFoundError, ModelError,
        UnknownRobotError, UnknownNameError: with a message naming the problem.
    """
    text = os.fspath(source) if isinstance(source, os.PathLike) else source
    if not isinstance(text, str):
        raise TypeError(f"source must be a path, a URDF string or a robot name, got {type(source).__name__}")
    srdf, posture, default_locked = "", "", ()
    if isinstance(package_dirs, (str, os.PathLike)):  # one folder, not a sequence of characters
        package_dirs = (package_dirs,)
    if text.lstrip().startswith("<"):
        src = parse_urdf(text, origin="<string>", base_dir=base_dir, package_dirs=package_dirs,
                         missing_meshes=missing_meshes)
        name = src.name or "robot"
    elif is_robot_path(text):
        src = read_urdf_file(text, package_dirs=package_dirs, missing_meshes=missing_meshes)
        name = src.name or Path(text).stem
    else:
        files = robot_files(text)
        src = read_urdf_file(files.urdf, package_dirs=(files.package_dir, *package_dirs),
                             missing_meshes=missing_meshes)
        src = UrdfSource(**{**src.__dict__, "origin": f"example-robot-data:{text} ({files.urdf})"})
        name, srdf, posture = text, files.srdf, files.posture
        default_locked = ARMS[text].locked if text in ARMS else ()
    robot = build_robot(src, name=name, joints=joints, locked=locked, pose=pose, srdf=srdf, posture=posture,
                        default_locked=default_locked, missing_meshes=missing_meshes,
                        armature=armature, gravity=gravity)
    report = robot.mesh_report
    if report and missing_meshes == "warn":
        log.warning("%s; going on without them (dynamics need no meshes; a viewer draws simple geometry)", report)
    return robot


#: File suffixes of a URDF (compared in lower case).
URDF_SUFFIXES = (".urdf", ".xml")


def is_robot_path(source: str, base_dir=None) -> bool:
    """Whether a robot source names a URDF file rather than an example-robot-data robot.

    The one rule every command, scenario and loader uses: a path ends in
    ``.urdf`` or ``.xml`` (any case), holds a path separator, or names an
    existing file (relative to ``base_dir``, default the working folder; a
    folder does not count). Anything else is a robot name.
    """
    if Path(source).suffix.lower() in URDF_SUFFIXES or "/" in source or os.sep in source:
        return True
    return (Path(base_dir) / source).is_file() if base_dir is not None else os.path.isfile(source)


def build_robot(src: UrdfSource, *, name: str, joints=None, locked=None, pose=None, srdf: str = "",
                posture: str = "", default_locked=(), missing_meshes: str = "error", armature=None,
                gravity=None) -> RobotModel:
    """Build a :class:`RobotModel` from a checked :class:`UrdfSource` (see :func:`load_robot`)."""
    with _captured_stderr() as said:
        try:
            full = pin.buildModelFromXML(src.xml)  # every joint on its own: the mimics are applied after locking
            error = None
        except (RuntimeError, ValueError) as exc:
            error = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if error is not None:
        detail = " ".join(line.strip() for line in said.text.splitlines() if line.strip())
        raise ModelError(f"Pinocchio cannot build {src.origin}: {error}" + (f" (urdfdom: {detail})" if detail else ""))
    if full.nv == 0:
        raise ModelError(f"{src.origin} has no movable joint (every joint is fixed); afcontrol needs at least one")
    src, visual = _visual_geometry(full, src, missing_meshes)
    q_ref = pin.neutral(full)
    if srdf and posture:
        pin.loadReferenceConfigurations(full, srdf, False)
        if posture in full.referenceConfigurations:
            q_ref = np.array(full.referenceConfigurations[posture])
    movable = [full.names[j] for j in range(1, full.njoints)]
    followers = {m.name: m for m in _mimic_joints(full, src)}
    to_lock = _joints_to_lock(movable, followers, joints, locked, default_locked)
    if pose:
        _check_names(list(pose), movable, "joint")
        for jname, value in pose.items():
            value = float(value)
            if not np.isfinite(value):
                raise ModelError(f"pose of joint {jname!r} must be finite, got {value}")
            if jname in followers:
                continue  # checked below, against its leader's pose
            jm = full.joints[full.getJointId(jname)]
            if jm.nq == 2:
                q_ref[jm.idx_q:jm.idx_q + 2] = (np.cos(value), np.sin(value))
            else:
                q_ref[jm.idx_q] = value
    for m in followers.values():  # a follower sits where its leader puts it
        want = m.position(q_ref[full.joints[full.getJointId(m.leader)].idx_q])
        if pose and m.name in pose and abs(float(pose[m.name]) - want) > 1e-9 * max(1.0, abs(want)):
            raise MimicError(f"pose of joint {m.name!r} is {float(pose[m.name]):g}, but it mimics {m.leader!r} "
                             f"({m.law}) and sits at {want:g}; give its leader's pose only")
        q_ref[full.joints[full.getJointId(m.name)].idx_q] = want
    if all(n in to_lock for n in movable if n not in followers):
        raise ModelError(f"every movable joint of {src.origin} would be locked; control at least one")
    to_lock += [f for f, m in followers.items() if m.leader in set(to_lock)]  # held with their leader
    lock_ids = [full.getJointId(n) for n in to_lock]
    locked_values = {}
    for n in to_lock:
        jm = full.joints[full.getJointId(n)]
        locked_values[n] = float(q_ref[jm.idx_q]) if jm.nq == 1 else float(np.arctan2(q_ref[jm.idx_q + 1], q_ref[jm.idx_q]))
    model, visual = _reduced_model(full, visual, lock_ids, q_ref) if lock_ids else (full, visual)
    free = tuple(m for m in followers.values() if m.name not in set(to_lock))
    for m in free:
        model = _as_mimic(model, m, src.origin)
    q_red = np.concatenate([q_ref[full.joints[full.getJointId(model.names[j])].idx_q:
                                  full.joints[full.getJointId(model.names[j])].idx_q + model.joints[j].nq]
                            for j in range(1, model.njoints) if model.joints[j].nq > 0])
    model.name = name
    if armature is not None:
        model.armature = _armature(armature, model, srdf, src.origin)
    if gravity is not None:
        model.gravity = pin.Motion(_gravity(gravity), np.zeros(3))
    robot = RobotModel(model, visual, name=name, origin=src.origin, urdf_xml=src.xml, q_ref=q_red,
                      locked=locked_values, missing_meshes=src.missing_meshes,
                      has_visual_meshes=src.has_visual_meshes, package_dirs=src.package_dirs,
                      rejected_meshes=src.rejected_meshes, mimic=free)
    _check_inertia_matrix(model, q_red, src.origin)
    return robot


def _joints_to_lock(movable, followers, joints, locked, default_locked) -> list[str]:
    """The joints to lock (followers not included: they are held with their leader), from ``joints`` or ``locked``.

    Raises:
        ModelError, UnknownNameError: both given, an empty ``joints``, an unknown name.
        MimicError: a follower in ``joints``, or in ``locked`` without its leader.
    """
    if joints is not None and locked is not None:
        raise ModelError("give either joints (the ones to control) or locked (the ones to hold), not both")
    if joints is not None:
        _check_names(joints, movable, "joint")
        if len(joints) == 0:
            raise ModelError("joints is empty: name at least one joint to control")
        for n in joints:
            if n in followers:
                m = followers[n]
                raise MimicError(f"joint {n!r} mimics {m.leader!r} ({m.law}): it moves with its leader and is not "
                                 f"a controlled joint; control {m.leader!r} instead")
        return [n for n in movable if n not in set(joints) and n not in followers]
    if locked is not None:
        _check_names(locked, movable, "joint")
        for n in locked:
            if n in followers and followers[n].leader not in set(locked):
                m = followers[n]
                raise MimicError(f"joint {n!r} mimics {m.leader!r} ({m.law}) and cannot be locked on its own; "
                                 f"lock {m.leader!r}, which holds its followers with it")
        return [n for n in locked if n not in followers]
    return [n for n in default_locked if n in movable and n not in followers]


def _mimic_joints(full: pin.Model, src: UrdfSource) -> list[MimicJoint]:
    """The URDF's mimic joints (``src.mimics``) with their own limits and dynamics, read from the plain model."""
    out = []
    for name, leader, k, c in src.mimics:
        jm = full.joints[full.getJointId(name)]
        iq, iv = jm.idx_q, jm.idx_v
        lo, hi = float(full.lowerPositionLimit[iq]), float(full.upperPositionLimit[iq])
        if lo == hi == 0.0:
            lo, hi = -np.inf, np.inf
        out.append(MimicJoint(name, leader, k, c, "prismatic" if jm.shortname().startswith("JointModelP") else "revolute",
                              lo, hi, float(full.velocityLimit[iv]) or np.inf, float(full.damping[iv]),
                              float(full.friction[iv])))
    return out


def _as_mimic(model: pin.Model, m: MimicJoint, origin: str) -> pin.Model:
    """``model`` with joint ``m.name`` turned into a mimic of ``m.leader`` (Pinocchio's ``transformJointIntoMimic``)."""
    lid, fid = model.getJointId(m.leader), model.getJointId(m.name)
    if lid > fid:
        raise MimicError(f"{origin}: joint {m.name!r} mimics {m.leader!r}, which comes after it in Pinocchio's joint "
                         f"order (depth-first over the tree); Pinocchio needs a leader before its followers")
    return pin.transformJointIntoMimic(model, lid, fid, m.multiplier, m.offset)


def _visual_geometry(full: pin.Model, src: UrdfSource, missing_meshes: str):
    """``(source, visual GeometryModel)``; a mesh file Pinocchio's loader cannot read is dropped or raises.

    :func:`~afcontrol.model.urdf_source.mesh_file_problem` only looks at a
    file's first bytes; a file that looks like a mesh but does not parse is
    found here (the loader names it), and handled as ``missing_meshes`` says.
    """
    while True:
        try:
            with _captured_stderr():
                return src, pin.buildGeomFromUrdfString(full, src.xml, pin.GeometryType.VISUAL,
                                                        package_dirs=list(src.package_dirs))
        except (RuntimeError, ValueError) as exc:
            text = str(exc)
            bad = next((m for m in src.meshes if m in text), None)
            if bad is None:
                first = " ".join(text.split())
                raise ModelError(f"Pinocchio cannot load the visual geometry of {src.origin}: {first}") from None
            why = "(the mesh loader cannot read it)"
            if missing_meshes == "error":
                raise ModelError(f"{src.origin}: mesh {bad} is not a mesh file {why}") from None
            src = _without_mesh(src, bad, why)


def _without_mesh(src: UrdfSource, path: str, why: str) -> UrdfSource:
    """``src`` with every ``<visual>``/``<collision>`` that uses the mesh file ``path`` removed."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(src.xml)
    for link in root.findall("link"):
        for kind in ("visual", "collision"):
            for el in list(link.findall(kind)):
                mesh = el.find("geometry/mesh")
                if mesh is not None and mesh.get("filename") == path:
                    link.remove(el)
    return UrdfSource(**{**src.__dict__, "xml": ET.tostring(root, encoding="unicode"),
                         "meshes": tuple(m for m in src.meshes if m != path),
                         "rejected_meshes": (*src.rejected_meshes, (path, why))})


def _reduced_model(full: pin.Model, visual, lock_ids, q_ref):
    """``pin.buildReducedModel`` that also works when a link and a joint share a name.

    Pinocchio looks the locked joints' frames up by name alone and fails
    ("Several frames match the filter") when a link has the same name (legal
    URDF). The clashing link frames get a unique name for the call and their
    own back afterwards.
    """
    joint_names = set(full.names)
    renamed = {}
    for i, frame in enumerate(full.frames):
        if frame.type != pin.FrameType.JOINT and frame.name in joint_names:
            tmp = f"{frame.name}__afcontrol_link_{i}"
            renamed[tmp] = frame.name
            full.frames[i].name = tmp
    try:
        model, visual = pin.buildReducedModel(full, visual, lock_ids, q_ref)
    finally:
        for i, frame in enumerate(full.frames):
            if frame.name in renamed:
                full.frames[i].name = renamed[frame.name]
    for i, frame in enumerate(model.frames):
        if frame.name in renamed:
            model.frames[i].name = renamed[frame.name]
    return model, visual


def _armature(spec, model, srdf: str, origin: str) -> np.ndarray:
    """The armature vector (nv,) of a spec: a number, nv numbers, or "srdf" (rotor parameters)."""
    if isinstance(spec, str):
        if spec != "srdf":
            raise ModelError(f"armature must be a number, a list of {model.nv} numbers or 'srdf', got {spec!r}")
        if not srdf:
            raise ModelError(f"armature = 'srdf' but {origin} comes with no SRDF (only example-robot-data robots do)")
        m = pin.Model(model)
        try:
            pin.loadRotorParameters(m, srdf, False)
        except (RuntimeError, ValueError):  # Pinocchio: "no rotor params found in the SRDF file"
            pass
        values = np.asarray(m.rotorInertia, float) * np.asarray(m.rotorGearRatio, float) ** 2
        if not np.any(values > 0):
            raise ModelError(f"armature = 'srdf' but {srdf} gives no rotor parameters for the controlled joints")
        return values
    a = np.atleast_1d(np.asarray(spec, dtype=float))
    if a.shape == (1,):
        a = np.full(model.nv, a[0])
    if a.shape != (model.nv,):
        raise ModelError(f"armature must be a number or a list of {model.nv} numbers (one per controlled joint), "
                         f"got {a.shape[0]} values")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ModelError(f"armature must be finite and >= 0 (kg·m² or kg), got {a.tolist()}")
    return a


def _gravity(g) -> np.ndarray:
    a = np.asarray(g, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ModelError(f"gravity must be 3 finite numbers (m/s², world frame), got {np.asarray(g).tolist()}")
    return a


def _check_inertia_matrix(model, q, origin: str) -> None:
    """Refuse a model whose M(q_ref) is singular (a moving link with no mass, e.g. no <inertial>)."""
    M = mass_matrix(model, model.createData(), q)
    diag = np.diag(M)
    scale = max(float(np.abs(diag).max()), 1e-300)
    dead = [model.names[j] for j in range(1, model.njoints)
            if model.joints[j].nv > 0 and diag[model.joints[j].idx_v] <= 1e-12 * scale]
    if dead or np.linalg.eigvalsh(M)[0] <= 1e-14 * scale:
        which = f": joint(s) {', '.join(repr(d) for d in dead)} move no mass" if dead else ""
        raise ModelError(f"{origin}: the mass matrix M0 is singular at the reference pose{which} "
                         f"(a moving link without <inertial>?); every controlled joint must move some inertia")


class _captured_stderr:
    """Capture what C++ code writes to file descriptor 2 (urdfdom prints its complaints there)."""

    def __enter__(self):
        import tempfile

        self.text = ""
        try:
            self._file = tempfile.TemporaryFile(mode="w+b")
            self._saved = os.dup(2)
            os.dup2(self._file.fileno(), 2)
        except OSError:  # no usable fd 2: capture nothing
            self._file = None
        return self

    def __exit__(self, *exc):
        if self._file is not None:
            os.dup2(self._saved, 2)
            os.close(self._saved)
            self._file.seek(0)
            self.text = self._file.read().decode("utf-8", "replace")
            self._file.close()
        return False


def _check_names(names, allowed, what: str) -> None:
    if isinstance(names, str):
        raise ModelError(f"{what} names must be a list of names, got the string {names!r}")
    for n in names:
        if n not in allowed:
            close = difflib.get_close_matches(str(n), allowed, n=3, cutoff=0.5)
            hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
            raise UnknownNameError(f"unknown {what} {n!r}{hint}; the model's movable joints are: {', '.join(allowed)}")
