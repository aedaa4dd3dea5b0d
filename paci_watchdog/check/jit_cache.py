"""numba cache locators that stamp a cached kernel with every file its compiled code comes from.

Why: numba checks a cached function against its own source file only. The compiled check
(`kernel_check`) calls the helpers of `kernel_geometry`: edited alone, the helpers' file would leave the
cached check with the old helpers compiled in. These locators are numba's own (the same directories, in
the same order), with a stamp over all those files (`SOURCES`, filled by `jit`). Imported only where numba
is, and used only while `jit` decorates its functions (`stamped`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

from numba.core import caching

SOURCES: dict[str, tuple[str, ...]] = {}  # a kernel module's file -> the files its compiled code comes from


def _stamp(py_file: str) -> bytes:
    """The hash of the files py_file's compiled code comes from (their contents, as numba hashes one file)."""
    digest = hashlib.sha256()
    for path in SOURCES.get(py_file, (py_file,)):
        with open(path, "rb") as source:
            digest.update(hashlib.sha256(source.read()).digest())
    return digest.digest()


class UserProvided(caching.UserProvidedCacheLocator):
    """NUMBA_CACHE_DIR (or the private temporary directory `jit` falls back to)."""

    def get_source_stamp(self) -> bytes:
        return _stamp(self._py_file)


class InTree(caching.InTreeCacheLocator):
    """The package's __pycache__."""

    def get_source_stamp(self) -> bytes:
        return _stamp(self._py_file)


class UserWide(caching.UserWideCacheLocator):
    """The user's cache directory."""

    def get_source_stamp(self) -> bytes:
        return _stamp(self._py_file)


# numba's order; a zipped or interactive source has no file of its own to stamp: numba's locators for those
_LOCATORS = ",".join([*(f"{__name__}.{c.__name__}" for c in (UserProvided, InTree, UserWide)),
                      "numba.core.caching.IPythonCacheLocator", "numba.core.caching.ZipCacheLocator"])


@contextmanager
def stamped(numba: ModuleType) -> Iterator[None]:
    """numba's locators replaced by these while functions are decorated (numba picks one per function then)."""
    previous = numba.config.CACHE_LOCATOR_CLASSES
    numba.config.CACHE_LOCATOR_CLASSES = _LOCATORS
    try:
        yield
    finally:
        numba.config.CACHE_LOCATOR_CLASSES = previous
