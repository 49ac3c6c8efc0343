"""Robot models: load any URDF, lock joints, nominal dynamics M0, h0 (CRBA / RNEA)."""

from afcontrol.model.loading import build_robot, load_robot
from afcontrol.model.robot import JointInfo, RobotModel
from afcontrol.model.robots import ARMS, robot_files

__all__ = ["ARMS", "JointInfo", "RobotModel", "build_robot", "load_robot", "robot_files"]
