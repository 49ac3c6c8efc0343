"""B controllers of one registered class, their packed workspaces stacked, for the batch's compiled step.

Every registered controller keeps its whole law state (parameters, state,
scratch, diagnostics, drive) in one packed workspace
(:mod:`afcontrol.controllers.kernels`). A :class:`BatchController` resets B
such controllers and stacks their workspaces into one (B, W) array, WS[b] =
member b's workspace, so the compiled step (:mod:`afcontrol.simulation.fused`)
calls the controller's own law (:attr:`BatchController.function`)
on each row: nothing of a law is written twice, and every constructor
parameter a member was given is in its row. :meth:`write_back` copies each
row back into its controller, so the controllers end in the state the single
runs leave (θ, diagnostics, previous velocity, τ).
"""

from __future__ import annotations

import numpy as np

from afcontrol.controllers import REGISTRY
from afcontrol.controllers.laws import LAWS, law_code
from afcontrol.errors import SimulationError


class BatchController:
    """B controllers of one registered class with a compiled law.

    Args:
        controllers: B >= 1 controllers, checked by :func:`check_controllers`.
        robot: The nominal :class:`~afcontrol.model.RobotModel`.

    Attributes:
        controllers: The members, in order.
        B, n: Batch size and joint count.
        code: The law's code (its index in :data:`~afcontrol.controllers.laws.LAWS`).
        function: The law, a numba function ``law(qc, qdc, v, vd, ad, ws)``.
        WS: The stacked workspaces (B, W).
        layout: int64 [offset of diag, D, offset of drive] in a workspace row.
        DIAG: Latest diagnostics, (B, D), each row laid out as the members' ``diag``.
        U, W, C: The drive rows (B, n): τ = RNEA0(q, C ⊙ q̇, U) + W.
        TAU: Latest torques τ, (B, n), N·m.
    """

    def __init__(self, controllers, robot):
        self.controllers = list(controllers)
        self.B = len(self.controllers)
        self.n = n = robot.nv
        c0 = self.controllers[0]
        self.name = c0.name
        self.diag_layout = dict(c0.diag_layout)
        self.code = law_code(c0)
        self.function = LAWS[self.code]
        for c in self.controllers:
            c.reset()
        self.WS = np.ascontiguousarray(np.stack([c._ws for c in self.controllers]))
        iws = c0._w.iws  # slot 0 is diag, slot 1 the drive (3, n): see afcontrol.controllers.kernels.COMMON
        self.layout = np.array([iws[0], iws[1], iws[4]], dtype=np.int64)
        self.DIAG = np.zeros((self.B, int(iws[1])))
        self.U, self.W, self.C, self.TAU = (np.zeros((self.B, n)) for _ in range(4))

    @property
    def law(self) -> tuple:
        """(WS, layout): the law's arguments of the compiled step (the law itself is :attr:`function`)."""
        return self.WS, self.layout

    def write_back(self) -> None:
        """Store each member's final workspace (θ, diagnostics, step state) and τ into its controller."""
        for b, c in enumerate(self.controllers):
            c._ws[:] = self.WS[b]
            c.tau[:] = self.TAU[b]

    def __repr__(self) -> str:
        return f"BatchController(B={self.B}, n={self.n}, {self.name})"


def supported() -> list[str]:
    """Class names of the registered controllers the batch runs (those with a compiled law)."""
    return sorted(cls.__name__ for cls in REGISTRY.values() if law_code(cls) >= 0)


def check_controllers(controllers, robot) -> None:
    """Refuse B controllers that cannot share one batch, with a message naming the first that cannot.

    They must be of one class with a compiled law, built on ``robot``'s model,
    pass the class's own ``check_batch`` and have workspaces of one layout.
    """
    controllers = list(controllers)
    if not controllers:
        raise SimulationError("a batch needs at least one controller")
    kinds = {type(c) for c in controllers}
    if len(kinds) != 1:
        names = sorted(k.__name__ for k in kinds)
        raise SimulationError(f"a batch needs controllers of one class, got {', '.join(names)}")
    kind = kinds.pop()
    if law_code(controllers[0]) < 0:
        raise SimulationError(f"batched simulation does not support {kind.__name__}; supported: "
                              f"{', '.join(supported())}")
    for b, c in enumerate(controllers):
        if c.n != robot.nv or not (c.robot.model == robot.model):
            raise SimulationError(f"controller {b} is not built on the batch's nominal model ({robot.name})")
    kind.check_batch(controllers)
    head = controllers[0]._w.iws[:controllers[0]._w.iws[0]]  # the header: it ends where slot 0 begins
    for b, c in enumerate(controllers):
        if c._ws.shape != controllers[0]._ws.shape or not np.array_equal(c._w.iws[:head.size], head):
            raise SimulationError(f"batched {kind.__name__} controllers need workspaces of one layout; member {b}'s "
                                  f"differs from member 0's")
