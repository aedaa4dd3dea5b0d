"""The node's executable (`ros2 run paci_watchdog paci_watchdog`): quiet on SIGINT/SIGTERM from its first instant.

Importing the node (rclpy, the messages, pinocchio, numpy) takes about a second, and rclpy installs its signal
handlers only in rclpy.init: a Ctrl-C or a launch shutdown in that second would print a KeyboardInterrupt
traceback or end the process by the signal. This module is light: it makes either signal a clean exit (code 0)
while the node imports; `node.run` takes the signals over from there (it records one that comes while the node
is built, and lets rclpy's handlers end the spin).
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

    node_main()
