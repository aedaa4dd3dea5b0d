"""The one exception type the core raises for bad input: its message names the problem."""


class InputError(ValueError):
    """Input the watchdog cannot judge (bad plan, obstacle, model or file)."""


def cannot_write(path: object, exc: Exception) -> InputError:
    """An output the OS (or the writer) refused, named by its own path and the reason: not blamed on the
    input it was made from, and said in one line rather than as an internal error."""
    reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return InputError(f"cannot write {path}: {reason}")
