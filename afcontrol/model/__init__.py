"""Robot models: load any URDF, lock joints, nominal dynamics M0, h0 (CRBA / RNEA); spatial algebra for kernels."""

import afcontrol.numba_cache  # noqa: F401 - before any kernel: their cache stamps cover every kernel file

from afcontrol.model.loading import URDF_SUFFIXES, build_robot, is_robot_path, load_robot
from afcontrol.model.robot import JointInfo, RobotModel
from afcontrol.model.robots import ARMS, robot_files

__all__ = ["ARMS", "JointInfo", "RobotModel", "URDF_SUFFIXES", "build_robot", "is_robot_path", "load_robot",
           "robot_files"]
