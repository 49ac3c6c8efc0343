"""The result of a run: arrays with time on axis 0, plus metadata. Saved as .npz (no pickle) or CSV."""

from __future__ import annotations

import json
import math
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from afcontrol.errors import ConfigError

#: Per-joint arrays of a result, each (K, n).
JOINT_FIELDS = ("q", "v", "a", "q_d", "v_d", "a_d", "tau", "tau_d", "f")
FORMAT_VERSION = 1
#: Bytes the log of one run (or batch) may take; the simulators refuse a larger run before it starts, and
#: :meth:`Result.load` refuses a file whose arrays would inflate to more.
LOG_BUDGET = 2 * 2**30
#: Largest JSON header :meth:`Result.load` inflates (bytes of its ``header.npy``, 4 per character).
HEADER_BUDGET = 64 * 2**20
#: The arrays that must be finite in every row: what a replay draws.
FINITE_FIELDS = ("t", "q", "q_d")
#: Per-joint arrays (K, n) a run with a measurement model (:mod:`afcontrol.simulation.sensing`) adds; None otherwise.
SENSING_FIELDS = ("q_measured", "v_measured", "tau_applied")


@dataclass(frozen=True)
class Result:
    """A tracking run.

    Attributes:
        t: Logged control times (K,), s.
        q, v, a: Joint coordinates (rad or m), velocities, accelerations (K, n).
        q_d, v_d, a_d: Reference (K, n).
        tau: Commanded torque τ held over each control period (K, n), N·m
            (with sensing: the controller's output at t_k, before quantization and delay).
        tau_d: External disturbance τ_d(t) (K, n), N·m.
        f: True lumped uncertainty of eq. (6), f = q̈ − u − d (K, n), rad/s²,
            with u = M0⁻¹(sat(τ) − h0) and d = M0⁻¹ τ_d: what f̂ estimates.
        diagnostics: Controller diagnostics by name, each (K, ...).
        joint_names: n names.
        success: False when the run stopped early (diverged).
        message: Why it stopped, or "completed".
        metadata: JSON-able data (robot, plant, controller, trajectory,
            timing, seed, scenario, versions, wall time, events, sensing).
        q_measured, v_measured: What the controller saw at t_k (K, n): the
            encoder reading and the velocity estimate; None for a run
            without a measurement model (then it saw q and v).
        tau_applied: The actuator's torque at t_k, τ_a(t_k) (K, n), N·m,
            before the plant's torque limit (after quantization, delay and
            lag); None without a measurement model (then it is ``tau``).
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
    q_measured: np.ndarray | None = None
    v_measured: np.ndarray | None = None
    tau_applied: np.ndarray | None = None

    @property
    def applied_torque(self) -> np.ndarray:
        """The torque the actuators produced before the plant's limit (K, n): ``tau_applied``, else ``tau``."""
        return self.tau if self.tau_applied is None else self.tau_applied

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
        """Write a ``.npz`` file (arrays + JSON metadata; no pickle). Written atomically.

        Not compressed (``np.savez``): a run's float arrays deflate by about 20 %
        only (2.5 instead of 3.1 MB for 10 s at 1 kHz on 2 joints) at ten times the
        write time.
        """
        path = Path(path)
        if path.suffix != ".npz":
            raise ConfigError(f"result files end in .npz, got {str(path)!r}")
        arrays = {name: getattr(self, name) for name in ("t", *JOINT_FIELDS)}
        arrays.update({name: getattr(self, name) for name in SENSING_FIELDS if getattr(self, name) is not None})
        for k, v in self.diagnostics.items():
            arrays[f"diag__{k}"] = v
        header = {"format": FORMAT_VERSION, "joint_names": list(self.joint_names), "success": self.success,
                  "message": self.message, "metadata": self.metadata}
        arrays["header"] = np.array(json.dumps(header))
        tmp = path.with_name(path.name + ".part.npz")
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Result":
        """Read a file written by :meth:`save`, checking what an untrusted file could get wrong.

        Nothing is inflated beyond :data:`HEADER_BUDGET` (the JSON header) and
        :data:`LOG_BUDGET` (the arrays, by their declared sizes). The header
        must be a table with ``format``, ``joint_names`` (n strings),
        ``success``, ``message`` and ``metadata`` (a table); every array must be
        real numbers; ``t`` (K,) increasing, each joint field (K, n), each
        diagnostic K rows; ``t``, ``q`` and ``q_d`` finite.

        Raises:
            ConfigError: One line naming the file and what is wrong.
        """
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"result file not found: {str(path)!r}")
        bad = f"{str(path)!r} is not an afcontrol result file"
        try:
            with np.load(path, allow_pickle=False) as z:
                _check_sizes(z.zip, bad)
                header = json.loads(str(z["header"]))
                fields = {name: z[name] for name in ("t", *JOINT_FIELDS)}
                fields.update({name: z[name] for name in SENSING_FIELDS if name in z.files})
                diags = {k[len("diag__"):]: z[k] for k in z.files if k.startswith("diag__")}
        except ConfigError:
            raise
        except (ValueError, KeyError, OSError, EOFError, TypeError, zipfile.BadZipFile) as exc:
            raise ConfigError(f"{bad}: {_one_line(exc)}") from None
        except RecursionError:
            raise ConfigError(f"{bad}: its header nests too deeply") from None
        names = _check_header(header, bad)
        _check_arrays(fields, diags, len(names), bad)
        fields = {name: a.astype(np.float64, copy=False) for name, a in fields.items()}
        return cls(**fields, diagnostics=diags, joint_names=names, success=header["success"],
                   message=header["message"], metadata=header["metadata"])

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the joint arrays as CSV: ``t, q[joint], ..., f[joint]`` (then the sensing fields, if any; one row
        per logged step)."""
        path = Path(path)
        names = JOINT_FIELDS + tuple(f for f in SENSING_FIELDS if getattr(self, f) is not None)
        cols = ["t"] + [f"{fld}[{j}]" for fld in names for j in self.joint_names]
        data = np.column_stack([self.t] + [getattr(self, fld) for fld in names])
        tmp = path.with_name(path.name + ".part")
        np.savetxt(tmp, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
        os.replace(tmp, path)
        return path

    def __repr__(self) -> str:
        status = "ok" if self.success else f"FAILED: {self.message}"
        span = f"t = {self.t[0]:.3f}..{self.t[-1]:.3f} s" if self.t.size else "empty"
        return f"Result({self.metadata.get('controller', {}).get('name', '?')}, n={self.n}, K={self.t.size}, {span}, {status})"


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= 200 else text[:200] + "..."


def _check_sizes(archive: zipfile.ZipFile, bad: str) -> None:
    """Refuse an archive whose members declare more bytes than the budgets (zipfile reads no more than declared)."""
    infos = archive.infolist()
    header = [i for i in infos if i.filename == "header.npy"]
    if header and header[0].file_size > HEADER_BUDGET:
        raise ConfigError(f"{bad}: its header inflates to {_bytes(header[0].file_size)}, more than the "
                          f"{_bytes(HEADER_BUDGET)} allowed")
    for info in infos:  # np.load allocates the shape an array's .npy header declares before reading its data
        declared = _declared_bytes(archive, info, bad)
        if declared > info.file_size:
            raise ConfigError(f"{bad}: {info.filename!r} declares {_bytes(declared)} of data but holds "
                              f"{_bytes(info.file_size)}")
    total = sum(i.file_size for i in infos if i.filename != "header.npy")
    if total > LOG_BUDGET + 256 * len(infos):  # the log's numbers plus each array's .npy header
        raise ConfigError(f"{bad}: its arrays inflate to {_bytes(total)}, more than the {_bytes(LOG_BUDGET)} a "
                          f"run may log")


def _declared_bytes(archive: zipfile.ZipFile, info: zipfile.ZipInfo, bad: str) -> int:
    """Bytes of data the .npy member ``info`` declares (shape × item size), read from its header only."""
    fmt = np.lib.format
    with archive.open(info) as f:
        version = fmt.read_magic(f)
        if version == (1, 0):
            shape, _, dtype = fmt.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, _, dtype = fmt.read_array_header_2_0(f)
        else:
            raise ConfigError(f"{bad}: {info.filename!r} is a .npy format {version[0]}.{version[1]} array")
    return math.prod(shape) * dtype.itemsize


def _check_header(header, bad: str) -> tuple:
    """The header's keys and types; returns the joint names."""
    if not isinstance(header, dict):
        raise ConfigError(f"{bad}: its header must be a JSON object, got {type(header).__name__}")
    expected = {"format": int, "joint_names": list, "success": bool, "message": str, "metadata": dict}
    for key, tp in expected.items():
        if key not in header:
            raise ConfigError(f"{bad}: its header has no {key!r}")
        if not isinstance(header[key], tp) or (tp is int and isinstance(header[key], bool)):
            raise ConfigError(f"{bad}: header {key!r} must be {_KIND[tp]}, got {type(header[key]).__name__}")
    if header["format"] != FORMAT_VERSION:
        raise ConfigError(f"{bad}: format {header['format']} (this afcontrol reads format {FORMAT_VERSION})")
    names = header["joint_names"]
    if not names or not all(isinstance(n, str) for n in names):
        raise ConfigError(f"{bad}: header 'joint_names' must be a non-empty list of strings")
    return tuple(names)


