"""What the tuned preset reads from a scenario, as the plain values :func:`tuned_params` takes.

The controllers' floor never sees a :class:`Scenario`: here its
``controller.params`` (α, β and the designer's bounds ``error_bound``,
``disturbance_bound``, ``friction_bound``) or, without them, the scenario's
statement of the uncertainty ([plant.error]'s bound, the [plant.friction]
coefficients, the [[plant.disturbance]] signal) become numbers and objects; a
stated ``plant.torque_limit`` turns the anti-windup on (``controller.params.anti_windup``
sets it either way).
"""

from __future__ import annotations

import math

from afcontrol.controllers.tuning import DEFAULT_ERROR_BOUND, DESIGN_KEYS, Tuning, tuned_params
from afcontrol.errors import ConfigError
from afcontrol.model import RobotModel
from afcontrol.plant import Friction
from afcontrol.scenario.parts import build_disturbance, build_error, build_friction
from afcontrol.scenario.schema import Scenario
from afcontrol.scenario.sensing import measurement_lag

#: Controller parameters that are options of the derivation too (it derives the settings for them).
TUNING_PARAMS = ("layout", "max_rules", "adapt_ratio")


def error_bound(sc: Scenario, robot: RobotModel) -> tuple[float, str]:
    """The parameter-error bound p that [plant.error] states, and where it came from.

    The kind's ``bound()`` (``scale`` → |p|; ``random`` → max(mass, inertia));
    ``none`` → :data:`~afcontrol.controllers.tuning.DEFAULT_ERROR_BOUND`.
    """
    kind = sc.plant.error.kind
    err = build_error(sc, robot)
    if err is None:
        return DEFAULT_ERROR_BOUND, f"plant.error: none, default bound {DEFAULT_ERROR_BOUND:g}"
    if not hasattr(err, "bound"):
        raise ConfigError(f"tuned preset: plant.error kind {kind!r} states no bound (its class has no bound()); "
                          f"set controller.params.error_bound")
    p, reason = err.bound()
    return p, f"plant.error: {kind}, {reason}"


def design_error_bound(value) -> float:
    """The designer's ``error_bound`` as a float in [0, 1); anything else is a one-line :class:`ConfigError`."""
    try:
        p = float(value)
    except (TypeError, ValueError):
        p = math.nan
    if not (math.isfinite(p) and 0.0 <= p < 1.0):
        raise ConfigError(f"tuned preset: error_bound must be in [0, 1), got {value!r}")
    return p


def tuning_inputs(sc: Scenario, robot: RobotModel, design: dict | None = None, params: dict | None = None) -> dict:
    """Keyword arguments of :func:`tuned_params` for a scenario.

    Args:
        sc: The scenario.
        robot: Its nominal model.
        design: Design bounds (a subset of ``DESIGN_KEYS``) replacing the scenario's statement.
        params: The controller parameters being built (α, β, layout, max_rules); default the
            scenario's ``controller.params``.
    """
    params = sc.controller.params if params is None else params
    design = dict(design or {})
    bad = sorted(set(design) - set(DESIGN_KEYS))
    if bad:
        raise ConfigError(f"tuned preset: unknown design bound {bad[0]!r}; allowed: {', '.join(DESIGN_KEYS)}")
    out = {"alpha": params.get("alpha", 100.0), "beta": params.get("beta", 100.0)}
    out.update({k: params[k] for k in TUNING_PARAMS if k in params and params[k] != "auto"})
    if "error_bound" in design:
        p = design_error_bound(design["error_bound"])
        out["error_bound"], out["error_source"] = p, f"design bound error_bound = {p:g}"
    else:
        out["error_bound"], out["error_source"] = error_bound(sc, robot)
    if "disturbance_bound" in design:
        out["disturbance_bound"] = design["disturbance_bound"]
    else:
        out["disturbance"] = build_disturbance(sc, robot)  # the stated τ_d(t)
    lag = measurement_lag(sc)
    if lag > 0:
        out["measurement_lag"] = lag
    if "anti_windup" in params:
        out["anti_windup"], out["anti_windup_source"] = params["anti_windup"], "controller.params.anti_windup"
    elif sc.plant.torque_limit is not None:
        out["anti_windup"], out["anti_windup_source"] = True, "plant.torque_limit is stated"
    if "friction_bound" in design:
        out["friction_bound"] = design["friction_bound"]
    else:
        friction = build_friction(sc, robot)
        out["friction"] = friction if friction is not None else Friction.none(robot.nv)
    return out


