"""The paper's robust controller (section 4, after its refs. [23, 30]).

τ = h0 + M0 u + M0 (q̈_d − α ė − β e),  u = −Bᵀ P S ρ² / (‖Sᵀ P B‖ ρ + γ),
with B = [0; I], so Bᵀ P S = [P21 P22] S = δ and the whole torque is one RNEA
call: τ = rnea(q, q̇, q̈_d − α ė − β e + u).
"""

from __future__ import annotations

import pinocchio as pin

from afcontrol.controllers.base import Controller
from afcontrol.controllers.gains import error_gains, positive_scalar
from afcontrol.controllers.kernels import ROBUST_DIAG, ROBUST_FLOATS, drive_rows, pack, robust_law


class RobustController(Controller):
    """The paper's robust controller.

    Args:
        robot: Nominal model (n = robot.nv joints).
        dt: Control period (s).
        alpha, beta: Positive definite gains, scalar, (n,) diagonal or (n, n); 1/s and 1/s².
        Q: Positive definite (2n, 2n) weight of eq. (12) (scalar = s·I); default I.
        rho: Bound of the uncertainty, rad/s² (paper: 10).
        gamma: Small positive constant, rad/s² (paper: 0.001).

    Attributes:
        P: Lyapunov solution (2n, 2n); P21, P22 its lower blocks, so that δ = BᵀPS = P21 e + P22 ė.
    """

    name = "robust"
    DIAG = ROBUST_DIAG
    law = staticmethod(robust_law)

    def __init__(self, robot, dt: float, alpha=100.0, beta=100.0, Q=1.0, rho=10.0, gamma=0.001):
        super().__init__(robot, dt)
        who = type(self).__name__
        self.alpha, self.beta, self.A, self.P, self.Q = error_gains(alpha, beta, Q, self.n, who=who)
        self.rho = positive_scalar(rho, "rho", who=who)
        self.gamma = positive_scalar(gamma, "gamma", who=who)
        n = self.n
        self.P21 = self.P[n:, :n].copy()
        self.P22 = self.P[n:, n:].copy()
        self._set_layout()
        self._w = pack(ROBUST_FLOATS, {"diag": self.diag, "drive": drive_rows(n), "alpha": self.alpha,
                                       "beta": self.beta, "P21": self.P21, "P22": self.P22,
                                       "scal": [self.rho, self.gamma]})
        self._ws = self._w.ws  # the law's only buffer
        self.diag = self._w.view("diag")
        self._u = self._w.view("drive")[0]

    def reset(self) -> None:
        self.diag[:] = 0.0

    def compute(self, t, q, v, q_d, v_d, a_d):
        qc, qdc = self._coords(q, q_d)
        robust_law(qc, qdc, v, v_d, a_d, self._ws)
        self.tau = pin.rnea(self.robot.model, self._data, q, v, self._u)
        return self.tau

    def params(self) -> dict:
        return {"alpha": self.alpha.tolist(), "beta": self.beta.tolist(), "Q": self.Q.tolist(),
                "rho": self.rho, "gamma": self.gamma}
