"""The B true plants of a batch: friction, torque limits, disturbances and forward dynamics.

Every member's plant acceleration is the single run's

    q̈_b = ABA_b(q_b, q̇_b, τ_total,b),   τ_total = sat(τ) + τ_d − τ_f(q̇)      (plant eq. 1)

computed by :mod:`afcontrol.simulation.aba`, the articulated-body algorithm in
numba with the members innermost (vectorized across them), each member with
its own inertias: one pass for the whole batch whatever the parameter errors
(the "lanes" route). For trees of revolute and prismatic joints
(vector-space robots); measured 0.21 µs per member and evaluation on the
2-link arm against 0.45 µs for ``abaInParallel``, 0.95 against 1.6 µs on the
Panda. It agrees with ``pin.aba`` to about 1e-15 relative per evaluation and
the runs far below 1e-9 (measured in ``tests/test_batch.py``). (Pinocchio's
pools hold one model per *thread*, not per batch member, so members with
different models cannot share one ``abaInParallel`` call.)
"""

from __future__ import annotations

import json

import numpy as np

from afcontrol.errors import SimulationError
from afcontrol.simulation.aba import TreeModel
from afcontrol.simulation.stops import disturbance_table as plant_disturbance_table

DYNAMICS = ("auto", "lanes")


def _disturbance_key(d):
    """JSON of the disturbance for the library's own (pure, seeded) classes; identity otherwise."""
    def known(x):
        if type(x).__module__ != "afcontrol.plant.disturbance":
            return False
        subs = getattr(x, "parts", None) or ([x.base] if hasattr(x, "base") else [])
        return all(known(s) for s in subs)

    return json.dumps(d.to_dict(), sort_keys=True) if known(d) else ("id", id(d))


class PlantBatch:
    """The B plants, packed.

    Args:
        robot: The nominal model (the plants were built from an equal one).
        plants: B :class:`~afcontrol.plant.Plant` objects (no payloads).
        dynamics: "auto" or "lanes" (the same: the one route).

    Attributes:
        route: "lanes".
        PP: (3, B, n): torque limits (0 = none), viscous and Coulomb friction coefficients.
        SMOOTH: Coulomb smoothing (B,).
        didx: Index of each member's disturbance among the distinct ones, (B,).
        tree: The members' :class:`~afcontrol.simulation.aba.TreeModel`.

    Raises:
        SimulationError: A payload event, a joint count that is not the robot's, or a joint the lanes ABA
            does not evaluate.
    """

    def __init__(self, robot, plants, dynamics: str = "auto"):
        if dynamics not in DYNAMICS:
            raise SimulationError(f"dynamics must be one of {', '.join(map(repr, DYNAMICS))}, got {dynamics!r}")
        self.plants = list(plants)
        B, n = len(self.plants), robot.nv
        for b, p in enumerate(self.plants):
            if p.nv != n:
                raise SimulationError(f"plant {b} has {p.nv} joints, the robot has {n}")
            if p.payloads:
                raise SimulationError(f"batched simulation does not support payload events (plant {b} has "
                                      f"{len(p.payloads)}); simulate that member alone")
        self.B, self.n = B, n
        self.PP = np.ascontiguousarray(np.stack([np.stack([p.torque_limit, p.friction.viscous, p.friction.coulomb])
                                                 for p in self.plants], axis=1), dtype=float)
        self.SMOOTH = np.array([p.friction.smoothing for p in self.plants], dtype=float)
        keys, self._dist_plants, didx = {}, [], []
        for p in self.plants:
            k = _disturbance_key(p.disturbance)
            if k not in keys:
                keys[k] = len(self._dist_plants)
                self._dist_plants.append(p)
            didx.append(keys[k])
        self.didx = np.array(didx, dtype=np.int64)
        self.tree = TreeModel(robot.model, [p.model for p in self.plants])
        self.route = "lanes"

    @property
    def n_disturbances(self) -> int:
        """How many distinct disturbances the batch tabulates."""
        return len(self._dist_plants)

    def disturbance_table(self, t0: float, steps: int, n_sub: int, h: float) -> np.ndarray:
        """τ_d at every stage time of the next ``steps`` control periods: (steps, n_sub, 3, U, n), N·m."""
        tabs = [plant_disturbance_table(p, t0, steps, n_sub, h) for p in self._dist_plants]
        return np.ascontiguousarray(np.stack(tabs, axis=3))

    def __repr__(self) -> str:
        return f"PlantBatch(B={self.B}, route={self.route!r}, disturbances={self.n_disturbances})"
