"""The scenario's values the Slotine–Li gain derivation needs.

:func:`~afcontrol.controllers.slotine_li.slotine_li_gains` takes plain values.
Read here and passed on: the reference sampled over the run, the
initial state, the error bound p of [plant.error] (or the design bound
``error_bound``), the scenario's alpha and beta, and the friction columns the
user asked for.
"""

from __future__ import annotations

import numpy as np

from afcontrol.controllers.slotine_li import SlotineLiGains, slotine_li_gains
from afcontrol.errors import ConfigError


def slotine_li_tuning(sc, robot, trajectory, timing, params: dict | None = None, design: dict | None = None,
                      samples: int = 2001) -> SlotineLiGains:
    """Derived gains of ``slotine_li`` for a scenario (``preset = "tuned"``, its default).

    Args:
        sc: The :class:`~afcontrol.scenario.Scenario`.
        robot, trajectory, timing: Built from it.
        params: The user's explicit parameters (their viscous, coulomb and
            coulomb_smoothing choose the friction columns the gains are derived for).
        design: Design bounds; only ``error_bound`` applies.
        samples: Reference samples over [0, duration].
    """
    from afcontrol.scenario.design import design_error_bound, error_bound

    params = params or {}
    design = dict(design or {})
    bad = sorted(set(design) - {"error_bound"})
    if bad:
        raise ConfigError(f"design bound {bad[0]!r} is not used by slotine_li's tuned preset; allowed: error_bound")
    p = design_error_bound(design["error_bound"]) if "error_bound" in design else error_bound(sc, robot)[0]
    ref = trajectory.sample(np.linspace(0.0, float(timing.duration), samples))
    from afcontrol.scenario.parts import initial_state

    q0, v0 = initial_state(sc, robot, ref.qd[0])
    cp = sc.controller.params
    return slotine_li_gains(robot, timing.dt_control, ref.qd, ref.vd, ref.ad, q0=q0, v0=v0,
                            alpha=cp.get("alpha", 100.0), beta=cp.get("beta", 100.0), error_bound=min(p, 0.95),
                            viscous=bool(params.get("viscous", False)), coulomb=bool(params.get("coulomb", False)),
                            coulomb_smoothing=float(params.get("coulomb_smoothing", 0.01)))
