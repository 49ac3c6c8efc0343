"""The fixed-base arms of example-robot-data, found without loading Python robot wrappers.

example-robot-data ships the model files; example-robot-data-loaders knows
where each robot's URDF and SRDF are. We only read those paths here: the models
are built by :func:`afcontrol.model.load_robot` like any other URDF.
"""

from __future__ import annotations

import difflib
import os
from dataclasses import dataclass

from afcontrol.errors import UnknownRobotError


@dataclass(frozen=True)
class ArmInfo:
    """An example-robot-data arm afcontrol knows how to use.

    Attributes:
        name: The example-robot-data name.
        description: One line for ``afcontrol robots``.
        locked: Joints locked by default (grippers, fingers).
    """

    name: str
    description: str
    locked: tuple[str, ...] = ()


#: The arms listed by ``afcontrol robots`` (fixed base, URDF).
ARMS: dict[str, ArmInfo] = {a.name: a for a in (
    ArmInfo("panda", "Franka Emika Panda, 7 arm joints (fingers locked)", ("panda_finger_joint1", "panda_finger_joint2")),
    ArmInfo("ur5", "Universal Robots UR5, 6 joints"),
    ArmInfo("ur10", "Universal Robots UR10, 6 joints"),
    ArmInfo("ur3", "example-robot-data's 'ur3' (it loads the UR5 model), 6 joints"),
    ArmInfo("kinova", "Kinova Jaco j2s6s200, 6 joints (3 continuous)"),
    ArmInfo("xarm7", "UFactory xArm7, 7 joints"),
    ArmInfo("z1", "Unitree Z1, 6 arm joints (gripper locked)", ("jointGripper",)),
    ArmInfo("talos_arm", "PAL Talos left arm, 6 arm joints (gripper locked)", ("gripper_left_joint",)),
    ArmInfo("bravo7_no_ee", "Blueprint Lab Bravo 7, 6 joints (3 continuous)"),
    ArmInfo("finger_edu", "Open Dynamic Robot Initiative finger, 3 joints"),
    ArmInfo("double_pendulum", "double pendulum, 2 joints (its URDF sets all limits to 0)"),
    ArmInfo("double_pendulum_continuous", "double pendulum with continuous joints (nq = 4, nv = 2)"),
    ArmInfo("asr_twodof", "planar two-DoF arm, 2 joints"),
)}


@dataclass(frozen=True)
class RobotFiles:
    """Where an example-robot-data robot's files are.

    Attributes:
        urdf: Absolute path of the URDF.
        package_dir: The folder that holds ``example-robot-data/`` (for ``package://`` meshes).
        srdf: Absolute path of the SRDF, or ``""``.
        posture: Name of the SRDF reference configuration, or ``""``.
    """

    urdf: str
    package_dir: str
    srdf: str
    posture: str


def all_robot_names() -> list[str]:
    """Every name example-robot-data knows (arms or not)."""
    import example_robot_data as erd

    return sorted(erd.ROBOTS)


def robot_files(name: str) -> RobotFiles:
    """Locate the files of an example-robot-data robot.

    Raises:
        UnknownRobotError: the name is unknown (close matches are listed).
    """
    import example_robot_data as erd

    loader = erd.ROBOTS.get(name)
    if loader is None or not loader.urdf_filename or loader.free_flyer:
        # Suggest only names that would load (arms and other fixed-base URDF robots), never the name itself.
        usable = {n for n, ld in erd.ROBOTS.items() if ld.urdf_filename and not ld.free_flyer} | set(ARMS)
        close = difflib.get_close_matches(name, sorted(usable - {name}), n=4, cutoff=0.5)
        hint = f"; close matches: {', '.join(close)}" if close else ""
        why = "is not a fixed-base URDF robot" if loader is not None else "is not an example-robot-data robot"
        raise UnknownRobotError(f"unknown robot {name!r}: it {why} nor an existing file{hint} "
                                f"(`afcontrol robots` lists the arms)")
    sub = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    model_path = os.path.realpath(erd.getModelPath(sub))
    urdf = os.path.join(model_path, sub)
    srdf = ""
    if loader.srdf_filename:
        srdf = os.path.join(model_path, loader.path, loader.srdf_subpath, loader.srdf_filename)
    share = os.path.realpath(os.path.join(model_path, "..", ".."))
    return RobotFiles(urdf=urdf, package_dir=share, srdf=srdf, posture=loader.ref_posture or "")
