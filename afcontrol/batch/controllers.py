"""B controllers of one type, packed into arrays and stepped together.

A :class:`BatchController` takes B built controllers (same class, same nominal
robot, possibly different gains), resets them, copies their parameters and
state into batch arrays, and computes all B torques per control step:

    u_b = (controller law of member b)           one numba kernel for the batch (:attr:`LAW`)
    τ_b = rnea0(q_b, q̇_b, u_b) = h0 + M0 u_b      (eq. 4) one ``pin.rneaInParallel`` call
                                                   (:meth:`compute`), or the lanes RNEA of
                                                   :mod:`afcontrol.batch.fused`

Each member's arithmetic is that of its controller's ``compute`` (the same
kernels; the adaptive fuzzy law uses the single-run controller's fuzzy
kernels and weight layout), so the laws' outputs equal the single-run
controllers' bit for bit given the same inputs; τ agrees to rounding (RNEA
conventions). Stopped members are skipped, so they keep the state of the
step where they stopped. :meth:`write_back` stores the final state (θ,
diagnostics, τ) into the original controllers.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np
import pinocchio as pin

from afcontrol.batch import kernels as bk
from afcontrol.controllers import AdaptiveFuzzyController, ComputedTorque, RobustController
from afcontrol.controllers.adaptive_fuzzy import QD_SOURCES, QDD_SOURCES, SWITCHING
from afcontrol.errors import SimulationError
from afcontrol.fuzzy.kernels import outer_work_size


class BatchController(ABC):
    """B controllers of one class advanced in lock-step.

    Args:
        controllers: B >= 1 controllers of class :attr:`kind`, built on models
            equal to ``robot.model``.
        robot: The nominal :class:`~afcontrol.model.RobotModel`.
        threads: Threads of the ``rneaInParallel`` call.
        checked: The members were already checked (:meth:`check_members`, e.g. by :func:`batch_class`).

    Attributes:
        controllers: The members, in order.
        B, n: Batch size and joint count.
        DIAG: Latest diagnostics, (B, D), each row laid out as the members' ``diag``.
        U: Latest outer-loop accelerations u, (B, n), rad/s².
        TAU: Latest torques τ, (B, n), N·m (rows contiguous; ``TAU.T`` is column-major).
    """

    kind: ClassVar[type] = object

    def __init__(self, controllers, robot, threads: int = 1, checked: bool = False):
        self.controllers = list(controllers)
        self.B = len(self.controllers)
        self.n = robot.nv
        self.name = self.controllers[0].name
        self.diag_layout = dict(self.controllers[0].diag_layout)
        for c in self.controllers:
            c.reset()
        self.DIAG = np.ascontiguousarray(np.stack([c.diag for c in self.controllers]))
        self.U = np.zeros((self.B, self.n))
        self.TAU = np.zeros((self.B, self.n))
        self._threads = threads
        self._model = robot.model
        self._pool = None  # made by the first compute() (the fused lanes route never calls it)
        if not checked:
            type(self).check_members(self.controllers)
        self._pack()

    @abstractmethod
    def _pack(self) -> None:
        """Copy the members' parameters and state into batch arrays."""

    #: The law's numba kernel: LAW(Q, V, q_d, q̇_d, q̈_d, *law_args(), active, DIAG, U).
    LAW = None

    @abstractmethod
    def law_args(self) -> tuple:
        """The batch arrays the law's kernel takes between the reference and (DIAG, U)."""

    @classmethod
    def check_members(cls, controllers) -> None:
        """Refuse members that cannot share one batch (beyond being of :attr:`kind`); nothing by default."""

    def _law(self, Q, V, qd, vd, ad, active) -> None:
        """Fill U and DIAG of the active members for states Q, V (B, n) and the shared reference (n,)."""
        type(self).LAW(Q, V, qd, vd, ad, *self.law_args(), active, self.DIAG, self.U)

    def compute(self, Q, V, qd, vd, ad, active=None) -> np.ndarray:
        """τ (B, n), N·m, for measured Q, V (B, n) and the reference q_d, q̇_d, q̈_d (n,).

        ``active`` (B,) bool (default all): the members to compute; the others
        keep their state and their last τ. Returns the internal buffer
        :attr:`TAU`, overwritten by the next call.
        """
        if active is None:
            active = np.ones(self.B, dtype=np.bool_)
        stopped = None if active.all() else ~active
        held = None if stopped is None else self.TAU[stopped]
        self._law(Q, V, qd, vd, ad, active)
        if self._pool is None:
            self._pool = pin.ModelPool(self._model, self._threads)
        pin.rneaInParallel(self._threads, self._pool, Q.T, V.T, self.U.T, self.TAU.T)
        if stopped is not None:
            self.TAU[stopped] = held
        return self.TAU

    def write_back(self) -> None:
        """Store the final diagnostics (and adaptive state) into the member controllers."""
        for b, c in enumerate(self.controllers):
            c.diag[:] = self.DIAG[b]
            c.tau[:] = self.TAU[b]

    def __repr__(self) -> str:
        return f"{type(self).__name__}(B={self.B}, n={self.n}, {self.name})"


