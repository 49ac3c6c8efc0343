"""The README stays in sync with the code: every scenario key is documented, the commands exist."""

from __future__ import annotations

import dataclasses
import re

from afcontrol.cli.main import _parser
from afcontrol.controllers import REGISTRY
from afcontrol.scenario import schema

from conftest import REPO

README = (REPO / "README.md").read_text()
SECTIONS = {"robot": schema.RobotSection, "plant": schema.PlantSection, "plant.error": schema.ErrorSection,
            "plant.friction": schema.FrictionSection, "plant.disturbance": schema.DisturbanceSection,
            "plant.payload": schema.PayloadSection, "controller": schema.ControllerSection,
            "trajectory": schema.TrajectorySection, "initial": schema.InitialSection, "timing": schema.TimingSection,
            "outputs": schema.OutputsSection}


def scenario_table() -> str:
    start = README.index("## Scenario files")
    return README[start:README.index("## Command line", start)]


def test_every_scenario_key_is_in_the_readme_table():
    table = scenario_table()
    top = [f.name for f in dataclasses.fields(schema.Scenario) if f.name not in ("path", "raw")]
    missing = [k for k in top if f"`{k}`" not in table and f"[{k}]" not in table and f"[{k}." not in table
               and f"[[{k}." not in table]
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            if dataclasses.is_dataclass(f.type) or f.name in ("error", "friction", "disturbance", "payload"):
                continue
            if not re.search(rf"`[^`]*\b{re.escape(f.name)}\b[^`]*`", table):
                missing.append(f"{section}.{f.name}")
    assert missing == []


def test_every_cli_command_and_controller_is_documented():
    sub = next(a for a in _parser()._actions if a.dest == "command")
    for name in sub.choices:
        assert f"`afcontrol {name}" in README, name
    for name in REGISTRY:
        assert f"`{name}`" in README, name
