"""Controllers behind one interface, and the registry that names them.

``make_controller(name, robot, dt, **params)`` builds one by its registry name;
``register(cls)``, ``load_plugin(spec)`` and the ``afcontrol.controllers``
entry-point group add the user's own (:mod:`afcontrol.controllers.registry`).
"""

from __future__ import annotations

import inspect

import afcontrol.numba_cache  # noqa: F401 - before any kernel: their cache stamps cover every kernel file
from afcontrol.controllers.adaptive_fuzzy import AdaptiveFuzzyController
from afcontrol.controllers.base import Controller
from afcontrol.controllers.computed_torque import ComputedTorque
from afcontrol.controllers.pd import PDGravity
from afcontrol.controllers.registry import (REGISTRY, controller_class, load_entry_points, load_plugin, load_plugins,
                                            register, register_builtin)
from afcontrol.controllers.robust import RobustController
from afcontrol.controllers.slotine_li import SlotineLi
from afcontrol.controllers.tuning import DESIGN_KEYS

register_builtin(AdaptiveFuzzyController, RobustController, ComputedTorque, PDGravity, SlotineLi)

#: Keys of a scenario's [controller.params] that are not constructor keywords: the preset and its design bounds.
SCENARIO_KEYS = ("preset",) + DESIGN_KEYS


def parameter_names(cls: type[Controller]) -> list[str]:
    """The constructor keywords of a controller class (robot and dt excepted), in order."""
    return [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "robot", "dt")]


def unknown_parameters(name: str, params, scenario: bool = False) -> tuple[list[str], list[str]]:
    """THE check of controller parameters: (unknown keys, sorted; the constructor keywords).

    ``scenario=True`` checks ``[controller.params]`` as scenarios and sweeps give
    it: ``preset``, the tuned preset's design bounds (``DESIGN_KEYS``) and the
    class's ``tuning_keys`` are allowed too, since they are resolved before the controller is made.
    ``make_controller`` checks constructor keywords only.
    """
    cls = controller_class(name)
    allowed = parameter_names(cls)
    extra = set(SCENARIO_KEYS) | set(cls.tuning_keys) if scenario else set()
    return sorted(set(params) - set(allowed) - extra), allowed


def make_controller(name: str, robot, dt: float, **params) -> Controller:
    """Build a registered controller; unknown names or parameters raise with the allowed ones."""
    unknown, allowed = unknown_parameters(name, params)
    if unknown:
        raise TypeError(f"{name}: unknown parameter(s) {', '.join(unknown)}; allowed: {', '.join(allowed)}")
    return controller_class(name)(robot, dt, **params)


__all__ = ["REGISTRY", "SCENARIO_KEYS", "AdaptiveFuzzyController", "ComputedTorque", "Controller", "PDGravity",
           "RobustController", "SlotineLi", "controller_class", "load_entry_points", "load_plugin", "load_plugins",
           "make_controller", "parameter_names", "register", "unknown_parameters"]
