"""numba for the compiled kernels: which functions it compiles, and how they are compiled and cached.

Why a module of its own: the check kernel (`kernel_geometry`, `kernel_check`) and the MarkerArray re-read
kernel (`ros.reread_kernel`) are marked here when they are imported, and compiled together later
(`compile_pending`, from `kernels._compile` or its warm-up thread), so that importing them never imports
numba (0.3 s) and a cold compilation never delays a verdict.

Cache: numba `cache=True` per module (the package's __pycache__, else the user's cache directory, else a
private temporary one when neither is writable). numba stamps a cached function with its own file only: a
kernel calling another module's functions would keep the old callee compiled in after that file changed.
The locators of `jit_cache` stamp it with the files of every module its compiled code comes from.
"""

from __future__ import annotations

import inspect
import os
import stat
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import Any, cast

# PACI_WATCHDOG_NUMBA=0 keeps the numpy path (to compare, or to rule the kernel out when debugging)
ENABLED = os.environ.get("PACI_WATCHDOG_NUMBA", "1").strip().lower() not in ("0", "false", "no", "off")


@dataclass(frozen=True)
class _Marked:
    """A function numba compiles: inlined into its callers or not; an entry has the one signature it is
    compiled for (a function of the numba module), then closed to any other."""

    fn: Callable
    inline: bool
    signature: Callable[[ModuleType], Any] | None


_MARKED: list[_Marked] = []  # in import order: callees first
_DISPATCHERS: dict[Callable, Any] = {}  # Python function -> its numba dispatcher (its names bound to it)
_COMPILED: set[Callable] = set()  # of those, the ones whose compilation (and their entries') completed


def jit(fn: Callable) -> Callable:
    """Mark fn for numba; it is compiled by `compile_pending` (numba is imported there, off the import path)."""
    _MARKED.append(_Marked(fn, False, None))
    return fn


def jit_inlined(fn: Callable) -> Callable:
    """`jit`, and numba inlines fn into its callers: for the per-pair helpers that take the sweep's arrays.
    Called, each array is passed as its seven fields, some fifty arguments per call."""
    _MARKED.append(_Marked(fn, True, None))
    return fn


def entry(signature: Callable[[ModuleType], Any]) -> Callable[[Callable], Callable]:
    """`jit` for a kernel called from Python: compiled for signature(numba) only, so that a call needing
    another signature fails loudly instead of silently compiling for seconds mid-run."""

    def mark(fn: Callable) -> Callable:
        _MARKED.append(_Marked(fn, False, signature))
        return fn

    return mark


def pending() -> bool:
    """Are functions marked that `compile_pending` has not compiled yet (a module imported after it ran)?"""
    return any(m.fn not in _COMPILED for m in _MARKED)


def compile_pending(numba: ModuleType) -> None:
    """njit every marked function not compiled yet, bind the names their modules hold them by to the
    dispatchers (a caller finds its callees' dispatchers there when it compiles, whichever module they come
    from), then compile each entry for its signature (from the cache when it is there)."""
    new = [m for m in _MARKED if m.fn not in _COMPILED]
    if not new:
        return
    _stamp_sources(new)
    made = {m.fn: _njit(numba, m.fn, m.inline) for m in new}
    _DISPATCHERS.update(made)
    by_id = {id(fn): dispatcher for fn, dispatcher in _DISPATCHERS.items()}
    for module in {sys.modules[m.fn.__module__] for m in new}:
        names = vars(module)
        for name, value in list(names.items()):
            if id(value) in by_id:
                names[name] = by_id[id(value)]
    for m in new:
        if m.signature is not None:
            dispatcher = cast(Any, made[m.fn])
            dispatcher.compile(m.signature(numba))
            dispatcher.disable_compile()
    _COMPILED.update(m.fn for m in new)


def compiled(fn: Callable) -> Any:
    """The dispatcher of a marked function (fn, or the dispatcher its name is bound to by now) once it and its
    entries compiled, else None."""
    fn = getattr(fn, "py_func", fn)
    return _DISPATCHERS[fn] if fn in _COMPILED else None


def _stamp_sources(new: list[_Marked]) -> None:
    """For `jit_cache`: per module of the new functions, the files its compiled code comes from: its own, and
    those of the modules whose marked functions (or their dispatchers) it holds, transitively."""
    from paci_watchdog.check import jit_cache

    file_of = {id(m.fn): inspect.getfile(m.fn) for m in _MARKED}
    file_of.update({id(_DISPATCHERS[m.fn]): file_of[id(m.fn)] for m in _MARKED if m.fn in _DISPATCHERS})
    uses: dict[str, set[str]] = {}
    for m in _MARKED:
        held = vars(sys.modules[m.fn.__module__]).values()
        uses.setdefault(file_of[id(m.fn)], set()).update(file_of[id(v)] for v in held if id(v) in file_of)
    for path in {file_of[id(m.fn)] for m in new}:
        files, todo = {path}, [path]
        while todo:
            for other in uses[todo.pop()] - files:
                files.add(other)
                todo.append(other)
        jit_cache.SOURCES[path] = tuple(sorted(files))


def _private_cache_dir() -> str:
    """A cache directory only this user can write: a loaded cache is code, so never one someone else
    could have prepared. The same path across runs (so the cache is reused) when it is ours and
    private, else a fresh one."""
    path = os.path.join(tempfile.gettempdir(), f"paci_watchdog-numba-{os.getuid()}")
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        info = os.lstat(path)
        if stat.S_ISDIR(info.st_mode) and info.st_uid == os.getuid() and not info.st_mode & 0o022:
            return path
    except OSError:
        pass
    return tempfile.mkdtemp(prefix="paci_watchdog-numba-")


def _njit(numba: ModuleType, fn: Callable, inline: bool = False) -> Callable:
    """numba.njit with an on-disk cache; IEEE semantics (no fastmath: bounds must stay bounds).

    When neither the package's __pycache__ nor the user's cache directory is writable (a read-only
    install run by a user without a home), numba refuses `cache=True`: use a private temporary
    directory instead, and compile without a cache as a last resort.
    """
    from paci_watchdog.check import jit_cache

    options = {"nogil": True, "error_model": "numpy", "inline": "always" if inline else "never"}
    with jit_cache.stamped(numba):
        try:
            return numba.njit(cache=True, **options)(fn)
        except RuntimeError:  # "cannot cache function ...: no locator available"
            pass
        try:
            numba.config.CACHE_DIR = _private_cache_dir()
            return numba.njit(cache=True, **options)(fn)
        except (OSError, RuntimeError):
            return numba.njit(cache=False, **options)(fn)