def scenario_tuning(sc: Scenario, robot: RobotModel, trajectory, timing, design: dict | None = None,
                    params: dict | None = None, **options) -> Tuning:
    """:func:`tuned_params` with the values :func:`tuning_inputs` reads from the scenario."""
    return tuned_params(robot, trajectory, timing, **tuning_inputs(sc, robot, design, params), **options)


def _names(items) -> str:
    items = list(items)
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def tuned_settings(cls, sc: Scenario, robot: RobotModel, trajectory, timing, design: dict | None = None,
                   params: dict | None = None):
    """The tuned preset of any controller class with a ``tune`` (its derived parameters, and the derivation).

    ``cls.tune(robot, trajectory, timing, **inputs)`` receives those of the
    scenario's values below that its signature names (a ``**`` catch-all
    takes the derivation options ``layout``, ``max_rules`` and ``adapt_ratio`` too):
    :func:`tuning_inputs` (α, β, ``error_bound`` and ``error_source``, the
    disturbance and friction or their design bounds), ``q0`` and ``v0`` (the
    initial state), and any other keyword the user gave in ``params`` (e.g.
    Slotine–Li's friction columns). A key of ``cls.tuning_keys`` (e.g. α, β)
    missing from ``params`` is read from the scenario's [controller.params],
    so a baseline is tuned at the scenario's bandwidth.

    Returns:
        (parameters, the tune's result).

    Raises:
        ConfigError: The class has no tuned preset, or a design bound its tune does not take.
    """
    import inspect

    from afcontrol.controllers.registry import REGISTRY
    from afcontrol.scenario.parts import initial_state

    tune = getattr(cls, "tune", None)
    if tune is None:
        have = sorted(name for name, c in REGISTRY.items() if getattr(c, "tune", None) is not None)
        raise ConfigError(f"preset 'tuned' exists for {_names(have)} only, not {cls.name!r}")
    params = dict(params or {})
    design = dict(design or {})
    sig = inspect.signature(tune).parameters
    if list(sig)[:3] != ["robot", "trajectory", "timing"]:
        raise ConfigError(f"{cls.name}'s tune must take (robot, trajectory, timing, ...) first, got "
                          f"{inspect.signature(tune)}")
    catch_all = any(p.kind is p.VAR_KEYWORD for p in sig.values())
    takes = [k for k in DESIGN_KEYS if k in sig]
    bad = sorted(set(design) - set(takes))
    if bad:
        raise ConfigError(f"design bound {bad[0]!r} is not used by {cls.name}'s tuned preset; "
                          f"allowed: {', '.join(takes)}")
    for key in cls.tuning_keys:
        if key not in params and key in sc.controller.params:
            params[key] = sc.controller.params[key]
    pool = tuning_inputs(sc, robot, design, params)
    if "q0" in sig or "v0" in sig:
        pool["q0"], pool["v0"] = initial_state(sc, robot, trajectory.evaluate(0.0).qd.copy())
    pool.update({k: v for k, v in params.items() if k in sig and k not in pool})
    inputs = {k: v for k, v in pool.items() if k in sig or (catch_all and k in TUNING_PARAMS)}
    result = tune(robot, trajectory, timing, **inputs)
    if not isinstance(getattr(result, "params", None), dict):
        raise ConfigError(f"{cls.name}'s tune must return an object with a dict 'params', got {type(result).__name__}")
    return result.params, result
