"""Batched simulation: many rollouts of one robot advanced together, one step at a time.

``simulate_batch(robot, plants, controllers, trajectory, timing, q0s=...)``
returns one :class:`~afcontrol.simulation.Result` per member, equal to what
:func:`~afcontrol.simulation.simulate` gives for that member alone (to about
1e-12). ``run_batch(scenarios)`` does the same from scenario files.

The pieces: :mod:`~afcontrol.simulation.members` (the members' workspaces,
stacked, for their own laws), :mod:`~afcontrol.simulation.plants` (the plants and the ABA route),
:mod:`~afcontrol.simulation.aba` (the articulated-body algorithm and RNEA, members
innermost), :mod:`~afcontrol.simulation.lane_kernels` (numba kernels),
:mod:`~afcontrol.simulation.fused` (the lanes route: tiles of members advanced over
blocks of steps in one numba call), :mod:`~afcontrol.batch.simulator` (the run).
"""

from afcontrol.batch.scenarios import batch_key, run_batch, run_setups_batched
from afcontrol.batch.simulator import simulate_batch
from afcontrol.simulation import fused
from afcontrol.simulation.aba import TreeModel
from afcontrol.simulation.members import BatchController, check_controllers
from afcontrol.simulation.plants import DYNAMICS, PlantBatch

__all__ = ["DYNAMICS", "BatchController", "PlantBatch", "TreeModel", "batch_key", "check_controllers", "run_batch", "run_setups_batched", "simulate_batch"]
