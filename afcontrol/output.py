"""Output folders: safe names, and files written together or not at all.

Every command that writes a folder of files (``afcontrol run``, ``compare``,
``paper``) goes through :class:`OutputDir`: files are written into a hidden
temporary folder beside the output folder, ``.<name>.<pid>.<random>``, and moved
into place together at the end. A temporary folder left by a process that no
longer runs (killed with ``kill -9`` during the write) is removed by the next
:class:`OutputDir` into the same folder.

A scenario's or sweep's ``name`` picks the default folder ``results/<name>``;
:func:`check_name` makes sure it is one plain folder name.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

from afcontrol.errors import ConfigError

#: Longest allowed ``name`` (characters).
NAME_MAX = 100
#: A folder name: letters, digits, '_', '-', '.', '+' and inner spaces; it starts with a letter, digit or '_'.
_NAME = re.compile(r"[A-Za-z0-9_](?:[A-Za-z0-9_.+ -]*[A-Za-z0-9_.+-])?")
NAME_RULE = (f"one folder name of 1 to {NAME_MAX} characters: letters, digits, '_', '-', '.', '+' and inner "
             f"spaces, starting with a letter, a digit or '_'")


def check_name(name, origin: str, key: str = "name") -> str:
    """Return ``name`` if it is a safe single path component, else raise :class:`ConfigError`.

    Refused: an empty name, separators (``/``, ``\\``), ``..``, a leading dot (hidden
    folders, and this module's temporary folders), NUL and other control characters,
    anything beyond :data:`NAME_MAX` characters.
    """
    if not isinstance(name, str):
        raise ConfigError(f"{origin}: {key} must be a string, got {type(name).__name__}")
    if len(name) > NAME_MAX or not _NAME.fullmatch(name):
        shown = repr(name) if len(name) <= 60 else repr(name[:60]) + f"... ({len(name)} characters)"
        raise ConfigError(f"{origin}: {key} must be {NAME_RULE}, got {shown} (it names the output folder "
                          f"results/<name>)")
    return name


def default_out(name: str, given=None) -> Path:
    """``given`` if set, else ``results/<name>`` (``name`` already checked by :func:`check_name`)."""
    return Path(given) if given else Path("results") / name


def check_out_dir(path: Path) -> None:
    """An output folder must be a folder (or not exist yet)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"output folder {str(path)!r} exists and is not a folder")


def check_file_target(path, option: str) -> Path:
    """A file to write: its folder must exist and it must not be a folder itself."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{option}: {str(p)!r} is a folder, expected a file name")
    if not p.parent.is_dir():
        raise ConfigError(f"{option}: folder {str(p.parent)!r} does not exist")
    return p


class OutputDir:
    """Write files into a temporary folder, then move them into ``final`` together (nothing half-written).

    The temporary folder is ``.<final name>.<pid>.<random>`` beside ``final``;
    making an ``OutputDir`` removes the ones whose process no longer runs.
    """

    #: Files a run may write; a stale one from an earlier run into the same folder is removed on commit.
    ARTIFACTS = ("result.npz", "result.csv", "metrics.json", "metrics.md", "plots/tracking.png", "plots/error.png",
                 "plots/torques.png", "plots/estimate.png", "compare_error.png", "compare_tracking.png",
                 "compare_torque.png", "report.html")

    def __init__(self, final: Path):
        self.final = Path(final)
        check_out_dir(self.final)
        self.final.parent.mkdir(parents=True, exist_ok=True)
        self.removed = remove_leftovers(self.final)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.final.name}.{os.getpid()}.", dir=self.final.parent))

    def path(self, name: str) -> Path:
        p = self.tmp / name
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def commit(self) -> list[Path]:
        self.final.mkdir(parents=True, exist_ok=True)
        for name in self.ARTIFACTS:
            old = self.final / name
            if old.is_file() and not (self.tmp / name).exists():
                old.unlink()
        moved = []
        for src in sorted(self.tmp.rglob("*")):
            if src.is_file():
                dst = self.final / src.relative_to(self.tmp)
                dst.parent.mkdir(parents=True, exist_ok=True)
                os.replace(src, dst)
                moved.append(dst)
        shutil.rmtree(self.tmp, ignore_errors=True)
        return moved

    def abort(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.commit()
        else:
            self.abort()
        return False


def remove_leftovers(final: Path) -> list[Path]:
    """Remove the temporary folders of :class:`OutputDir` s into ``final`` whose process has ended.

    Only folders named ``.<final name>.<pid>.<random>`` are touched, and only when
    no process ``pid`` runs (a live writer keeps its folder). Returns what was removed.
    """
    final = Path(final)
    pattern = re.compile(re.escape(f".{final.name}.") + r"(\d+)\.[A-Za-z0-9_]+")
    removed = []
    try:
        entries = list(final.parent.iterdir())
    except OSError:
        return removed
    for entry in entries:
        m = pattern.fullmatch(entry.name)
        if m and entry.is_dir() and not entry.is_symlink() and not _process_runs(int(m.group(1))):
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed


def _process_runs(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True  # exists but is not ours, or cannot tell: leave its folder alone
    return True


def write_bytes_atomic(path: Path, data: bytes) -> tuple[Path, int]:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename it into place.

    Nothing half-written is left: on any error the temporary file is removed. Returns (path, bytes written).
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    return path, len(data)
