"""Fixed-step simulation with zero-order hold, and its result object."""

import afcontrol.numba_cache  # noqa: F401 - before any kernel: their cache stamps cover every kernel file
from afcontrol.simulation.result import JOINT_FIELDS, Result
from afcontrol.simulation.damping import INTEGRATORS
from afcontrol.simulation.simulator import Timing, simulate

__all__ = ["INTEGRATORS", "JOINT_FIELDS", "Result", "Timing", "simulate"]
