"""PD with gravity compensation: τ = g0(q) − Kp e − Kd ė."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from afcontrol.controllers.base import Controller
from afcontrol.controllers.gains import as_matrix, check_positive_definite
from afcontrol.controllers.kernels import PD_DIAG, PD_FLOATS, drive_rows, pack, pd_gravity_law, pd_gravity_step


class PDGravity(Controller):
    """The simplest model-based baseline.

    Args:
        robot, dt: Nominal model and control period (s).
        kp: Stiffness (N·m/rad); default 100·diag M0(q_ref) (so about β = 100 per joint).
        kd: Damping (N·m·s/rad); default 20·diag M0(q_ref).
    """

    name = "pd_gravity"
    DIAG = PD_DIAG
    law = staticmethod(pd_gravity_law)

    def __init__(self, robot, dt: float, kp=None, kd=None):
        super().__init__(robot, dt)
        who = type(self).__name__
        m = np.diag(robot.mass_matrix(robot.q_ref))
        self.kp = as_matrix(100.0 * m if kp is None else kp, self.n, "kp", who=who)
        self.kd = as_matrix(20.0 * m if kd is None else kd, self.n, "kd", who=who)
        check_positive_definite(self.kp, "kp", who=who)
        check_positive_definite(self.kd, "kd", who=who)
        n = self.n
        self._set_layout()
        self._w = pack(PD_FLOATS, {"diag": self.diag, "drive": drive_rows(n, velocity=0.0), "kp": self.kp,
                                   "kd": self.kd})
        self._ws = self._w.ws  # the law's only buffer
        self.diag = self._w.view("diag")

    def reset(self) -> None:
        self.diag[:] = 0.0

    def compute(self, t, q, v, q_d, v_d, a_d):
        qc, qdc = (q, q_d) if self.robot.is_vector_space else self._coords(q, q_d)
        g = pin.computeGeneralizedGravity(self.robot.model, self._data, q)
        pd_gravity_step(qc, qdc, v, v_d, a_d, self._ws, g, self.tau)  # the law, then τ = g0(q) + w
        return self.tau

    def params(self) -> dict:
        return {"kp": self.kp.tolist(), "kd": self.kd.tolist()}
