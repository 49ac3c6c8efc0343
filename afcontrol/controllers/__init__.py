"""Controllers behind one interface, and the registry that names them.

``make_controller(name, robot, dt, **params)`` builds one by its registry name;
``register(cls)``, ``load_plugin(spec)`` and the ``afcontrol.controllers``
entry-point group add the user's own (:mod:`afcontrol.controllers.registry`).
"""

from __future__ import annotations

from afcontrol.controllers.adaptive_fuzzy import AdaptiveFuzzyController
from afcontrol.controllers.base import Controller
from afcontrol.controllers.computed_torque import ComputedTorque
from afcontrol.controllers.pd import PDGravity
from afcontrol.controllers.registry import (REGISTRY, controller_class, load_entry_points, load_plugin, load_plugins,
                                            register, register_builtin)
from afcontrol.controllers.robust import RobustController
from afcontrol.controllers.slotine_li import SlotineLi

register_builtin(AdaptiveFuzzyController, RobustController, ComputedTorque, PDGravity, SlotineLi)


def make_controller(name: str, robot, dt: float, **params) -> Controller:
    """Build a registered controller; unknown names or parameters raise with the allowed ones."""
    cls = controller_class(name)
    import inspect

    allowed = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "robot", "dt")]
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise TypeError(f"{name}: unknown parameter(s) {', '.join(unknown)}; allowed: {', '.join(allowed)}")
    return cls(robot, dt, **params)


__all__ = ["REGISTRY", "AdaptiveFuzzyController", "ComputedTorque", "Controller", "PDGravity", "RobustController",
           "SlotineLi", "controller_class", "load_entry_points", "load_plugin", "load_plugins", "make_controller",
           "register"]
