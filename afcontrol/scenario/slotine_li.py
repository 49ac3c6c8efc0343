"""The Slotine–Li tuned preset of a scenario (the generic :func:`~afcontrol.scenario.design.tuned_settings`).

:func:`~afcontrol.controllers.slotine_li.slotine_li_tuned` takes plain values;
the scenario gives it the reference, the initial state, the error bound p of
[plant.error] (or the design bound ``error_bound``), α and β (the
controller's own, else the scenario's [controller.params]) and the friction
columns the user asked for.
"""

from __future__ import annotations

from afcontrol.controllers.slotine_li import SlotineLi, SlotineLiGains


def slotine_li_tuning(sc, robot, trajectory, timing, params: dict | None = None,
                      design: dict | None = None) -> SlotineLiGains:
    """Derived gains of ``slotine_li`` for a scenario (``preset = "tuned"``, its default).

    Args:
        sc: The :class:`~afcontrol.scenario.Scenario`.
        robot, trajectory, timing: Built from it.
        params: The user's explicit parameters (alpha, beta, viscous, coulomb, coulomb_smoothing).
        design: Design bounds; only ``error_bound`` applies.
    """
    from afcontrol.scenario.design import tuned_settings

    return tuned_settings(SlotineLi, sc, robot, trajectory, timing, design, params)[1]
