"""What every step loop shares: the disturbance tables, the divergence limit and the stop messages.

Used by the Python step loop (:mod:`afcontrol.simulation.simulator`) and the
compiled step (:mod:`afcontrol.simulation.fused`); a module of its own so that
neither imports the other's module for them.
"""

from __future__ import annotations

import numpy as np

#: Control steps per disturbance table (the disturbance is sampled at every stage time of this many periods at once).
TABLE_STEPS = 2048
#: A configuration entry beyond ±POSITION_LIMIT counts as diverged ("not finite").
POSITION_LIMIT = 1e6


def torque_message(t: float, joint: str) -> str:
    """Why a run stopped at t (s): the controller's torque on ``joint`` is not finite."""
    return f"controller returned a non-finite torque at t = {t:.4f} s on joint {joint!r}"


def divergence_message(t: float, joint: str, velocity: float | None = None, runaway_velocity: float = 0.0) -> str:
    """Why a run stopped at t (s): ``joint``'s velocity (rad/s, beyond ``runaway_velocity`` or not finite) or,
    with ``velocity=None``, its position is not finite."""
    if velocity is None:
        return f"simulation diverged at t = {t:.4f} s: joint {joint!r} position is not finite"
    what = "is not finite" if not np.isfinite(velocity) else f"reached {velocity:.3g} rad/s"
    return (f"simulation diverged at t = {t:.4f} s: joint {joint!r} velocity {what} "
            f"(runaway limit {runaway_velocity:g} rad/s)")


def disturbance_table(plant, t0, steps, n_sub, h):
    """τ_d at every stage time of the next ``steps`` control periods: (steps, n_sub, 3, n)."""
    base = t0 + h * np.arange(steps * n_sub)
    times = np.stack([base, base + 0.5 * h, base + h], axis=1).ravel()
    vals = plant.disturbance.sample(times)
    return np.ascontiguousarray(vals.reshape(steps, n_sub, 3, plant.nv))
