"""Exceptions of afcontrol.

One root, :class:`AfcontrolError`; every concrete error also inherits the
builtin it refines (``ValueError``, ``FileNotFoundError``, ...), so callers can
catch either way. Messages say what was expected and what arrived.
"""

from __future__ import annotations


class AfcontrolError(Exception):
    """Root of every error raised on purpose by afcontrol."""


class ModelError(AfcontrolError, ValueError):
    """A robot description is malformed or physically invalid."""


class ModelFileNotFoundError(AfcontrolError, FileNotFoundError):
    """A URDF file (or a file it references) does not exist."""


class MeshNotFoundError(ModelFileNotFoundError):
    """A mesh referenced by a URDF cannot be found.

    Attributes:
        mesh: The filename as written in the URDF.
        searched: The paths that were tried.
    """

    def __init__(self, message: str, mesh: str = "", searched: tuple[str, ...] = ()):
        super().__init__(message)
        self.mesh = mesh
        self.searched = searched


class MimicError(ModelError):
    """A mimic joint is malformed, named where only a leader may be, or used by a part that cannot model it.

    The message names the joint and its leader.
    """


class UnknownRobotError(AfcontrolError, KeyError):
    """An example-robot-data name that does not exist."""

    def __str__(self) -> str:  # KeyError quotes its message; we do not want that.
        return str(self.args[0]) if self.args else ""


class UnknownNameError(AfcontrolError, ValueError):
    """A joint, link or other named item that does not exist."""


class PhysicsError(AfcontrolError, ValueError):
    """A parameter or perturbation would make the plant non-physical."""


class DimensionError(AfcontrolError, ValueError):
    """An array does not have the expected shape."""


class GainError(AfcontrolError, ValueError):
    """Controller gains violate what the theory requires."""


class ConfigError(AfcontrolError, ValueError):
    """A scenario or sweep file is invalid (unknown key, wrong type, ...)."""


class TrajectoryError(AfcontrolError, ValueError):
    """A reference trajectory is invalid or leaves the joint limits."""


class SimulationError(AfcontrolError, RuntimeError):
    """A simulation could not be set up."""


class VisualizationError(AfcontrolError, RuntimeError):
    """The viewer could not be started or fed."""


class PluginError(ConfigError):
    """A user's controller plugin could not be loaded or registered (names the plugin and what is wrong)."""
