"""The layers below the ROS edge import without ROS: core, check and session with rclpy and every message
package blocked.

The import-linter contract (pyproject.toml) reads the import statements; this test runs them, in a fresh
interpreter where importing rclpy, a message package or rosbags raises ImportError, so an import hidden in a
function called at import time, or a dependency that drags ROS in, is caught too.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
BELOW_THE_EDGE = ("core", "check", "session")

# run in the child: a finder first on sys.meta_path refusing ROS, then every module imported in turn
_CHILD = r"""
import importlib, json, sys, traceback

BLOCKED_TOP = {"rclpy", "rosbags", "builtin_interfaces", "rcl_interfaces", "unique_identifier_msgs"}


class BlockROS:
    def find_spec(self, name, path=None, target=None):
        top = name.partition(".")[0]
        if top in BLOCKED_TOP or top.endswith("_msgs") or top.startswith("rosidl"):
            raise ImportError(f"blocked: {name}")
        return None


sys.meta_path.insert(0, BlockROS())
try:
    import rclpy  # noqa: F401
    blocker = "rclpy imported despite the block"
except ImportError:
    blocker = None
failures = {}
for module in json.loads(sys.argv[1]):
    try:
        importlib.import_module(module)
    except Exception:
        failures[module] = traceback.format_exc(limit=-3).strip().splitlines()[-1]
loaded = sorted(m for m in sys.modules if m.partition(".")[0] in BLOCKED_TOP or m.partition(".")[0].endswith("_msgs"))
print(json.dumps({"blocker": blocker, "failures": failures, "loaded": loaded}))
"""


def _modules() -> list[str]:
    """Every module of the three layers, found on disk (not by importing them)."""
    out = []
    for layer in BELOW_THE_EDGE:
        root = REPO / "paci_watchdog" / layer
        for path in sorted(root.rglob("*.py")):
            parts = path.relative_to(REPO).with_suffix("").parts
            out.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return out


def test_the_layers_below_the_edge_import_without_ros():
    modules = _modules()
    assert {"paci_watchdog.core.plan", "paci_watchdog.check.watchdog", "paci_watchdog.session.session"} <= set(modules)
    proc = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(modules)], cwd=REPO, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["blocker"] is None, report["blocker"]
    assert report["failures"] == {}, "\n".join(f"{m}: {e}" for m, e in report["failures"].items())
    assert report["loaded"] == [], report["loaded"]
