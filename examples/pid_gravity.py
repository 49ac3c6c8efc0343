"""A user's own controller: PID with gravity feed-forward, τ = g0(q) − Kp e − Ki ∫e − Kd ė.

Use it wherever a built-in controller goes, by loading this file explicitly:

    afcontrol run scripts/scenarios/panda.toml --plugin examples/pid_gravity.py --controller pid_gravity
    afcontrol compare scripts/scenarios/ur5.toml --plugin examples/pid_gravity.py --controllers pid_gravity robust
"""

import numpy as np
import pinocchio as pin

from afcontrol.controllers import Controller


class PIDGravity(Controller):
    name = "pid_gravity"  # the registry name used in scenario files and on the command line

    def __init__(self, robot, dt, kp=400.0, ki=2000.0, kd=40.0):
        super().__init__(robot, dt)
        m = np.diag(robot.mass_matrix(robot.q_ref))  # gains per unit of joint inertia (rad/s², ...)
        self.kp, self.ki, self.kd = kp * m, ki * m, kd * m
        self.integral = np.zeros(self.n)
        self._set_layout({"e": (self.n,), "integral": (self.n,)})

    def reset(self):
        self.integral[:] = 0.0

    def compute(self, t, q, v, q_d, v_d, a_d):
        e = self.robot.error(q, q_d)  # q ⊖ q_d, (nv,)
        self.integral += e * self.dt
        self.diag[:self.n], self.diag[self.n:] = e, self.integral
        g = pin.computeGeneralizedGravity(self.robot.model, self._data, q)
        self.tau = g - self.kp * e - self.ki * self.integral - self.kd * (v - v_d)
        return self.tau

    def params(self):
        return {"kp": self.kp.tolist(), "ki": self.ki.tolist(), "kd": self.kd.tolist()}
