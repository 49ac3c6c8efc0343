"""The controller registry: built-in controllers and the user's own (plugins).

Three ways in, all explicit (a scenario or sweep file never names code to import):

* ``register(cls)`` in Python (also usable as a class decorator);
* ``load_plugin(spec)``: a ``.py`` file path or an importable module name
  (the CLI's ``--plugin``); every :class:`Controller` subclass the module
  defines is registered;
* the ``afcontrol.controllers`` entry-point group of installed packages
  (``name = "package.module:ClassName"``), loaded on the first lookup of a
  name that is not registered, or when listing the names (:func:`names`).

A controller class must subclass :class:`Controller`, implement ``reset``,
``compute`` and ``params``, set a ``name`` that no other controller uses, and
take ``__init__(self, robot, dt, ...)`` with a default for every other
parameter, each by name (no ``*args``/``**kwargs``). Every refusal is one
line naming the plugin and what is wrong (:class:`~afcontrol.errors.PluginError`).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import re
import sys
import traceback
from pathlib import Path

from afcontrol.controllers.base import Controller
from afcontrol.errors import ConfigError, PluginError

#: Entry-point group of installed controller packages.
ENTRY_POINT_GROUP = "afcontrol.controllers"

#: Registry name -> controller class (built-ins first, then plugins).
REGISTRY: dict[str, type[Controller]] = {}
#: Names of the built-in controllers.
BUILTIN: set[str] = set()
#: Registry name -> where a plugin came from ("file x.py", "module m", "entry point e").
ORIGINS: dict[str, str] = {}
#: Loaded plugin specs -> the classes they registered.
_LOADED: dict[str, tuple] = {}
_entry_points_loaded = False

_MODULE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")


def register_builtin(*classes) -> None:
    """Register the package's own controllers (done once by :mod:`afcontrol.controllers`)."""
    for cls in classes:
        REGISTRY[cls.name] = cls
        BUILTIN.add(cls.name)


def check_class(cls, where: str = "register") -> None:
    """Raise :class:`PluginError` unless ``cls`` can be registered (see the module docstring)."""
    if not (inspect.isclass(cls) and issubclass(cls, Controller)):
        raise PluginError(f"{where}: expected a subclass of afcontrol.controllers.Controller, got {cls!r}")
    label = cls.__qualname__
    name = getattr(cls, "name", "")
    if not isinstance(name, str) or not name:
        raise PluginError(f"{where}: controller class {label} has no name (set the class attribute "
                          f'name = "my_controller")')
    if not re.match(r"^[A-Za-z_][A-Za-z0-9_.-]*$", name):
        raise PluginError(f"{where}: controller class {label}: name {name!r} must be letters, digits, '_', '-', '.'")
    missing = sorted(getattr(cls, "__abstractmethods__", ()))
    if missing:
        raise PluginError(f"{where}: controller class {label} does not implement {', '.join(missing)}")
    try:
        sig = inspect.signature(cls.__init__)
    except (TypeError, ValueError):
        raise PluginError(f"{where}: controller class {label}: cannot read the signature of __init__") from None
    params = list(sig.parameters.values())
    first = [p.name for p in params[:3]]
    ok = first == ["self", "robot", "dt"] and all(p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
                                                  for p in params)
    ok = ok and all(p.default is not p.empty for p in params[3:])
    if not ok:
        raise PluginError(f"{where}: controller class {label}: __init__ must be (self, robot, dt, ...) with a default "
                          f"for every other parameter and no *args/**kwargs, got {sig}")
    if name in BUILTIN and REGISTRY.get(name) is not cls:
        raise PluginError(f"{where}: controller name {name!r} of {label} clashes with the built-in "
                          f"{REGISTRY[name].__name__}; choose another name")
    other = REGISTRY.get(name)
    if other is not None and other is not cls and _key(other) != _key(cls):
        raise PluginError(f"{where}: controller name {name!r} of {label} is already registered by "
                          f"{ORIGINS.get(name, other.__module__)}; choose another name")


def _key(cls) -> tuple:
    return (cls.__module__, cls.__qualname__)


def register(cls, *, origin: str | None = None):
    """Register a controller class under ``cls.name`` (checked); returns ``cls`` (a class decorator too).

    Registering the same class (or the same module's class again) twice is harmless.

    Raises:
        PluginError: Not a Controller subclass, no ``name``, abstract methods left,
            a bad ``__init__`` signature, or a name already taken.
    """
    where = origin or "register"
    check_class(cls, where)
    REGISTRY[cls.name] = cls
    if cls.name not in BUILTIN:
        ORIGINS[cls.name] = origin or f"module {cls.__module__}"
    return cls


def names() -> list[str]:
    """Every registered name, sorted (installed entry points included)."""
    load_entry_points()
    return sorted(REGISTRY)