def _stack(values) -> np.ndarray:
    return np.ascontiguousarray(np.stack([np.asarray(v, dtype=float) for v in values]))


class BatchComputedTorque(BatchController):
    """:class:`~afcontrol.controllers.ComputedTorque` for B members (α, β may differ)."""

    kind = ComputedTorque
    LAW = bk.computed_torque_batch

    def _pack(self):
        cs = self.controllers
        self.ALPHA = _stack([c.alpha for c in cs])
        self.BETA = _stack([c.beta for c in cs])

    def law_args(self):
        return self.ALPHA, self.BETA


class BatchRobust(BatchController):
    """:class:`~afcontrol.controllers.RobustController` for B members (α, β, Q, ρ, γ may differ)."""

    kind = RobustController
    LAW = bk.robust_batch

    def _pack(self):
        cs = self.controllers
        self.ALPHA = _stack([c.alpha for c in cs])
        self.BETA = _stack([c.beta for c in cs])
        self.P21 = _stack([c.P21 for c in cs])
        self.P22 = _stack([c.P22 for c in cs])
        self.RHO = np.array([c.rho for c in cs], dtype=float)
        self.GAMMA = np.array([c.gamma for c in cs], dtype=float)

    def law_args(self):
        return self.ALPHA, self.BETA, self.P21, self.P22, self.RHO, self.GAMMA


