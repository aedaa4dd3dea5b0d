"""The README's main command, headless: the demo plays its situations over DDS and draws them."""

from __future__ import annotations

import os
import subprocess
import sys

from .ros_harness import DOMAIN_ID


def test_demo_runs_every_situation_as_expected_and_writes_pictures(tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID + 2), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-m", "paci_watchdog.cli", "demo", "--out", str(tmp_path)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "3 situation(s) as expected, 0 not" in proc.stdout
    for name in ("A_collision", "B_different_times", "C_collision_after_curve"):
        picture = tmp_path / f"{name}.png"
        assert picture.exists() and picture.stat().st_size > 10_000
    assert "WARN" in proc.stdout and "at-risk segments" in proc.stdout