def controller_class(name: str) -> type[Controller]:
    """The class registered as ``name`` (entry points are loaded if it is not yet known).

    Raises:
        ConfigError: Unknown name, with the allowed ones.
    """
    cls = REGISTRY.get(name)
    if cls is None:  # look again: a package may have been installed since the last look
        load_entry_points(force=True)
        cls = REGISTRY.get(name)
    if cls is None:
        raise ConfigError(f"unknown controller {name!r}; choose from {', '.join(sorted(REGISTRY))}")
    return cls


def is_file_spec(spec: str) -> bool:
    """Whether a plugin spec names a file (ends with .py or contains a path separator) rather than a module."""
    return spec.endswith(".py") or "/" in spec or "\\" in spec


def canonical_spec(spec: str) -> str:
    """An absolute file path for a file spec (so that worker processes find the same file), else the module name."""
    return str(Path(spec).expanduser().resolve()) if is_file_spec(spec) else spec


def load_plugin(spec: str) -> tuple:
    """Import a plugin (a .py file or a module name) and register its controller classes; returns them.

    Every non-abstract :class:`Controller` subclass defined in the module (not
    imported into it) is registered; classes the module registered itself count
    too. Loading the same spec again returns the same classes.

    Raises:
        PluginError: The file or module is missing, fails to import, defines no
            controller, or a class is refused by :func:`register`.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise PluginError(f"plugin: expected a .py file or a module name, got {spec!r}")
    key = canonical_spec(spec)
    if key in _LOADED:
        return _LOADED[key]
    if is_file_spec(spec):
        path = Path(key)
        where = f"plugin file {spec!r}"
        if path.suffix != ".py":
            raise PluginError(f"{where}: expected a .py file")
        if not path.is_file():
            raise PluginError(f"{where}: file not found")
        mod_name = f"afcontrol_plugin_{re.sub(r'[^A-Za-z0-9_]', '_', path.stem)}_" \
                   f"{hashlib.sha256(key.encode()).hexdigest()[:8]}"
        module = _import_file(path, mod_name, where)
        origin = f"plugin file {spec!r}"
    else:
        where = f"plugin module {spec!r}"
        if not _MODULE_NAME.match(spec):
            raise PluginError(f"{where}: not a module name (use a path ending in .py for a file)")
        module = _import_module(spec, where)
        origin = f"plugin module {spec!r}"
    classes = [c for c in vars(module).values()
               if inspect.isclass(c) and issubclass(c, Controller) and c.__module__ == module.__name__
               and not inspect.isabstract(c)]
    if not classes:
        raise PluginError(f"{where}: defines no subclass of afcontrol.controllers.Controller")
    for cls in classes:
        register(cls, origin=origin)
    _LOADED[key] = tuple(classes)
    return _LOADED[key]


def load_plugins(specs) -> list:
    """:func:`load_plugin` for each spec, in order; returns every class registered."""
    out = []
    for spec in specs or ():
        out.extend(load_plugin(spec))
    return out


def _failure(exc: BaseException, where: str, path: str | None) -> PluginError:
    line = ""
    if path is not None:
        frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.filename == path]
        if isinstance(exc, SyntaxError) and exc.lineno:
            line = f" (line {exc.lineno})"
        elif frames:
            line = f" (line {frames[-1].lineno})"
    msg = " ".join(str(exc).split())
    return PluginError(f"{where}: import failed: {type(exc).__name__}: {msg}{line}")


def _import_file(path: Path, mod_name: str, where: str):
    spec = importlib.util.spec_from_file_location(mod_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module
    try:
        spec.loader.exec_module(module)
    except PluginError as exc:
        sys.modules.pop(mod_name, None)
        raise PluginError(f"{where}: {exc}") from None
    except Exception as exc:
        sys.modules.pop(mod_name, None)
        raise _failure(exc, where, str(path)) from None
    return module


def _import_module(name: str, where: str):
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name and name.startswith(exc.name):
            raise PluginError(f"{where}: no module named {exc.name!r} (is it installed, or on PYTHONPATH?)") from None
        raise _failure(exc, where, None) from None
    except PluginError as exc:
        raise PluginError(f"{where}: {exc}") from None
    except Exception as exc:
        mod = sys.modules.get(name)
        raise _failure(exc, where, getattr(mod, "__file__", None)) from None


def load_entry_points(force: bool = False) -> list:
    """Register the controllers of installed packages (entry-point group ``afcontrol.controllers``), once.

    Each entry point must load a :class:`Controller` subclass. Returns the classes registered by this call.

    Raises:
        PluginError: An entry point fails to load or its class is refused.
    """
    global _entry_points_loaded
    if _entry_points_loaded and not force:
        return []
    _entry_points_loaded = True
    from importlib.metadata import entry_points

    out = []
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        dist = getattr(getattr(ep, "dist", None), "name", None)
        where = f"entry point {ep.name!r} ({ep.value}{', package ' + dist if dist else ''})"
        if where in ORIGINS.values():  # registered by an earlier look
            continue
        try:
            cls = ep.load()
        except Exception as exc:
            _entry_points_loaded = False
            raise _failure(exc, where, None) from None
        try:
            out.append(register(cls, origin=where))
        except PluginError:
            _entry_points_loaded = False
            raise
    return out
