"""The node's executable (`ros2 run paci_watchdog paci_watchdog`): quiet on SIGINT/SIGTERM from its first instant.

Importing the node (rclpy, the messages, pinocchio, numpy) takes about a second, and rclpy installs its signal
handlers only in rclpy.init: a Ctrl-C or a launch shutdown in that second would print a KeyboardInterrupt
traceback or end the process by the signal. This module is light: it makes either signal a clean exit (code 0)
while the node imports, then hands the signals back for rclpy to take over.
"""

from __future__ import annotations

import os
import signal
from types import FrameType


def _exit_quietly(signum: int, frame: FrameType | None) -> None:
    os._exit(0)  # nothing started yet: nothing to shut down


def main() -> None:
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, _exit_quietly)
    from paci_watchdog.ros.node import main as node_main

    signal.signal(signal.SIGINT, signal.default_int_handler)  # rclpy.init chains to these: keep them plain
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        node_main()
    except KeyboardInterrupt:  # a Ctrl-C between these handlers and rclpy's: as quiet as any other
        raise SystemExit(0) from None
