"""Named parameter presets of the controllers (``[controller.params] preset = "..."``)."""

from __future__ import annotations

from afcontrol.errors import ConfigError

#: The paper's section 4 parameters.
PAPER = {
    "adaptive_fuzzy": {"alpha": 100.0, "beta": 100.0, "Q": 1.0, "sigma1": 1.0, "sigma2": 1.0, "d0": 0.5,
                       "eta1": 0.1, "eta2": 0.1, "layout": "full", "switching": "sign"},
    "robust": {"alpha": 100.0, "beta": 100.0, "Q": 1.0, "rho": 10.0, "gamma": 0.001},
    "computed_torque": {"alpha": 100.0, "beta": 100.0},
}


def preset_params(preset: str, controller: str, scenario, robot, trajectory, timing, design=None) -> dict:
    """Keyword parameters of a preset for a controller on a scenario.

    ``"paper"``: the paper's numbers. ``"tuned"`` (adaptive fuzzy only): settings
    derived from the scenario (see :mod:`afcontrol.controllers.tuning`).
    """
    if design and preset != "tuned":
        raise ConfigError(f"{', '.join(sorted(design))}: design bounds belong to preset 'tuned', not {preset!r}")
    if preset == "paper":
        if controller not in PAPER:
            raise ConfigError(f"preset 'paper' exists for {', '.join(PAPER)}, not {controller!r}")
        params = dict(PAPER[controller])
        if controller == "adaptive_fuzzy" and robot.nv > 2:
            params["layout"] = "per_joint"
        return params
    if preset == "tuned":
        if controller != "adaptive_fuzzy":
            raise ConfigError(f"preset 'tuned' exists for adaptive_fuzzy and slotine_li only, not {controller!r}")
        from afcontrol.controllers.tuning import tuned_params

        return tuned_params(scenario, robot, trajectory, timing, design=design).params
    raise ConfigError(f"unknown preset {preset!r}; choose from 'paper', 'tuned'")
