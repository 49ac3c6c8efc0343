"""numba's on-disk cache for afcontrol's kernels, keyed on every kernel file, not only the function's own.

numba stores each ``cache=True`` function with a stamp of its own source file
and reuses it while that file is unchanged. The code of the kernels it calls
from other files is compiled into it, so an edit there (a law in
``controllers/kernels.py``, the ABA in ``simulation/aba.py``) would leave the
callers (the batch step in ``simulation/fused.py``, the adaptive step) running
the old code from the cache, silently. This module, imported by every package
that defines kernels before any is decorated, puts :class:`KernelCacheLocator`
first in numba's list of cache locators: for a function of afcontrol it is
numba's own locator (same folder and files) with :func:`kernel_stamp`, a hash
of all of afcontrol's kernel files, added to the stamp. Editing any kernel file
recompiles every afcontrol kernel once; the cache is hit otherwise.

Not covered: a constant a kernel reads as a global is frozen into it too, so a
change in a non-kernel module that alters such a value (e.g. the offsets
``controllers/base.py``'s ``DiagLayout`` computes for a kernel file) needs a
fresh cache (an empty ``NUMBA_CACHE_DIR``, or removing the ``__pycache__/*.nbi``
index files).

Uses numba's cache-locator classes (``numba.core.caching``, tested in
``tests/test_numba_cache.py`` on the pinned numba range).
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from numba.core import caching

#: numba's cache implementation, whose class attribute ``_locator_classes`` lists the locators in the order tried
#: (``CacheImpl`` in numba 0.68, ``_CacheImpl`` in older releases).
CACHE_IMPL = getattr(caching, "CacheImpl", None) or caching._CacheImpl

#: The afcontrol package folder.
PACKAGE = Path(__file__).resolve().parent


def kernel_files() -> list[Path]:
    """afcontrol's source files that define numba kernels (they call numba's njit decorator), sorted."""
    return sorted(p for p in PACKAGE.rglob("*.py") if "njit(" in p.read_text(encoding="utf-8"))


@functools.cache
def kernel_stamp() -> str:
    """SHA-256 of every kernel file's path (relative to the package) and bytes, computed once per process."""
    h = hashlib.sha256()
    for path in kernel_files():
        h.update(path.relative_to(PACKAGE).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


class KernelCacheLocator(caching._CacheLocator):
    """numba's locator for an afcontrol function, its stamp extended with :func:`kernel_stamp`."""

    def __init__(self, base):
        self._base = base

    def ensure_cache_path(self):
        self._base.ensure_cache_path()

    def get_cache_path(self):
        return self._base.get_cache_path()

    def get_source_stamp(self):
        return self._base.get_source_stamp(), kernel_stamp()

    def get_disambiguator(self):
        return self._base.get_disambiguator()

    @classmethod
    def from_function(cls, py_func, py_file):
        """The locator numba would use, wrapped, for a function defined in afcontrol; None for any other."""
        try:
            inside = Path(py_file).resolve().is_relative_to(PACKAGE)
        except OSError:
            return None
        if not inside:
            return None
        for other in CACHE_IMPL._locator_classes:
            if other is not cls:
                base = other.from_function(py_func, py_file)
                if base is not None:
                    return cls(base)
        return None


def is_cached(dispatcher) -> bool:
    """Whether numba's on-disk cache holds a compiled version of ``dispatcher`` (a ``cache=True`` njit function)
    that this process would load: for this machine, this code and the current :func:`kernel_stamp`.

    True for anything that is not a caching dispatcher (``NUMBA_DISABLE_JIT``, a plain function): there is
    nothing to compile. The signature is not checked: any cached one counts.
    """
    cache = getattr(dispatcher, "_cache", None)
    if not isinstance(cache, caching.Cache):
        return True
    codegen = dispatcher.targetctx.codegen()
    try:
        index = cache._cache_file._load_index()
        return any(key == cache._index_key(key[0], codegen) for key in index)
    except Exception:  # noqa: BLE001 - an unreadable index means numba will compile
        return False


def install() -> None:
    """Put :class:`KernelCacheLocator` first in numba's locator list (once)."""
    classes = CACHE_IMPL._locator_classes
    if KernelCacheLocator not in classes:
        classes.insert(0, KernelCacheLocator)


install()
