"""Computed torque: τ = h0 + M0 (q̈_d − α ė − β e), the paper's eq. (8) on the nominal model."""

from __future__ import annotations

import pinocchio as pin

from afcontrol.controllers.base import Controller
from afcontrol.controllers.gains import as_matrix, check_hurwitz, check_positive_definite, error_matrix
from afcontrol.controllers.kernels import CT_DIAG, CT_FLOATS, computed_torque_law, drive_rows, pack


class ComputedTorque(Controller):
    """Feedback linearization with the nominal model; exact on an exact plant (ë + αė + βe = 0).

    Args:
        robot: Nominal model.
        dt: Control period (s).
        alpha, beta: Positive definite gains (scalar, (n,) diagonal or (n, n)), 1/s and 1/s².
    """

    name = "computed_torque"
    DIAG = CT_DIAG
    law = staticmethod(computed_torque_law)

    def __init__(self, robot, dt: float, alpha=100.0, beta=100.0):
        super().__init__(robot, dt)
        who = type(self).__name__
        self.alpha = as_matrix(alpha, self.n, "alpha", who=who)
        self.beta = as_matrix(beta, self.n, "beta", who=who)
        check_positive_definite(self.alpha, "alpha", who=who)
        check_positive_definite(self.beta, "beta", who=who)
        check_hurwitz(error_matrix(self.alpha, self.beta), who=who)
        n = self.n
        self._set_layout()
        self._w = pack(CT_FLOATS, {"diag": self.diag, "drive": drive_rows(n), "alpha": self.alpha, "beta": self.beta})
        self._ws = self._w.ws  # the law's only buffer
        self.diag = self._w.view("diag")
        self._u = self._w.view("drive")[0]

    def reset(self) -> None:
        self.diag[:] = 0.0

    def compute(self, t, q, v, q_d, v_d, a_d):
        qc, qdc = self._coords(q, q_d)
        computed_torque_law(qc, qdc, v, v_d, a_d, self._ws)
        self.tau = pin.rnea(self.robot.model, self._data, q, v, self._u)
        return self.tau

    def params(self) -> dict:
        return {"alpha": self.alpha.tolist(), "beta": self.beta.tolist()}
