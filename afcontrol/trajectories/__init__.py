"""Reference trajectories q_d(t), q̇_d(t), q̈_d(t) for n joints.

Every kind implements :class:`Trajectory`: ``evaluate_into(t, qd, vd, ad)``
(allocation-free, for the control loop), ``evaluate(t)``, ``sample(times)``
(time on axis 0), ``to_dict()`` and a readable ``repr``. Units: rad, rad/s,
rad/s² (revolute joints) and s.

Kinds:
    :class:`PaperTrajectory`: the paper's section 4 reference, [sin t, 2 sin t].
    :class:`Sinusoid`: one sine per joint.
    :class:`SumOfSines`: several sines per joint.
    :class:`Quintic`: rest-to-rest quintic between two poses.
    :class:`Spline`: spline through timed waypoints (rest-to-rest, not-a-knot, or Hermite with velocities).
    :class:`CsvTrajectory`: a :class:`Spline` through the rows of a CSV file (optional ``qd_`` columns).

Each kind declares its scenario ``kind`` and ``keys`` and is registered in
:data:`TRAJECTORIES` below, one line each (:mod:`afcontrol.kinds`).

:func:`check_limits` checks a reference against position and velocity limits.
"""

import afcontrol.numba_cache  # noqa: F401 - before any kernel: their cache stamps cover every kernel file
from afcontrol.trajectories.base import TRAJECTORIES, Trajectory, TrajectoryPoint, TrajectorySamples
from afcontrol.trajectories.checks import check_limits
from afcontrol.trajectories.csv_trajectory import CsvTrajectory
from afcontrol.trajectories.paper import PaperTrajectory
from afcontrol.trajectories.quintic import Quintic
from afcontrol.trajectories.sinusoid import Sinusoid
from afcontrol.trajectories.spline import Spline
from afcontrol.trajectories.sum_of_sines import SumOfSines

TRAJECTORIES.add(PaperTrajectory)
TRAJECTORIES.add(Sinusoid)
TRAJECTORIES.add(Quintic)
TRAJECTORIES.add(Spline)
TRAJECTORIES.add(CsvTrajectory)
TRAJECTORIES.add(SumOfSines)

__all__ = [
    "TRAJECTORIES",
    "CsvTrajectory",
    "PaperTrajectory",
    "Quintic",
    "Sinusoid",
    "Spline",
    "SumOfSines",
    "Trajectory",
    "TrajectoryPoint",
    "TrajectorySamples",
    "check_limits",
]
