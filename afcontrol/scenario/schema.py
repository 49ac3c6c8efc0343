"""Scenario files: TOML loaded into frozen dataclasses, checked key by key.

Unknown keys and wrong types are rejected with the file, the dotted key and
what is allowed. Paths are resolved relative to the scenario file.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional, Union

from afcontrol.errors import ConfigError
from afcontrol.output import check_name
from afcontrol.scenario.toml_file import check_data, read_toml
from afcontrol.plant import DISTURBANCES, ERRORS, FRICTIONS
from afcontrol.scenario.sections import KindedSection
from afcontrol.trajectories import TRAJECTORIES

Number = Union[int, float]
NumberOrList = Union[int, float, list]


@dataclass(frozen=True)
class RobotSection:
    """[robot]: which arm. ``source``: URDF path (relative to the scenario file) or example-robot-data name."""

    source: str
    joints: Optional[list] = None
    locked: Optional[list] = None
    pose: Optional[dict] = None
    package_dirs: list = field(default_factory=list)
    missing_meshes: Literal["error", "warn", "skip"] = "warn"
    armature: Union[int, float, list, str, None] = None  # rotor inertia per joint, or "srdf"
    armature_in_model: bool = True  # false: only the plant has it (an unmodelled rotor inertia)
    gravity: Optional[list] = None  # (3,) m/s², model and plant


#: Sections whose keys are chosen by their kind (the kinds and their keys: :mod:`afcontrol.kinds`).
ERROR = KindedSection("plant.error", ERRORS, default="none")
FRICTION = KindedSection("plant.friction", FRICTIONS, tag="source", default="none")
DISTURBANCE = KindedSection("plant.disturbance", DISTURBANCES)
TRAJECTORY = KindedSection("trajectory", TRAJECTORIES, default="paper", common=(("check_limits", bool, True),))

#: Every key of these sections over the kinds registered at import (for documentation).
ErrorSection = ERROR.union_class("ErrorSection")
FrictionSection = FRICTION.union_class("FrictionSection")
DisturbanceSection = DISTURBANCE.union_class("DisturbanceSection")
TrajectorySection = TRAJECTORY.union_class("TrajectorySection")


@dataclass(frozen=True)
class PayloadSection:
    """[[plant.payload]]: an extra mass on a link from t_on on."""

    link: str
    mass: Number
    offset: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    radius: Number = 0.0
    t_on: Number = 0.0


@dataclass(frozen=True)
class PlantSection:
    """[plant]: how the true robot differs from the nominal model.

    ``source``: the true robot's own URDF (or robot name), with the nominal
    model's joints; ``error`` then applies on top of it.
    """

    error: Any = field(default_factory=ERROR.default_section, metadata={"kinds": ERROR})
    friction: Any = field(default_factory=FRICTION.default_section, metadata={"kinds": FRICTION})
    disturbance: list = field(default_factory=list)  # of DISTURBANCE sections
    disturbance_scale: Union[str, int, float, list] = 1.0  # "inertia" = diag M0(q_ref)
    torque_limit: Union[str, list, None] = None  # "urdf" or per-joint N·m
    payload: list = field(default_factory=list)  # of PayloadSection
    source: Optional[str] = None  # the true robot's own URDF (or robot name)


@dataclass(frozen=True)
class ControllerSection:
    """[controller]: name (registry) and params (constructor keywords).

    ``[controller.baselines.<name>]`` tables give the parameters another
    controller uses when the scenario is run with it (``afcontrol compare``,
    ``--controller``); without one, that controller gets the paper preset
    and the scenario's alpha and beta.
    """

    name: str = "adaptive_fuzzy"
    params: dict = field(default_factory=dict)
    baselines: dict = field(default_factory=dict)


@dataclass(frozen=True)
class InitialSection:
    """[initial]: q = "reference" (q_d(0)) | "pose" (q_ref) | list; v = list or zero."""

    q: Union[str, list] = "reference"
    v: Union[str, list] = "zero"


@dataclass(frozen=True)
class TimingSection:
    """[timing]: duration, dt_sim, dt_control (s); log_every; integrator."""

    duration: Number = 10.0
    dt_sim: Number = 0.001
    dt_control: Optional[Number] = None
    log_every: int = 1
    integrator: Literal["auto", "rk4", "euler", "implicit"] = "auto"


@dataclass(frozen=True)
class SensingSection:
    """[sensing]: what the controller sees (:mod:`afcontrol.simulation.sensing`); the defaults: the exact state.

    ``encoder_bits`` (revolute joints: Δ = 2π / 2^bits) or ``position_resolution`` (rad or m);
    ``position_noise`` (std); ``velocity`` "true" | "difference"; ``velocity_cutoff`` (Hz, 0 = none);
    ``velocity_noise`` (std); ``delay`` (whole control periods).
    """

    encoder_bits: Union[int, list, None] = None
    position_resolution: Union[int, float, list, None] = None
    position_noise: NumberOrList = 0.0
    velocity: Literal["true", "difference"] = "true"
    velocity_cutoff: Number = 0.0
    velocity_noise: NumberOrList = 0.0
    delay: Number = 0


@dataclass(frozen=True)
class ActuationSection:
    """[actuation]: what the plant receives; the defaults: the command, exactly.

    ``bandwidth`` (Hz of a first-order lag, 0 = ideal); ``torque_resolution`` (N·m or N, 0 = none).
    """

    bandwidth: Number = 0.0
    torque_resolution: NumberOrList = 0.0


#: Sections whose keys are easily put in the other one: an unknown key that belongs there is named so.
_SIBLINGS = {"sensing": ("actuation", ActuationSection), "actuation": ("sensing", SensingSection)}


@dataclass(frozen=True)
class OutputsSection:
    """[outputs]: what ``afcontrol run`` writes."""

    plots: bool = True
    csv: bool = False
    window: Optional[list] = None  # [t0, t1] for the windowed metrics; default: second half
    startup_window: Optional[Number] = None  # S, s: the start-up metrics' window [0, S]; default 1 s


@dataclass(frozen=True)
class Scenario:
    """A whole scenario. ``path`` is the file it came from (None for a dict); ``raw`` the checked mapping."""

    robot: RobotSection
    name: str = "scenario"
    description: str = ""
    seed: int = 0
    plant: PlantSection = field(default_factory=PlantSection)
    controller: ControllerSection = field(default_factory=ControllerSection)
    trajectory: Any = field(default_factory=TRAJECTORY.default_section, metadata={"kinds": TRAJECTORY})
    initial: InitialSection = field(default_factory=InitialSection)
    timing: TimingSection = field(default_factory=TimingSection)
    outputs: OutputsSection = field(default_factory=OutputsSection)
    sensing: SensingSection = field(default_factory=SensingSection)
    actuation: ActuationSection = field(default_factory=ActuationSection)
    path: Optional[str] = None
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def base_dir(self) -> Path:
        """Folder relative paths are resolved against."""
        return Path(self.path).resolve().parent if self.path else Path.cwd()

    def resolve(self, p: str) -> Path:
        """A path from the scenario, relative to its file."""
        pp = Path(p)
        return pp if pp.is_absolute() else self.base_dir / pp

    def with_overrides(self, overrides: dict) -> "Scenario":
        """A new scenario with dotted keys replaced, e.g. ``{"plant.error.p": 0.5}`` (checked again)."""
        return scenario_from_dict(apply_overrides(self.raw, overrides, self.origin), path=self.path)

    @property
    def origin(self) -> str:
        return self.path or "<scenario>"


_SECTION_LISTS = {("plant", "disturbance"): DISTURBANCE, ("plant", "payload"): PayloadSection}


def load_scenario(path, overrides: dict | None = None) -> Scenario:
    """Read a scenario TOML file (and apply dotted-key overrides)."""
    p = Path(path)
    data = read_toml(p, "scenario")
    if overrides:
        data = apply_overrides(data, overrides, str(p))
    return scenario_from_dict(data, path=str(p))


def scenario_from_dict(data: dict, path: str | None = None) -> Scenario:
    """Check a mapping (parsed TOML) and build a :class:`Scenario`."""
    origin = path or "<scenario>"
    if not isinstance(data, dict):
        raise ConfigError(f"{origin}: a scenario must be a table, got {type(data).__name__}")
    if "robot" not in data:
        raise ConfigError(f"{origin}: missing required table [robot] (with source = a URDF path or robot name)")
    check_data(data, origin)
    values = _build(Scenario, data, origin, "", skip=("path", "raw"))
    check_name(values.get("name", "scenario"), origin)
    _check_seeds(values, origin)
    return Scenario(**values, path=path, raw=copy.deepcopy(data))


def _check_seeds(values: dict, origin: str) -> None:
    """Seeds feed ``numpy.random.SeedSequence``: integers >= 0."""
    seeds = [("seed", values.get("seed", 0))]
    plant = values.get("plant")
    if plant is not None:
        seeds += [(f"plant.disturbance[{i}].seed", getattr(d, "seed", None)) for i, d in enumerate(plant.disturbance)]
    for key, seed in seeds:
        if seed is not None and seed < 0:
            raise ConfigError(f"{origin}: {key} must be an integer >= 0, got {seed}")


def apply_overrides(data: dict, overrides: dict, origin: str) -> dict:
    """Copy of ``data`` with each dotted key set (tables are created as needed)."""
    out = copy.deepcopy(data)
    for key, value in overrides.items():
        parts = key.split(".")
        node = out
        for i, part in enumerate(parts[:-1]):
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            if not isinstance(nxt, dict):
                raise ConfigError(f"{origin}: cannot set {key!r}: {'.'.join(parts[:i + 1])!r} is not a table")
            node = nxt
        node[parts[-1]] = value
    _drop_replaced_kind_keys(out, data, overrides)
    return out


def _drop_replaced_kind_keys(out: dict, data: dict, overrides: dict) -> None:
    """An override that changes a section's kind replaces the kind: the old kind's keys the new kind does not
    take are dropped; a key the overrides set themselves is kept (and checked)."""
    for spec in (ERROR, FRICTION, TRAJECTORY):
        path = spec.name.split(".")
        new, old = _table_at(out, path), _table_at(data, path)
        if new is None or old is None:
            continue
        kind, was = new.get(spec.tag, spec.default), old.get(spec.tag, spec.default)
        if kind == was or kind not in spec.registry:
            continue
        allowed = {f.name for f in dataclasses.fields(spec.section_class(kind))}
        given = _keys_set_by(overrides, path)
        for key in [k for k in new if k not in allowed and k not in given and k in old]:
            del new[key]


def _keys_set_by(overrides: dict, path: list) -> set:
    """Keys of the table at ``path`` that the overrides set (dotted, or as part of a table they set)."""
    out = set()
    for key, value in overrides.items():
        parts = key.split(".")
        if len(parts) == len(path) + 1 and parts[:-1] == path:
            out.add(parts[-1])
        elif path[:len(parts)] == parts and isinstance(value, dict):
            out |= set(_table_at(value, path[len(parts):]) or ())
    return out


def _table_at(data: dict, path: list):
    node = data
    for part in path:
        node = node.get(part) if isinstance(node, dict) else None
        if node is None:
            return None
    return node if isinstance(node, dict) else None


def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if tp is type(None):
        return "nothing"
    if origin is Union:
        return " or ".join(dict.fromkeys(_type_name(a) for a in typing.get_args(tp)))
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if tp in (int, float):
        return "a number" if tp is float else "an integer"
    if tp is str:
        return "a string"
    if tp is bool:
        return "true or false"
    if tp is list or origin is list:
        return "a list"
    if tp is dict or origin is dict:
        return "a table"
    if dataclasses.is_dataclass(tp):
        return "a table"
    return str(tp)


def _matches(value, tp) -> bool:
    origin = typing.get_origin(tp)
    if tp is Any:
        return True
    if tp is type(None):
        return value is None
    if origin is Union:
        return any(_matches(value, a) for a in typing.get_args(tp))
    if origin is Literal:
        return isinstance(value, str) and value in typing.get_args(tp)
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if tp is str:
        return isinstance(value, str)
    if tp is list:
        return isinstance(value, list)
    if tp is dict:
        return isinstance(value, dict)
    if dataclasses.is_dataclass(tp):
        return isinstance(value, dict)
    return False


def _check_finite(value, origin: str, key: str) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{origin}: {key} must be finite, got {value}")
    if isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(v, origin, f"{key}[{i}]")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite(v, origin, f"{key}.{k}")


def _build(cls, data: dict, origin: str, prefix: str, skip=()) -> dict:
    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if f.name not in skip]
    allowed = [f.name for f in fields]
    for key in data:
        sibling = _SIBLINGS.get(prefix[:-1])
        if key not in allowed and sibling and key in {f.name for f in dataclasses.fields(sibling[1])}:
            raise ConfigError(f"{origin}: {prefix + key} is a key of [{sibling[0]}], not of [{prefix[:-1]}]; "
                              f"allowed keys in [{prefix[:-1]}]: {', '.join(allowed)}")
        if key not in allowed:
            raise ConfigError(f"{origin}: unknown key {prefix + key!r}; allowed keys"
                              f"{' in [' + prefix[:-1] + ']' if prefix else ''}: {', '.join(allowed)}")
    out = {}
    for f in fields:
        key = prefix + f.name
        if f.name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{origin}: missing required key {key!r}")
            continue
        value = data[f.name]
        tp = hints[f.name]
        sub_cls = _SECTION_LISTS.get(tuple(key.split(".")))
        if sub_cls is not None:
            if isinstance(value, dict):
                value = [value]
            if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
                raise ConfigError(f"{origin}: {key} must be a table or a list of tables ([[{key}]])")
            out[f.name] = tuple(_make(sub_cls, v, origin, f"{key}[{i}].") for i, v in enumerate(value))
            continue
        if "kinds" in f.metadata:
            if not isinstance(value, dict):
                raise ConfigError(f"{origin}: {key} must be a table, got {_describe(value)}")
            out[f.name] = _make(f.metadata["kinds"], value, origin, key + ".")
            continue
        if dataclasses.is_dataclass(tp):
            if not isinstance(value, dict):
                raise ConfigError(f"{origin}: {key} must be a table, got {_describe(value)}")
            out[f.name] = _make(tp, value, origin, key + ".")
            continue
        if not _matches(value, tp):
            raise ConfigError(f"{origin}: {key} must be {_type_name(tp)}, got {_describe(value)}")
        _check_finite(value, origin, key)
        out[f.name] = value
    return out


def _make(cls, data, origin, prefix):
    if isinstance(cls, KindedSection):
        return _make_kinded(cls, data, origin, prefix)
    return cls(**_build(cls, data, origin, prefix))


def _make_kinded(spec: KindedSection, data: dict, origin: str, prefix: str):
    """A section checked against the keys of the kind it names; another kind's key is refused."""
    tag = spec.tag
    if tag not in data and spec.default is None:
        raise ConfigError(f"{origin}: missing required key {prefix + tag!r} (one of {', '.join(map(repr, spec.registry))})")
    kind = data.get(tag, spec.default)
    if not (isinstance(kind, str) and kind in spec.registry):
        raise ConfigError(f"{origin}: {prefix}{tag} must be one of {', '.join(map(repr, spec.registry))}, "
                          f"got {_describe(kind)}")
    cls = spec.section_class(kind)
    allowed = [f.name for f in dataclasses.fields(cls)]
    for key in data:
        if key in allowed:
            continue
        owners = spec.owners(key)
        if not owners:
            raise ConfigError(f"{origin}: unknown key {prefix + key!r}; allowed keys in [{prefix[:-1]}]: "
                              f"{', '.join(spec.all_keys())}")
        raise ConfigError(f"{origin}: {prefix}{key} is a key of {tag} = {' or '.join(map(repr, owners))}, not of "
                          f"{tag} = {kind!r}; allowed keys with {tag} = {kind!r}: {', '.join(allowed)}")
    return cls(**_build(cls, data, origin, prefix))


def _describe(value) -> str:
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, str):
        return f"{value!r} (a string)"
    if isinstance(value, (int, float)):
        return f"{value!r} (a number)"
    if isinstance(value, list):
        return f"{value!r} (a list)" if len(repr(value)) <= 40 else "a list"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__
