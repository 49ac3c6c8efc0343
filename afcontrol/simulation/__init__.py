"""Fixed-step simulation with zero-order hold, and its result object."""

from afcontrol.simulation.result import JOINT_FIELDS, Result
from afcontrol.simulation.simulator import INTEGRATORS, Timing, simulate

__all__ = ["INTEGRATORS", "JOINT_FIELDS", "Result", "Timing", "simulate"]
