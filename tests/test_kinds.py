"""Kinds in registries (afcontrol.kinds): each section's keys are its kind's, another kind's key is refused,
and a new kind is one file plus one registration line (the README's worked example, run here)."""

from __future__ import annotations

import importlib.util
import re

import numpy as np
import pytest

from afcontrol.errors import ConfigError
from afcontrol.kinds import REQUIRED, Key, Kind, Registry
from afcontrol.plant import DISTURBANCES, ERRORS, FRICTIONS
from afcontrol.scenario import build, scenario_from_dict
from afcontrol.scenario.schema import DISTURBANCE, ERROR, FRICTION, TRAJECTORY
from afcontrol.trajectories import TRAJECTORIES

from conftest import REPO, raises_exactly

BASE = {"robot": {"source": str(REPO / "urdf" / "two_link.urdf")}, "trajectory": {"kind": "paper"},
        "timing": {"duration": 0.05, "dt_sim": 0.001}}

SECTIONS = [ERROR, FRICTION, DISTURBANCE, TRAJECTORY]


def _scenario_with(spec, table: dict) -> dict:
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in BASE.items()}
    if spec.name == "trajectory":
        data["trajectory"] = table
    else:
        data["plant"] = {spec.name.split(".")[1]: [table] if spec is DISTURBANCE else table}
    return data


def _prefix(spec) -> str:
    return "plant.disturbance[0]" if spec is DISTURBANCE else spec.name


def _cases():
    """(section, kind, a key of another kind that this kind does not take, the kind that owns it)."""
    out = []
    for spec in SECTIONS:
        for kind, cls in spec.registry.items():
            for other, ocls in spec.registry.items():
                foreign = [k for k in ocls.keys if k not in cls.keys]
                if other != kind and foreign:
                    out.append((spec, kind, foreign[0]))
                    break
    return out


def test_every_registered_kind_but_one_has_a_case():
    # friction "params" takes every key another friction kind takes (urdf: smoothing), so no key is foreign to it
    kinds = {(spec.name, kind) for spec, kind, _ in _cases()}
    every = {(spec.name, kind) for spec in SECTIONS for kind in spec.registry}
    assert every - kinds == {("plant.friction", "params")}


@pytest.mark.parametrize("spec, kind, foreign", _cases(), ids=lambda x: getattr(x, "name", x))
def test_another_kinds_key_is_refused_with_the_allowed_keys(spec, kind, foreign):
    cls = spec.registry[kind]
    table = {spec.tag: kind, **{k: ([0.0, 0.0] if key.form == "list" else "x.csv" if key.form == "path" else 0.0)
                               for k, key in cls.keys.items() if key.default is REQUIRED}, foreign: 1.0}
    allowed = [spec.tag] + list(cls.keys) + [name for name, _, _ in spec.common]
    owners = " or ".join(repr(k) for k in spec.owners(foreign))
    with raises_exactly(ConfigError, f"<scenario>: {_prefix(spec)}.{foreign} is a key of {spec.tag} = {owners}, not "
                                     f"of {spec.tag} = {kind!r}; allowed keys with {spec.tag} = {kind!r}: "
                                     f"{', '.join(allowed)}"):
        scenario_from_dict(_scenario_with(spec, table))


def test_a_sinusoid_with_a_goal_is_refused():
    data = {**BASE, "trajectory": {"kind": "sinusoid", "amplitude": 0.1, "frequency": 0.5, "goal": [1.0, 1.0]}}
    with raises_exactly(ConfigError, "<scenario>: trajectory.goal is a key of kind = 'quintic', not of kind = "
                                     "'sinusoid'; allowed keys with kind = 'sinusoid': kind, amplitude, frequency, "
                                     "phase, offset, check_limits"):
        scenario_from_dict(data)


def test_an_unregistered_kind_is_refused_not_turned_into_noise():
    data = {**BASE, "plant": {"disturbance": [{"kind": "gust", "std": 1.0}]}}
    with raises_exactly(ConfigError, "<scenario>: plant.disturbance[0].kind must be one of 'paper', 'sinusoidal', "
                                     "'constant', 'step', 'noise', got 'gust' (a string)"):
        scenario_from_dict(data)
    with raises_exactly(ConfigError, "<scenario>: missing required key 'plant.disturbance[0].kind' (one of 'paper', "
                                     "'sinusoidal', 'constant', 'step', 'noise')"):
        scenario_from_dict({**BASE, "plant": {"disturbance": [{"std": 1.0}]}})


def test_a_required_key_of_a_kind_is_required():
    with raises_exactly(ConfigError, "<scenario>: missing required key 'trajectory.goal'"):
        scenario_from_dict({**BASE, "trajectory": {"kind": "quintic"}})


