"""Scenario sections whose keys depend on their kind: [plant.error], [plant.friction], [[plant.disturbance]], [trajectory].

A :class:`KindedSection` ties a section to a registry of kinds
(:mod:`afcontrol.kinds`). The keys a section accepts are its tag (``kind``,
or ``source`` for friction), the keys every kind shares (``common``) and the
keys the named kind declares; :meth:`KindedSection.section_class` makes the
frozen dataclass of one kind's section, which the schema checks key by key.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from typing import Literal, Optional, Union

from afcontrol.kinds import REQUIRED, Registry

#: TOML type of each key form (:data:`afcontrol.kinds.FORMS`).
FORM_TYPES = {
    "number": Union[int, float],
    "integer": int,
    "per_joint": Union[int, float, list],
    "per_joint_or_pose": Union[str, int, float, list],
    "list": list,
    "path": str,
    "seed": Optional[int],
    "terms": Union[int, float, list],
}


def form_type(key) -> type:
    """The TOML type a :class:`~afcontrol.kinds.Key` accepts (a ``Literal`` of its choices for ``"choice"``)."""
    return Literal[tuple(key.choices)] if key.form == "choice" else FORM_TYPES[key.form]


@dataclass(frozen=True)
class KindedSection:
    """A section whose keys are chosen by a kind.

    Attributes:
        name: Dotted name of the section ("plant.error").
        registry: The kinds it may name.
        tag: The key that names the kind.
        default: Kind when the tag is absent; None: the tag is required.
        common: (name, type, default) of keys every kind takes.
    """

    name: str
    registry: Registry
    tag: str = "kind"
    default: Optional[str] = None
    common: tuple = ()
    _classes: dict = field(default_factory=dict, compare=False, repr=False)

    def section_class(self, kind: str) -> type:
        """The frozen dataclass of a section with ``tag = kind`` (made once per registered class)."""
        cls = self.registry[kind]
        cached = self._classes.get(kind)
        if cached is not None and cached[0] is cls:
            return cached[1]
        fields = [(self.tag, str, field(default=kind))]
        for name, key in cls.keys.items():
            fields.append((name, form_type(key), _field(key.default)))
        fields += [(name, tp, field(default=default)) for name, tp, default in self.common]
        title = "".join(p.capitalize() for p in f"{kind}_{self.name}".replace(".", "_").split("_"))
        made = dataclasses.make_dataclass(f"{title}Section", fields, frozen=True, kw_only=True)
        made.__module__ = __name__
        made.__doc__ = f"[{self.name}] with {self.tag} = {kind!r}: the keys of {cls.__module__}.{cls.__name__}."
        self._classes[kind] = (cls, made)
        return made

    def default_section(self):
        """The section when the scenario does not give it (``tag = default``)."""
        return self.section_class(self.default)()

    def all_keys(self) -> list[str]:
        """Every key some kind accepts: the tag, each kind's keys in registration order, the common keys."""
        keys = [self.tag]
        for _, cls in self.registry.items():
            keys += [k for k in cls.keys if k not in keys]
        return keys + [name for name, _, _ in self.common if name not in keys]

    def owners(self, key: str) -> list[str]:
        """The kinds that declare ``key``."""
        return [kind for kind, cls in self.registry.items() if key in cls.keys]

    def union_class(self, title: str) -> type:
        """A dataclass listing every key of the section over the kinds registered now (documentation only)."""
        fields = [(self.tag, str, field(default=self.default))]
        for _, cls in self.registry.items():
            for name, key in cls.keys.items():
                if name not in [f[0] for f in fields]:
                    fields.append((name, form_type(key), _field(None if key.default is REQUIRED else key.default)))
        fields += [(name, tp, field(default=default)) for name, tp, default in self.common]
        made = dataclasses.make_dataclass(title, fields, frozen=True)
        made.__doc__ = (f"[{self.name}]: every key over the kinds {', '.join(self.registry)} (for documentation; a "
                        f"scenario's section accepts only the keys of the kind it names).")
        return made


def _field(default):
    if default is REQUIRED:
        return field()
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: copy.deepcopy(default))
    return field(default=default)
