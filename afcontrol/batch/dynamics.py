"""The B true plants of a batch: friction, torque limits, disturbances and forward dynamics.

Every member's plant acceleration is the single run's

    q̈_b = ABA_b(q_b, q̇_b, τ_total,b),   τ_total = sat(τ) + τ_d − τ_f(q̇)      (plant eq. 1)

computed by one of four routes (chosen by ``dynamics``):

* ``"lanes"``: :mod:`afcontrol.batch.aba`, the articulated-body algorithm in
  numba with the members innermost (vectorized across them), each member with
  its own inertias: one pass for the whole batch whatever the parameter
  errors. For trees of revolute and prismatic joints (vector-space robots);
  measured 0.21 µs per member and evaluation on the 2-link arm against 0.45
  µs for ``abaInParallel``, 0.95 against 1.6 µs on the Panda.
* ``"grouped"``: members whose plant models are identical share a
  ``pin.ModelPool`` and one ``pin.abaInParallel`` call; a member with a model
  of its own calls ``pin.aba`` on its plant, exactly as the single simulator.
* ``"scaled"``: for plants that differ from the nominal model by a
  :class:`~afcontrol.plant.ScaleError` only (M = (1+p) M0, h = (1+p) h0, no
  armature, no base model of their own), ABA_p(q, q̇, τ) = ABA_0(q, q̇, τ / (1+p)): one ``abaInParallel``
  call on the nominal model for the whole batch, whatever the p's.
* ``"auto"`` (default): ``"lanes"`` when the joints allow it, else ``"scaled"``
  when it applies and the plants are not all the same model, else ``"grouped"``.

Only a "grouped" member with a model of its own is bit-identical to the
single simulator's ``pin.aba`` (LOCAL convention): ``pin.abaInParallel`` uses
the WORLD convention, the lanes route its own operation order; all agree to about 1e-15 relative per evaluation and
the runs far below 1e-9 (measured in ``tests/test_batch.py``). Pinocchio's
pools hold one model per *thread*, not per batch column, so with Pinocchio
members with different models cannot share one pool call except through the
scaling identity above.
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin

from afcontrol.errors import SimulationError
from afcontrol.plant import ScaleError
from afcontrol.simulation.simulator import disturbance_table as plant_disturbance_table

DYNAMICS = ("auto", "lanes", "grouped", "scaled")


def _model_key(model) -> bytes:
    parts = [np.asarray(model.armature, float), np.asarray(model.gravity.linear, float)]
    for i in range(1, model.njoints):
        I = model.inertias[i]
        parts.append(np.concatenate([[I.mass], np.asarray(I.lever, float), np.asarray(I.inertia, float).ravel()]))
    return np.concatenate(parts).tobytes()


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
        dynamics: "auto", "grouped" or "scaled" (see the module docstring).
        threads: Threads of each ``abaInParallel`` call.

    Attributes:
        route: The route in use, "lanes", "grouped" or "scaled".
        PP: (3, B, n): torque limits (0 = none), viscous and Coulomb friction coefficients.
        SMOOTH: Coulomb smoothing (B,); SCALE: 1 + p for "scaled", else 1 (B,).
        didx: Index of each member's disturbance among the distinct ones, (B,).
        tree: On the "lanes" route, the members' :class:`~afcontrol.batch.aba.TreeModel`; else None.
        groups: For "grouped": lists of member indices sharing one model.
    """

    def __init__(self, robot, plants, dynamics: str = "auto", threads: int = 1):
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
        self.B, self.n, self.threads = B, n, threads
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

        groups: dict[bytes, list[int]] = {}
        for b, p in enumerate(self.plants):
            groups.setdefault(_model_key(p.model), []).append(b)
        self.groups = list(groups.values())
        scalable = (not np.any(np.asarray(robot.model.armature) != 0.0)
                    and all(p.base_is_nominal and (p.error is None or type(p.error) is ScaleError)
                            for p in self.plants))
        if dynamics == "scaled" and not scalable:
            raise SimulationError("dynamics='scaled' needs plants that differ from the nominal model by a "
                                  "ScaleError only (and no armature)")
        self.tree = None
        if dynamics in ("auto", "lanes"):
            from afcontrol.batch.aba import TreeModel

            try:
                self.tree = TreeModel(robot.model, [p.model for p in self.plants])
            except SimulationError:
                if dynamics == "lanes":
                    raise
        if self.tree is not None:
            self.route = "lanes"
        elif dynamics == "scaled" or (dynamics == "auto" and scalable and len(self.groups) > 1):
            self.route = "scaled"
        else:
            self.route = "grouped"
        self.SCALE = np.ones(B)
        self._pools, self._singles = [], []
        if self.route == "lanes":
            pass
        elif self.route == "scaled":
            self.SCALE[:] = [1.0 if p.error is None else 1.0 + p.error.p for p in self.plants]
            self._pools = [(None, pin.ModelPool(robot.model, threads))]
        else:
            for idx in self.groups:
                if len(idx) == 1:
                    self._singles.append(idx[0])
                else:
                    sel = None if len(idx) == B else np.array(idx)
                    self._pools.append((sel, pin.ModelPool(self.plants[idx[0]].model, threads)))

    @property
    def n_disturbances(self) -> int:
        """How many distinct disturbances the batch tabulates."""
        return len(self._dist_plants)

    def disturbance_table(self, t0: float, steps: int, n_sub: int, h: float) -> np.ndarray:
        """τ_d at every stage time of the next ``steps`` control periods: (steps, n_sub, 3, U, n), N·m."""
        tabs = [plant_disturbance_table(p, t0, steps, n_sub, h) for p in self._dist_plants]
        return np.ascontiguousarray(np.stack(tabs, axis=3))

    def aba_into(self, Q, V, TT, A) -> None:
        """A[b] = ABA_b(Q[b], V[b], TT[b]) for every member; all (B, n), TT already divided by SCALE."""
        if self.tree is not None:
            self.tree.aba_into(Q, V, TT, A)
            return
        th = self.threads
        for sel, pool in self._pools:
            if sel is None:
                pin.abaInParallel(th, pool, Q.T, V.T, TT.T, A.T)
            else:
                Ag = np.zeros((sel.size, self.n))
                pin.abaInParallel(th, pool, Q[sel].T, V[sel].T, TT[sel].T, Ag.T)
                A[sel] = Ag
        for b in self._singles:
            p = self.plants[b]
            A[b] = pin.aba(p.model, p.data, Q[b], V[b], TT[b])

    def __repr__(self) -> str:
        return (f"PlantBatch(B={self.B}, route={self.route!r}, models={len(self.groups)}, "
                f"disturbances={self.n_disturbances})")
