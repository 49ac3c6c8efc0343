"""Sweep files (TOML): a base scenario, a grid and/or seeded random draws, and what to write.

A sweep expands into *members*, one scenario each::

    name = "p_sweep"                                  # default: the file's stem
    description = "..."
    scenario = "../scenarios/paper_afc_20.toml"       # required, relative to the sweep file
    seed = 1                                          # integer >= 0 (default 0): the random draws

    [overrides]                                       # set on every member
    "timing.duration" = 5.0

    [grid]                                            # product of the lists, in file order, last key fastest
    "plant.error.p" = [0.2, 0.5]
    "controller.name" = ["adaptive_fuzzy", "robust", "computed_torque"]

    [random]                                          # N seeded draws per grid point
    draws = 10
    scenario_seed = true                              # each draw gets its own scenario seed (default true)
    "plant.error" = { kind = "random", mass = 0.3, inertia = 0.3 }   # a value: set on every draw
    "initial.q" = { uniform = [[-0.1, -0.1], [0.1, 0.1]] }          # a distribution: drawn per draw

    [execution]
    batch = 64                                        # members per task, simulated together (default 1)

    [outputs]
    table = "csv"                                     # or "parquet" (needs pandas and pyarrow)
    window = [2.5, 5.0]                               # windowed metrics; default the second half
    plots = true

Keys are dotted scenario keys (quoted, or written as nested tables). A table
value is merged key by key (``"controller" = {name = "robust"}`` sets
``controller.name`` only); any other value replaces. Distributions:
``{uniform = [lo, hi]}``, ``{normal = [mean, std]}``, ``{integers = [lo, hi]}``
(inclusive) with numbers or equal-length lists, and ``{choice = [a, b, ...]}``.

With ``batch`` > 1, members that share robot, reference, timing and
controller class are simulated together by :mod:`afcontrol.batch` (their
metrics agree with one-at-a-time runs to about 1e-12); the others run one at
a time in the same task.

Draw d of key k uses the generator ``default_rng([seed, d, hash(k)])`` and the
scenario seed of draw d is drawn from ``SeedSequence([seed, d])``: draws do not
depend on the order of the keys, and draw d is the same at every grid point
(every controller meets the same random plants). Members are ordered grid
point by grid point, draws innermost.

Every member is checked against the scenario schema before anything runs;
errors name the sweep file and the key. Its ``run_id`` is a hash of its
scenario (after all overrides) and of the metrics window.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from afcontrol.errors import ConfigError
from afcontrol.output import check_name
from afcontrol.scenario.schema import _describe
from afcontrol.scenario.toml_file import check_data, read_toml

#: Allowed top-level keys of a sweep file.
TOP_KEYS = ("name", "description", "scenario", "seed", "overrides", "grid", "random", "execution", "outputs")
#: Allowed keys of [execution].
EXECUTION_KEYS = ("batch",)
#: Allowed keys of [outputs].
OUTPUT_KEYS = ("table", "window", "plots")
#: Table formats.
TABLE_FORMATS = ("csv", "parquet")
#: Distribution names in [random].
DISTRIBUTIONS = ("uniform", "normal", "integers", "choice")
#: Reserved (non-scenario) keys of [random].
RANDOM_KEYS = ("draws", "scenario_seed")


@dataclass(frozen=True)
class Member:
    """One run of a sweep.

    Attributes:
        index: Position in the sweep (0-based).
        run_id: Stable id: hash of the member's scenario and the metrics window.
        params: The varied values, ``{dotted key: value}`` (grid leaves, drawn
            values, ``draw`` and ``seed`` for random draws): the parameter columns
            of the results table.
        overrides: Every dotted key set on the base scenario (flattened).
        scenario: The member's checked scenario mapping (``Scenario.raw``).
    """

    index: int
    run_id: str
    params: dict
    overrides: dict
    scenario: dict

    def label(self) -> str:
        """``key=value, ...`` of the varied parameters."""
        return ", ".join(f"{k}={_short(v)}" for k, v in self.params.items()) or "base scenario"


@dataclass(frozen=True)
class Sweep:
    """A checked sweep file.

    Attributes:
        path: The sweep file.
        name, description: From the file.
        scenario_path: The base scenario file (resolved).
        base: The base :class:`~afcontrol.scenario.Scenario`.
        seed: Seed of the random draws.
        overrides, grid: Flattened ``{dotted key: value}`` / ``{dotted key: [values]}``.
        draws: Number of random draws per grid point (0: none).
        random: ``{dotted key: value or distribution}`` of [random].
        scenario_seed: Whether each draw gets its own scenario seed.
        batch: Members per task (simulated together when compatible); 1: one at a time.
        table: "csv" or "parquet".
        window: (t0, t1) of the windowed metrics, or None (second half).
        plots: Whether to write the summary plots.
        members: The expanded runs.
    """

    path: str
    name: str
    description: str
    scenario_path: str
    base: Any
    seed: int
    overrides: dict
    grid: dict
    draws: int
    random: dict
    scenario_seed: bool
    batch: int
    table: str
    window: Optional[tuple]
    plots: bool
    members: tuple = field(repr=False)

    @property
    def param_columns(self) -> list[str]:
        """Parameter column names, in order of first appearance."""
        return list(dict.fromkeys(k for m in self.members for k in m.params))

    def shape(self) -> str:
        """E.g. ``"grid 2 x 3, 10 draws"``."""
        parts = []
        if self.grid:
            parts.append("grid " + " x ".join(str(len(v)) for v in self.grid.values()))
        if self.draws:
            parts.append(f"{self.draws} draw{'s' if self.draws != 1 else ''}")
        return ", ".join(parts)


# ------------------------------------------------------------------------------------ loading


def load_sweep(path, robot_options: dict | None = None) -> Sweep:
    """Read and check a sweep file and expand its members (nothing is run or written).

    Args:
        robot_options: ``package_dirs`` and/or ``missing_meshes`` applied to the
            base scenario (the command line's ``--package-dir``, ``--missing-meshes``;
            see :func:`afcontrol.scenario.build.with_robot_options`).

    Raises:
        ConfigError: With the file and the offending key in the message.
    """
    p = Path(path)
    return sweep_from_dict(read_toml(p, "sweep"), path=str(p), robot_options=robot_options)


def sweep_from_dict(data: dict, path: str, robot_options: dict | None = None) -> Sweep:
    """Check a parsed sweep mapping (``path`` names the file and anchors relative paths)."""
    from afcontrol.scenario import load_scenario

    o = path
    if not isinstance(data, dict):
        raise ConfigError(f"{o}: a sweep must be a table, got {type(data).__name__}")
    check_data(data, o)
    for key in data:
        if key not in TOP_KEYS:
            raise ConfigError(f"{o}: unknown key {key!r}; allowed keys: {', '.join(TOP_KEYS)}")
    name = data.get("name", Path(path).stem)
    description = data.get("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            raise ConfigError(f"{o}: {key} must be a string, got {_describe(value)}")
    check_name(name, o, "name" if "name" in data else "name (by default the file's stem)")
    if "scenario" not in data:
        raise ConfigError(f"{o}: missing required key 'scenario' (the base scenario file, relative to the sweep)")
    if not isinstance(data["scenario"], str):
        raise ConfigError(f"{o}: scenario must be a string (a path), got {_describe(data['scenario'])}")
    scenario_path = Path(data["scenario"])
    if not scenario_path.is_absolute():
        scenario_path = Path(path).resolve().parent / scenario_path
    try:
        base = load_scenario(scenario_path)
        if robot_options:
            from afcontrol.scenario.build import with_robot_options

            base = with_robot_options(base, **robot_options)
    except ConfigError as exc:
        raise ConfigError(f"{o}: base scenario: {exc}") from None
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{o}: seed must be an integer >= 0, got {_describe(seed)}")

    overrides = _flatten(_table(data, "overrides", o), o, "overrides")
    grid = _flatten(_table(data, "grid", o), o, "grid")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{o}: [grid] {key!r} must be a non-empty list of values, got {_describe(values)}")
    rnd_raw = _table(data, "random", o)
    draws, scenario_seed, rnd = 0, True, {}
    if rnd_raw:
        if "draws" not in rnd_raw:
            raise ConfigError(f"{o}: [random] needs draws (the number of random draws, an integer >= 1)")
        draws = rnd_raw["draws"]
        if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
            raise ConfigError(f"{o}: random.draws must be an integer >= 1, got {_describe(draws)}")
        scenario_seed = rnd_raw.get("scenario_seed", True)
        if not isinstance(scenario_seed, bool):
            raise ConfigError(f"{o}: random.scenario_seed must be true or false, got {_describe(scenario_seed)}")
        rnd = _flatten({k: v for k, v in rnd_raw.items() if k not in RANDOM_KEYS}, o, "random", distributions=True)
        for key, value in rnd.items():
            if _is_distribution(value):
                _check_distribution(value, o, key)
    for section, keys in (("overrides", overrides), ("grid", grid), ("random", rnd)):
        for key in keys:
            _check_scenario_key(key, o, section)
    for key in grid:
        for other in rnd:
            if key == other or key.startswith(other + ".") or other.startswith(key + "."):
                raise ConfigError(f"{o}: {key!r} is varied by [grid] and {other!r} by [random]; vary a key in one "
                                  f"place only")
    if not grid and not draws:
        raise ConfigError(f"{o}: nothing to sweep: add a [grid] table and/or [random] with draws")

    execution = _table(data, "execution", o)
    for key in execution:
        if key not in EXECUTION_KEYS:
            raise ConfigError(f"{o}: unknown key {'execution.' + key!r}; allowed keys in [execution]: "
                              f"{', '.join(EXECUTION_KEYS)}")
    batch = execution.get("batch", 1)
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise ConfigError(f"{o}: execution.batch must be an integer >= 1, got {_describe(batch)}")

    outputs = _table(data, "outputs", o)
    for key in outputs:
        if key not in OUTPUT_KEYS:
            raise ConfigError(f"{o}: unknown key {'outputs.' + key!r}; allowed keys in [outputs]: "
                              f"{', '.join(OUTPUT_KEYS)}")
    table = outputs.get("table", "csv")
    if table not in TABLE_FORMATS:
        raise ConfigError(f"{o}: outputs.table must be one of {', '.join(map(repr, TABLE_FORMATS))}, "
                          f"got {_describe(table)}")
    window = outputs.get("window")
    if window is not None:
        ok = (isinstance(window, list) and len(window) == 2
              and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in window)
              and window[0] < window[1])
        if not ok:
            raise ConfigError(f"{o}: outputs.window must be [t0, t1] with t0 < t1 (s), got {_describe(window)}")
        window = (float(window[0]), float(window[1]))
    plots = outputs.get("plots", True)
    if not isinstance(plots, bool):
        raise ConfigError(f"{o}: outputs.plots must be true or false, got {_describe(plots)}")

    members = _expand(base, o, seed, overrides, grid, draws, rnd, scenario_seed, window)
    return Sweep(path=path, name=name, description=description, scenario_path=str(scenario_path), base=base,
                 seed=seed, overrides=overrides, grid=grid, draws=draws, random=rnd, scenario_seed=scenario_seed,
                 batch=batch, table=table, window=window, plots=plots, members=tuple(members))


# ------------------------------------------------------------------------------------ expansion


def _expand(base, o, seed, overrides, grid, draws, rnd, scenario_seed, window) -> list[Member]:
    from afcontrol.controllers import controller_class

    points = list(itertools.product(*grid.values())) if grid else [()]
    members: list[Member] = []
    seen: dict[str, int] = {}
    for point in points:
        gparams: dict = {}
        for key, value in zip(grid, point):
            gparams.update(_flatten({key: value}, o, "grid") if isinstance(value, dict) else {key: value})
        for d in range(draws or 1):
            params = dict(gparams)
            ov = dict(overrides)
            ov.update(gparams)
            if draws:
                params["draw"] = d
                for key, value in rnd.items():
                    if _is_distribution(value):
                        drawn = _draw(value, np.random.default_rng([seed, d, _key_hash(key)]))
                        params[key] = drawn
                        ov[key] = drawn
                    else:
                        ov.update(_flatten({key: value}, o, "random") if isinstance(value, dict) else {key: value})
                if scenario_seed:
                    sseed = int(np.random.SeedSequence([seed, d]).generate_state(1)[0])
                    params["seed"] = sseed
                    ov["seed"] = sseed
            index = len(members)
            try:
                sc = base.with_overrides(ov)
            except ConfigError as exc:
                raise ConfigError(f"{o}: member {index} ({_label(params)}): {exc}") from None
            name = sc.controller.name
            try:
                controller_class(name)  # an unknown controller is refused here, naming the member
                sc = own_controller_params(sc, base.controller.name, ov)
            except ConfigError as exc:
                raise ConfigError(f"{o}: member {index} ({_label(params)}): {exc}") from None
            _check_controller_params(name, sc.controller.params, o, index, params)
            run_id = _run_id(sc.raw, window)
            if run_id in seen:
                raise ConfigError(f"{o}: members {seen[run_id]} and {index} are the same run ({_label(params)}); "
                                  f"remove the repeated value")
            seen[run_id] = index
            members.append(Member(index=index, run_id=run_id, params=params, overrides=ov, scenario=sc.raw))
    return members


def own_controller_params(sc, base_name: str, ov: dict):
    """A member that runs another controller than the base scenario's gets that controller's parameters.

    As ``afcontrol compare`` does (:func:`afcontrol.scenario.build.controller_params`): its
    [controller.baselines.<name>] table, else its paper preset (where one exists) with the scenario's alpha and
    beta, else its defaults; ``controller.params.*`` keys the sweep sets itself are applied on top.
    """
    from afcontrol.scenario.build import controller_params

    name = sc.controller.name
    if name == base_name:
        return sc
    explicit = {k: v for k, v in ov.items() if k == "controller.params" or k.startswith("controller.params.")}
    if "controller.params" in explicit:
        return sc
    own = controller_params(sc, name, own=base_name)
    return sc.with_overrides({"controller.params": own, **explicit})


def _check_controller_params(name: str, params: dict, o, index, mparams) -> None:
    from afcontrol.controllers import unknown_parameters

    unknown, allowed = unknown_parameters(name, params, scenario=True)  # the check `afcontrol run` makes
    if unknown:
        raise ConfigError(f"{o}: member {index} ({_label(mparams)}): controller.params: unknown parameter "
                          f"{unknown[0]!r} for {name}; allowed: {', '.join(['preset'] + allowed)}")


def _run_id(scenario: dict, window) -> str:
    payload = json.dumps({"scenario": scenario, "window": list(window) if window else None}, sort_keys=True,
                         separators=(",", ":"))
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def _key_hash(key: str) -> int:
    return int.from_bytes(hashlib.sha256(key.encode()).digest()[:4], "little")


# ------------------------------------------------------------------------------------ distributions


def _is_distribution(value) -> bool:
    return isinstance(value, dict) and any(k in DISTRIBUTIONS for k in value)


def _check_distribution(spec: dict, o, key) -> None:
    if len(spec) != 1:
        raise ConfigError(f"{o}: [random] {key!r}: a distribution is one key ({', '.join(DISTRIBUTIONS)}), "
                          f"got keys {', '.join(sorted(spec))}")
    (kind, args), = spec.items()
    where = f"{o}: [random] {key!r}: {kind}"
    if kind == "choice":
        if not isinstance(args, list) or not args:
            raise ConfigError(f"{where} needs a non-empty list of values, got {_describe(args)}")
        return
    if not isinstance(args, list) or len(args) != 2:
        names = {"uniform": "[lo, hi]", "normal": "[mean, std]", "integers": "[lo, hi]"}[kind]
        raise ConfigError(f"{where} needs {names}, got {_describe(args)}")
    a, b = (np.asarray(x) for x in args)
    numeric = all(np.issubdtype(x.dtype, np.number) and x.dtype != bool and x.ndim <= 1 for x in (a, b))
    if not numeric or a.shape != b.shape or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ConfigError(f"{where} needs two finite numbers or two lists of the same length, got {args!r}")
    if kind == "integers" and not all(np.issubdtype(x.dtype, np.integer) for x in (a, b)):
        raise ConfigError(f"{where} needs integers, got {args!r}")
    if kind == "normal":
        if np.any(b < 0):
            raise ConfigError(f"{where}: std must be >= 0, got {args[1]!r}")
    elif np.any(a > b):
        raise ConfigError(f"{where}: lo must be <= hi, got {args!r}")


def _draw(spec: dict, rng: np.random.Generator):
    (kind, args), = spec.items()
    if kind == "choice":
        return args[int(rng.integers(len(args)))]
    a, b = np.asarray(args[0]), np.asarray(args[1])
    if kind == "uniform":
        x = rng.uniform(a, b)
    elif kind == "normal":
        x = rng.normal(a, b)
    else:
        x = rng.integers(a, b, endpoint=True)
    return x.tolist() if np.ndim(x) else (int(x) if kind == "integers" else float(x))


# ------------------------------------------------------------------------------------ key checks


def _table(data, key, o) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ConfigError(f"{o}: {key} must be a table ([{key}]), got {_describe(value)}")
    return value


def _flatten(table: dict, o, section, prefix: str = "", distributions: bool = False) -> dict:
    """{dotted leaf key: value}; nested tables are key levels, a distribution table is a leaf."""
    out = {}
    for key, value in table.items():
        full = f"{prefix}{key}"
        if isinstance(value, dict) and value and not (distributions and _is_distribution(value)):
            out.update(_flatten(value, o, section, full + ".", distributions))
        else:
            if full in out:
                raise ConfigError(f"{o}: [{section}] sets {full!r} twice")
            out[full] = value
    return out


def _check_scenario_key(key: str, o, section: str) -> None:
    """Raise unless ``key`` names a field of the scenario schema (free below a table-valued field)."""
    import dataclasses
    import typing

    from afcontrol.scenario.schema import Scenario

    cls = Scenario
    parts = key.split(".")
    for i, part in enumerate(parts):
        fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in ("path", "raw")}
        if part not in fields:
            where = f"in [{'.'.join(parts[:i])}]" if i else "at the top level"
            raise ConfigError(f"{o}: [{section}] {key!r} is not a scenario key; allowed {where}: "
                              f"{', '.join(fields)}")
        if "kinds" in fields[part].metadata:  # keys chosen by kind: any kind's key here, the member checks the rest
            cls = fields[part].metadata["kinds"].union_class(part)
            continue
        tp = typing.get_type_hints(cls)[part]
        if dataclasses.is_dataclass(tp):
            cls = tp
            continue
        if i < len(parts) - 1 and not _is_table_type(tp):
            raise ConfigError(f"{o}: [{section}] {key!r} is not a scenario key: {'.'.join(parts[:i + 1])!r} "
                              f"is a value, not a table")
        return
    # a whole section, e.g. "controller" = {name = ...}: merged, and checked with each member


def _is_table_type(tp) -> bool:
    import typing

    if tp is dict or typing.get_origin(tp) is dict:
        return True
    return any(_is_table_type(a) for a in typing.get_args(tp))


def _short(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(_short(v) for v in value) + "]"
    return str(value)


def _label(params: dict) -> str:
    return ", ".join(f"{k}={_short(v)}" for k, v in params.items()) or "base scenario"
