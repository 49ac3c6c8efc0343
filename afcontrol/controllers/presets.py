"""Named parameter presets of the controllers (``[controller.params] preset = "..."``).

Presets take plain values: reading a scenario's bounds for the tuned preset is
:mod:`afcontrol.scenario.design`'s job.
"""

from __future__ import annotations

from afcontrol.errors import ConfigError

#: The paper's section 4 parameters.
PAPER = {
    "adaptive_fuzzy": {"alpha": 100.0, "beta": 100.0, "Q": 1.0, "sigma1": 1.0, "sigma2": 1.0, "d0": 0.5,
                       "eta1": 0.1, "eta2": 0.1, "layout": "full", "switching": "sign"},
    "robust": {"alpha": 100.0, "beta": 100.0, "Q": 1.0, "rho": 10.0, "gamma": 0.001},
    "computed_torque": {"alpha": 100.0, "beta": 100.0},
}

#: The presets.
PRESETS = ("paper", "tuned")


def preset_settings(preset: str, controller: str, robot, trajectory, timing, **tuning):
    """Keyword parameters of a preset for a controller, and the tuned preset's :class:`Tuning` (else None).

    ``"paper"``: the paper's numbers (layout per_joint beyond 2 joints). ``"tuned"``
    (adaptive fuzzy only): :func:`~afcontrol.controllers.tuning.tuned_params` of
    the robot, reference, timing and the keywords ``tuning`` (gains and bounds).
    """
    if preset == "paper":
        if controller not in PAPER:
            raise ConfigError(f"preset 'paper' exists for {', '.join(PAPER)}, not {controller!r}")
        params = dict(PAPER[controller])
        if controller == "adaptive_fuzzy" and robot.nv > 2:
            params["layout"] = "per_joint"
        return params, None
    if preset == "tuned":
        if controller != "adaptive_fuzzy":
            raise ConfigError(f"preset 'tuned' exists for adaptive_fuzzy and slotine_li only, not {controller!r}")
        from afcontrol.controllers.tuning import tuned_params

        tuned = tuned_params(robot, trajectory, timing, **tuning)
        return tuned.params, tuned
    raise ConfigError(f"unknown preset {preset!r}; choose from 'paper', 'tuned'")


def preset_params(preset: str, controller: str, robot, trajectory, timing, **tuning) -> dict:
    """The keyword parameters of :func:`preset_settings`."""
    return preset_settings(preset, controller, robot, trajectory, timing, **tuning)[0]