def test_section_defaults_are_the_default_kinds():
    sc = scenario_from_dict({"robot": BASE["robot"]})
    assert (sc.plant.error.kind, sc.plant.friction.source, sc.trajectory.kind) == ("none", "none", "paper")
    assert sc.trajectory.check_limits is True
    assert not hasattr(sc.plant.error, "p")  # the kind "none" has no keys


def test_registry_refuses_a_class_without_kind_or_keys():
    reg = Registry("thing")

    class NoKind(Kind):
        keys: dict = {}

    class BadKeys(Kind):
        kind = "bad"
        keys = {"x": 1.0}

    with raises_exactly(ValueError, "thing kind NoKind must declare kind = '<name>'"):
        reg.add(NoKind)
    with raises_exactly(ValueError, "thing kind 'bad': keys must be a dict of name -> Key"):
        reg.add(BadKeys)
    with raises_exactly(ValueError, "Key form must be one of number, integer, per_joint, per_joint_or_pose, list, "
                                    "path, seed, choice, terms, got 'vector'"):
        Key("vector")
    reg.add(type("Good", (Kind,), {"kind": "good", "keys": {}}))
    with pytest.raises(ValueError, match="already registered by Good"):
        reg.add(type("Other", (Kind,), {"kind": "good", "keys": {}}))


# ------------------------------------------------------------------------------------ the README's example


def _readme_example() -> str:
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    m = re.search(r"```python\n(# gust\.py\n.*?)```", readme, re.S)
    assert m, "README: the worked example of a disturbance kind (a ```python block starting with '# gust.py')"
    return m.group(1)


def test_readme_worked_example_adds_a_disturbance_kind_in_one_file(tmp_path):
    path = tmp_path / "gust.py"
    path.write_text(_readme_example(), encoding="utf-8")
    spec = importlib.util.spec_from_file_location("gust", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)  # the file defines Gust and registers it (its last line)
        assert DISTURBANCES["gust"] is module.Gust
        data = {**BASE, "plant": {"disturbance": [{"kind": "gust", "value": [2.0, 1.0], "t_on": 0.01,
                                                   "length": 0.02}]}}
        setup = build(scenario_from_dict(data))
        gust = setup.plant.disturbance
        assert isinstance(gust, module.Gust)
        np.testing.assert_array_equal(gust.sample([0.0, 0.015, 0.05]), [[0.0, 0.0], [2.0, 1.0], [0.0, 0.0]])
        with raises_exactly(ConfigError, "<scenario>: plant.disturbance[0].std is a key of kind = 'noise', not of "
                                         "kind = 'gust'; allowed keys with kind = 'gust': kind, value, t_on, length"):
            scenario_from_dict({**BASE, "plant": {"disturbance": [{"kind": "gust", "value": 1.0, "std": 1.0}]}})
        from afcontrol.scenario import run_setup

        res = run_setup(setup, progress=False)
        assert res.success and res.t.size == 50
    finally:
        if "gust" in DISTURBANCES:
            DISTURBANCES.remove("gust")
    assert "gust" not in DISTURBANCES


def test_registries_hold_the_documented_kinds():
    assert list(ERRORS) == ["none", "scale", "random"]
    assert list(FRICTIONS) == ["none", "params", "urdf"]
    assert list(DISTURBANCES) == ["paper", "sinusoidal", "constant", "step", "noise"]
    assert list(TRAJECTORIES) == ["paper", "sinusoid", "quintic", "spline", "csv", "sum_of_sines"]


def test_an_override_that_changes_the_kind_drops_the_old_kinds_keys():
    base = scenario_from_dict({**BASE, "plant": {"error": {"kind": "scale", "p": 0.2}}})
    sc = base.with_overrides({"plant.error.kind": "random", "plant.error.mass": 0.3})
    assert (sc.plant.error.kind, sc.plant.error.mass, sc.plant.error.inertia) == ("random", 0.3, 0.2)
    assert sc.raw["plant"]["error"] == {"kind": "random", "mass": 0.3}
    # a key the overrides set themselves is still checked against the new kind
    with raises_exactly(ConfigError, "<scenario>: plant.error.p is a key of kind = 'scale', not of kind = 'random'; "
                                     "allowed keys with kind = 'random': kind, mass, com, inertia"):
        base.with_overrides({"plant.error.kind": "random", "plant.error.p": 0.3})
    with raises_exactly(ConfigError, "<scenario>: plant.error.p is a key of kind = 'scale', not of kind = 'random'; "
                                     "allowed keys with kind = 'random': kind, mass, com, inertia"):
        base.with_overrides({"plant": {"error": {"kind": "random", "p": 0.3}}})
    # the same kind keeps every key
    assert base.with_overrides({"plant.error.kind": "scale"}).plant.error.p == 0.2
