"""The one exception type the core raises for bad input: its message names the problem."""


class InputError(ValueError):
    """Input the watchdog cannot judge (bad plan, obstacle, model or file)."""
