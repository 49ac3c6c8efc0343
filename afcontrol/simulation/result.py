"""The result of a run: arrays with time on axis 0, plus metadata. Saved as .npz (no pickle) or CSV."""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from afcontrol.errors import ConfigError

#: Per-joint arrays of a result, each (K, n).
JOINT_FIELDS = ("q", "v", "a", "q_d", "v_d", "a_d", "tau", "tau_d", "f")
FORMAT_VERSION = 1


@dataclass(frozen=True)
class Result:
    """A tracking run.

    Attributes:
        t: Logged control times (K,), s.
        q, v, a: Joint coordinates (rad or m), velocities, accelerations (K, n).
        q_d, v_d, a_d: Reference (K, n).
        tau: Commanded torque τ held over each control period (K, n), N·m.
        tau_d: External disturbance τ_d(t) (K, n), N·m.
        f: True lumped uncertainty of eq. (6), f = q̈ − u − d (K, n), rad/s²,
            with u = M0⁻¹(sat(τ) − h0) and d = M0⁻¹ τ_d: what f̂ estimates.
        diagnostics: Controller diagnostics by name, each (K, ...).
        joint_names: n names.
        success: False when the run stopped early (diverged).
        message: Why it stopped, or "completed".
        metadata: JSON-able data (robot, plant, controller, trajectory,
            timing, seed, scenario, versions, wall time, events).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    q_d: np.ndarray
    v_d: np.ndarray
    a_d: np.ndarray
    tau: np.ndarray
    tau_d: np.ndarray
    f: np.ndarray
    diagnostics: dict = field(default_factory=dict)
    joint_names: tuple = ()
    success: bool = True
    message: str = "completed"
    metadata: dict = field(default_factory=dict)

    @property
    def e(self) -> np.ndarray:
        """Tracking error q − q_d (K, n) (already wrapped for continuous joints: see ``diagnostics['e']``)."""
        return self.q - self.q_d

    @property
    def n(self) -> int:
        return self.q.shape[1]

    def window(self, t0: float | None = None, t1: float | None = None) -> np.ndarray:
        """Boolean mask of the rows with t0 <= t <= t1 (defaults: whole run)."""
        lo = -np.inf if t0 is None else t0
        hi = np.inf if t1 is None else t1
        return (self.t >= lo - 1e-12) & (self.t <= hi + 1e-12)

    # -- persistence ----------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write a ``.npz`` file (arrays + JSON metadata; no pickle). Written atomically."""
        path = Path(path)
        if path.suffix != ".npz":
            raise ConfigError(f"result files end in .npz, got {str(path)!r}")
        arrays = {name: getattr(self, name) for name in ("t", *JOINT_FIELDS)}
        for k, v in self.diagnostics.items():
            arrays[f"diag__{k}"] = v
        header = {"format": FORMAT_VERSION, "joint_names": list(self.joint_names), "success": self.success,
                  "message": self.message, "metadata": self.metadata}
        arrays["header"] = np.array(json.dumps(header))
        tmp = path.with_name(path.name + ".part.npz")
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Result":
        """Read a file written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"result file not found: {str(path)!r}")
        try:
            with np.load(path, allow_pickle=False) as z:
                header = json.loads(str(z["header"]))
                fields = {name: z[name] for name in ("t", *JOINT_FIELDS)}
                diags = {k[len("diag__"):]: z[k] for k in z.files if k.startswith("diag__")}
        except (ValueError, KeyError, OSError, EOFError, TypeError, zipfile.BadZipFile) as exc:
            raise ConfigError(f"{str(path)!r} is not an afcontrol result file: {exc}") from None
        return cls(**fields, diagnostics=diags, joint_names=tuple(header["joint_names"]),
                   success=bool(header["success"]), message=header["message"], metadata=header["metadata"])

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the joint arrays as CSV: ``t, q[joint], ..., f[joint]`` (one row per logged step)."""
        path = Path(path)
        cols = ["t"] + [f"{fld}[{j}]" for fld in JOINT_FIELDS for j in self.joint_names]
        data = np.column_stack([self.t] + [getattr(self, fld) for fld in JOINT_FIELDS])
        tmp = path.with_name(path.name + ".part")
        np.savetxt(tmp, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
        os.replace(tmp, path)
        return path

    def __repr__(self) -> str:
        status = "ok" if self.success else f"FAILED: {self.message}"
        span = f"t = {self.t[0]:.3f}..{self.t[-1]:.3f} s" if self.t.size else "empty"
        return f"Result({self.metadata.get('controller', {}).get('name', '?')}, n={self.n}, K={self.t.size}, {span}, {status})"
