"""Compiled kernels whose disk cache follows every source file they are built from.

Numba's disk cache (``cache=True``) checks a cached function against its own
file only (modification time and size), not against the files of the
functions it calls: those are compiled *into* the cached machine code. So
after an edit of, say, ``controllers/laws.py``, the batch step cached from
``simulation/fused.py`` would go on running the old laws, silently (it
happened: a new law's code ran another law's arithmetic on its workspace).

:func:`njit` is ``numba.njit(cache=True, ...)`` whose cache is also keyed to
a digest of every afcontrol source file that defines compiled code
(:func:`compiled_sources`): an edit of any of them makes every kernel compile
again once, instead of some of them running stale code. An installed
afcontrol never changes, so this costs nothing there.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import numba

PACKAGE = Path(__file__).resolve().parent


@functools.lru_cache(maxsize=None)
def compiled_sources(root: str = str(PACKAGE)) -> tuple[Path, ...]:
    """The ``.py`` files under ``root`` that use numba (sorted)."""
    files = []
    for path in sorted(Path(root).rglob("*.py")):
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            continue
        if "numba" in text:
            files.append(path)
    return tuple(files)


def source_digest(paths) -> str:
    """SHA-256 of the files' names (relative to their common folder) and bytes, in the order given."""
    h = hashlib.sha256()
    for path in paths:
        path = Path(path)
        h.update(path.name.encode())
        h.update(b"\0")
        try:
            h.update(path.read_bytes())
        except OSError:
            h.update(b"<missing>")
        h.update(b"\0")
    return h.hexdigest()


@functools.lru_cache(maxsize=None)
def _package_digest() -> str:
    return source_digest(compiled_sources())


def key_cache(dispatcher, digest: str):
    """Key ``dispatcher``'s disk cache to ``digest`` besides its own file's stamp; returns the dispatcher.

    Uses numba's cache index (``_cache._cache_file._source_stamp``, numba 0.59–0.68,
    the range pyproject.toml allows); a dispatcher without a disk cache is left as is.
    """
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    stamp = getattr(cache_file, "_source_stamp", None)
    if stamp is not None:
        cache_file._source_stamp = (stamp, digest)
    return dispatcher


def njit(*args, **options):
    """``numba.njit(cache=True, **options)`` with the cache keyed to afcontrol's compiled sources.

    Used as ``@njit`` or ``@njit(inline="always", nogil=True, ...)``.
    """
    options.setdefault("cache", True)

    def wrap(func):
        dispatcher = numba.njit(**options)(func)
        return key_cache(dispatcher, _package_digest()) if options["cache"] else dispatcher

    if args and callable(args[0]) and len(args) == 1:
        return wrap(args[0])
    if args:
        raise TypeError("njit takes the function, or keyword options only")
    return wrap
