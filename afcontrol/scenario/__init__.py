"""Scenario files (TOML) and the runs they describe."""

from afcontrol.scenario.build import Setup, build, run_scenario, run_setup
from afcontrol.scenario.schema import Scenario, apply_overrides, load_scenario, scenario_from_dict

__all__ = ["Scenario", "Setup", "apply_overrides", "build", "load_scenario", "run_scenario", "run_setup",
           "scenario_from_dict"]
