"""Controllers behind one interface, and the registry that names them.

``make_controller(name, robot, dt, **params)`` builds one by its registry name.
"""

from __future__ import annotations

from afcontrol.controllers.adaptive_fuzzy import AdaptiveFuzzyController
from afcontrol.controllers.base import Controller
from afcontrol.controllers.computed_torque import ComputedTorque
from afcontrol.controllers.pd import PDGravity
from afcontrol.controllers.robust import RobustController
from afcontrol.errors import ConfigError

#: Registry name -> controller class.
REGISTRY: dict[str, type[Controller]] = {c.name: c for c in (
    AdaptiveFuzzyController, RobustController, ComputedTorque, PDGravity)}


def make_controller(name: str, robot, dt: float, **params) -> Controller:
    """Build a registered controller; unknown names or parameters raise with the allowed ones."""
    cls = REGISTRY.get(name)
    if cls is None:
        raise ConfigError(f"unknown controller {name!r}; choose from {', '.join(sorted(REGISTRY))}")
    import inspect

    allowed = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "robot", "dt")]
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise TypeError(f"{name}: unknown parameter(s) {', '.join(unknown)}; allowed: {', '.join(allowed)}")
    return cls(robot, dt, **params)


__all__ = ["REGISTRY", "AdaptiveFuzzyController", "ComputedTorque", "Controller", "PDGravity", "RobustController",
           "make_controller"]