_KIND = {int: "an integer", list: "a list", bool: "true or false", str: "a string", dict: "a JSON object"}


def _check_arrays(fields: dict, diags: dict, n: int, bad: str) -> None:
    for name, a in {**fields, **{f"diag__{k}": v for k, v in diags.items()}}.items():
        if a.dtype.kind not in "fiu":
            raise ConfigError(f"{bad}: {name!r} must hold real numbers, got dtype {a.dtype}")
    t = fields["t"]
    if t.ndim != 1:
        raise ConfigError(f"{bad}: 't' must have shape (K,), got {t.shape}")
    K = t.shape[0]
    for name in (*JOINT_FIELDS, *(f for f in SENSING_FIELDS if f in fields)):
        if fields[name].shape != (K, n):
            raise ConfigError(f"{bad}: {name!r} must have shape ({K}, {n}) for {K} times and the header's {n} "
                              f"joint name{'s' if n != 1 else ''}, got {fields[name].shape}")
    for key, a in diags.items():
        if a.ndim == 0 or a.shape[0] != K:
            raise ConfigError(f"{bad}: diagnostic {key!r} must have {K} rows, got shape {a.shape}")
    for name in FINITE_FIELDS:
        finite = np.isfinite(fields[name])
        if not finite.all():
            k = int(np.argmax(~finite.reshape(K, -1).all(axis=1)))
            raise ConfigError(f"{bad}: {name!r} is not finite in row {k}")
    if K > 1 and not np.all(np.diff(t) > 0):
        k = int(np.argmax(~(np.diff(t) > 0)))
        raise ConfigError(f"{bad}: 't' must increase, but t[{k + 1}] = {float(t[k + 1])!r} follows "
                          f"t[{k}] = {float(t[k])!r}")


def _bytes(b: float) -> str:
    """A size for messages, e.g. ``"1000 B"``, ``"1.46 TiB"``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if b < 1024 or unit == "PiB":
            return f"{int(b)} B" if unit == "B" else f"{b:.3g} {unit}"
        b /= 1024