class BatchAdaptiveFuzzy(BatchController):
    """:class:`~afcontrol.controllers.AdaptiveFuzzyController` for B members.

    Gains, switching function, μ, adaptation rates and membership sets may
    differ between members; the rule-base structure (layout, level counts)
    must be the same. The weights are stored member-major and transposed,
    TH1[b, g, j, r] = θ1[g, r, j] of member b (see :func:`afcontrol.batch.kernels.afc_batch`).
    """

    kind = AdaptiveFuzzyController
    LAW = bk.afc_batch

    @classmethod
    def check_members(cls, controllers):
        cs = list(controllers)
        c0 = cs[0]
        for b, c in enumerate(cs):
            for rb, rb0, which in ((c.rules1, c0.rules1, "F1"), (c.rules2, c0.rules2, "F2")):
                same = (rb.centres.shape == rb0.centres.shape and np.array_equal(rb.nlev, rb0.nlev)
                        and np.array_equal(rb.group_inputs, rb0.group_inputs)
                        and np.array_equal(rb.group_outputs, rb0.group_outputs))
                if not same:
                    raise SimulationError(
                        f"batched adaptive fuzzy controllers need the same rule-base structure; member {b} "
                        f"has {which} layout {rb.layout!r} with levels {rb.nlev.tolist()}, member 0 has "
                        f"{rb0.layout!r} with {rb0.nlev.tolist()}")

    def _pack(self):
        cs = self.controllers
        c0 = cs[0]
        self.ALPHA = _stack([c.alpha for c in cs])
        self.BETA = _stack([c.beta for c in cs])
        self.P21 = _stack([c.P21 for c in cs])
        self.P22 = _stack([c.P22 for c in cs])
        self.KSL = _stack([c.k_sl for c in cs])
        self.MU = _stack([np.ones(self.n) if c.mu is None else c.mu for c in cs])
        self.SCAL = _stack([[c.eta1 * c.dt, c.eta2 * c.dt, c.dt] for c in cs])
        self.FLAGS = np.array([[SWITCHING[c.switching], QDD_SOURCES[c.qdd_source], int(c.adapt), 1,
                                QD_SOURCES[c.qd_source]] for c in cs], dtype=np.int64)
        self.VPREV = np.zeros((self.B, self.n))
        n, B = self.n, self.B
        r1, r2 = c0.rules1, c0.rules2
        L1, L2 = r1.centres.shape[1], r2.centres.shape[1]
        L = max(L1, L2)
        # the four input blocks of afc_batch: q (F1), F1's velocity input, q (F2), F2's acceleration input
        self.SETS = np.zeros((4, 2, B * n, L))
        self.NLEV = np.zeros((4, B * n), dtype=np.int64)
        for k, (rb, half) in enumerate(((r1, 0), (r1, 1), (r2, 0), (r2, 1))):
            which = [c.rules1 if rb is r1 else c.rules2 for c in cs]
            sl = slice(half * n, (half + 1) * n)
            self.SETS[k, 0, :, :rb.centres.shape[1]] = np.concatenate([w.centres[sl] for w in which])
            self.SETS[k, 1, :, :rb.centres.shape[1]] = np.concatenate([w.inv_widths[sl] for w in which])
            self.NLEV[k] = np.tile(rb.nlev[sl], B)

        def uniform(k):  # block k has the same sets on every member
            S = self.SETS[k].reshape(2, B, n, L)
            return bool((S == S[:, :1]).all())

        # which memberships the kernel may compute once (see afcontrol.batch.kernels.afc_batch)
        self._share = np.array([
            L1 == L2 and np.array_equal(self.SETS[0], self.SETS[2]) and np.array_equal(self.NLEV[0], self.NLEV[2]),
            all(c.qd_source == "reference" for c in cs) and uniform(1),
            all(c.qdd_source == "reference" for c in cs) and uniform(3),
        ], dtype=np.bool_)
        self._L = (L1, L2)
        self._struct = tuple(np.ascontiguousarray(a, dtype=np.int64) for a in (
            r1.group_inputs, r1.group_outputs, r2.group_inputs, r2.group_outputs))
        self.X = np.zeros((4, B * n))
        self.MUS = np.zeros((4, B * n, L))
        # one member's scratch: memberships, bases, outer-product work, estimates (as the controller's workspace)
        work = max(outer_work_size(r.max_levels, r.inputs_per_group) for r in (r1, r2))
        self.SCRATCH = (r1.make_scratch(), r2.make_scratch(), r1.zeros_basis(), r2.zeros_basis(), np.zeros(work),
                        np.zeros(n), np.zeros(n))
        # weights member-major and transposed: TH[b, g, j, r] = θ[g, r, j] of member b
        self.TH1 = np.ascontiguousarray(np.stack([c.theta1.transpose(0, 2, 1) for c in cs]))
        self.TH2 = np.ascontiguousarray(np.stack([c.theta2.transpose(0, 2, 1) for c in cs]))

    def law_args(self):
        gi1, go1, gi2, go2 = self._struct
        L1, L2 = self._L
        return (self.ALPHA, self.BETA, self.P21, self.P22, self.KSL, self.MU, self.SCAL, self.FLAGS, self.VPREV,
                self.SETS, self.NLEV, self._share, L1, gi1, go1, L2, gi2, go2, self.TH1, self.TH2, self.X,
                self.MUS, self.SCRATCH)

    def theta(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Copies of member b's current weights (θ1, θ2), each (G, R, m)."""
        return self.TH1[b].transpose(0, 2, 1).copy(), self.TH2[b].transpose(0, 2, 1).copy()

    def write_back(self):
        super().write_back()
        for b, c in enumerate(self.controllers):
            c.theta1[...], c.theta2[...] = self.theta(b)
            # The controller's remaining step state (previous velocity, first-step flag) lives in its
            # packed workspace; keep it consistent so that a further compute() continues the run.
            c._w.view("v_prev")[:] = self.VPREV[b]
            c._w.view("flags")[:] = self.FLAGS[b]


#: Controller class -> batch class.
BATCH_CONTROLLERS: dict[type, type[BatchController]] = {
    cls.kind: cls for cls in (BatchAdaptiveFuzzy, BatchRobust, BatchComputedTorque)}


def batch_class(controllers, robot) -> type[BatchController]:
    """The batch class for B controllers of one supported class built on ``robot`` (checked)."""
    controllers = list(controllers)
    if not controllers:
        raise SimulationError("a batch needs at least one controller")
    kinds = {type(c) for c in controllers}
    if len(kinds) != 1:
        names = sorted(k.__name__ for k in kinds)
        raise SimulationError(f"a batch needs controllers of one class, got {', '.join(names)}")
    kind = kinds.pop()
    cls = BATCH_CONTROLLERS.get(kind)
    if cls is None:
        supported = ", ".join(sorted(k.__name__ for k in BATCH_CONTROLLERS))
        raise SimulationError(f"batched simulation does not support {kind.__name__}; supported: {supported}")
    for b, c in enumerate(controllers):
        if c.n != robot.nv or not (c.robot.model == robot.model):
            raise SimulationError(f"controller {b} is not built on the batch's nominal model ({robot.name})")
    cls.check_members(controllers)
    return cls


def batch_controller(controllers, robot, threads: int = 1) -> BatchController:
    """Pack B controllers of one supported class (checked by :func:`batch_class`) into a :class:`BatchController`."""
    controllers = list(controllers)
    return batch_class(controllers, robot)(controllers, robot, threads, checked=True)
