"""`python -m paci_watchdog ...`: the `paci-watchdog` command line, where its script is not on PATH."""

import sys

from paci_watchdog.tools.cli import main

if __name__ == "__main__":
    sys.exit(main())
