"""`python -m paci_watchdog ...`: the `paci-watchdog` command line, where its script is not on PATH."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
