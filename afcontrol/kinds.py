"""Registries of kinds: how a scenario names a disturbance, a trajectory, a parameter error or a friction.

A kind is a class that declares, beside its code, its scenario name and its keys::

    class Gust(Disturbance):
        kind = "gust"
        keys = {"value": Key("per_joint"), "t_on": Key("number", 0.0), "length": Key("number", 0.1)}

        def __init__(self, value, t_on, length): ...

    DISTURBANCES.add(Gust)   # the registration line

The scenario schema picks the keys of a section by its ``kind`` (another kind's
key is refused with the allowed keys), converts each value by its :class:`Key`
form (``"per_joint"`` → an (n,) float array, ``"number"`` → float, ...) and
builds the object with ``cls.from_keys(robot, **values)``; its default is
``cls(**values)``. A kind that only fits a fixed joint count sets ``joints``.

Registries: :data:`afcontrol.plant.DISTURBANCES`, :data:`afcontrol.plant.ERRORS`,
:data:`afcontrol.plant.FRICTIONS`, :data:`afcontrol.trajectories.TRAJECTORIES`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


class _Required:
    def __repr__(self) -> str:
        return "required"


#: Default of a key that must be given.
REQUIRED = _Required()

#: Value forms a key can take, and what the class receives.
FORMS = {
    "number": "a number → float",
    "integer": "an integer → int",
    "per_joint": "a number or a list of n numbers → (n,) float array",
    "per_joint_or_pose": "\"pose\" (the robot's reference pose), a number or a list of n → (n,) float array",
    "list": "a (nested) list of numbers → float array",
    "path": "a file path, relative to the scenario file → pathlib.Path",
    "seed": "an integer; absent: drawn from the scenario's seed → int",
    "choice": "one of the key's ``choices`` (strings) → str",
    "terms": "a number, or per joint a number or a list of numbers (joints may differ in length) → as written",
}


@dataclass(frozen=True)
class Key:
    """One scenario key of a kind.

    Attributes:
        form: One of :data:`FORMS`.
        default: Value when the key is absent (in scenario form, before conversion), or :data:`REQUIRED`.
        choices: The allowed strings of a ``"choice"`` key.
    """

    form: str
    default: Any = REQUIRED
    choices: tuple = ()

    def __post_init__(self):
        if self.form not in FORMS:
            raise ValueError(f"Key form must be one of {', '.join(FORMS)}, got {self.form!r}")
        if (self.form == "choice") != bool(self.choices):
            raise ValueError("a Key has choices exactly when its form is 'choice'")


class Kind:
    """What a registered class provides: ``kind``, ``keys``, optionally ``joints`` and ``from_keys``."""

    kind: str = ""
    keys: dict = {}
    joints: int | None = None

    @classmethod
    def from_keys(cls, robot, **values):
        """The object for the converted key values (robot: the nominal :class:`~afcontrol.model.RobotModel`)."""
        return cls(**values)


class Registry:
    """Kind name → class, in registration order.

    Args:
        what: What the kinds are, for messages ("disturbance").
        none: If True, the kind ``"none"`` (no keys, builds ``None``) is registered first.
    """

    def __init__(self, what: str, none: bool = False):
        self.what = what
        self._kinds: dict[str, type] = {}
        if none:
            self._kinds["none"] = _NoneKind

    def add(self, cls: type) -> type:
        """Register ``cls`` under ``cls.kind``; returns ``cls`` (usable as a decorator)."""
        kind = getattr(cls, "kind", None)
        if not isinstance(kind, str) or not kind:
            raise ValueError(f"{self.what} kind {cls.__name__} must declare kind = '<name>'")
        if kind in self._kinds and self._kinds[kind] is not cls:
            raise ValueError(f"{self.what} kind {kind!r} is already registered by {self._kinds[kind].__name__}")
        keys = getattr(cls, "keys", None)
        if not isinstance(keys, dict) or not all(isinstance(k, str) and isinstance(v, Key) for k, v in keys.items()):
            raise ValueError(f"{self.what} kind {kind!r}: keys must be a dict of name -> Key")
        if not hasattr(cls, "from_keys"):
            raise ValueError(f"{self.what} kind {kind!r}: {cls.__name__} needs a from_keys classmethod "
                             f"(subclass afcontrol.kinds.Kind)")
        self._kinds[kind] = cls
        return cls

    def remove(self, kind: str) -> None:
        """Unregister a kind (tests)."""
        del self._kinds[kind]

    def __getitem__(self, kind: str) -> type:
        return self._kinds[kind]

    def __contains__(self, kind) -> bool:
        return kind in self._kinds

    def __iter__(self):
        return iter(list(self._kinds))

    def __len__(self) -> int:
        return len(self._kinds)

    def items(self):
        return list(self._kinds.items())

    def __repr__(self) -> str:
        return f"Registry({self.what!r}: {', '.join(self._kinds)})"


class _NoneKind(Kind):
    """The kind "none": nothing (the plant gets no error, no friction)."""

    kind = "none"
    keys: dict = {}

    @classmethod
    def from_keys(cls, robot, **values):
        return None
