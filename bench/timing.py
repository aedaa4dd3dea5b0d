"""Speed of the cached re-check (issue targets): UR5, 100-waypoint plan over 5 s, 1 and 10 obstacles.

usage: .venv/bin/python bench/timing.py     (writes bench/results/timing.json)
Distributions over many repetitions, conservative and paper methods side by side.
"""

from __future__ import annotations

import time

import numpy as np
from common import write

from paci_watchdog.obstacles import make_obstacle
from paci_watchdog.plan import make_plan
from paci_watchdog.scenario import cached_robot
from paci_watchdog.watchdog import Watchdog, WatchdogSettings


def smooth_plan(robot, waypoints: int = 100, duration: float = 5.0, seed: int = 0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, waypoints)
    base = np.array([0.0, -1.2, 1.4, -1.0, -1.57, 0.0])
    amp = rng.uniform(0.3, 1.0, 6)
    phase = rng.uniform(0, np.pi, 6)
    q = base + amp * np.sin(2 * np.pi * t[:, None] / duration + phase)
    return make_plan(robot, robot.joint_names, t, q)


def person(offset_y: float, name: str = "person", speed: float = 1.2, duration: float = 5.0):
    """A 0.45 x 1.7 x 0.3 m person walking along x, predicted at 10 Hz with growing uncertainty."""
    t = np.arange(0.0, duration + 1e-9, 0.1)
    x = -2.5 + speed * t
    pos = np.column_stack([x, np.full_like(x, offset_y), np.full_like(x, 0.85)])
    return make_obstacle(name, 0.45, 1.7, 0.3, t, pos, growth_rate=0.05)


def distribution(fn, repeat: int) -> dict:
    fn()  # warm
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - start) * 1e3)
    a = np.array(samples)
    return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max()),
            "n": repeat}


def main() -> None:
    robot = cached_robot("ur5", None, ())
    plan = smooth_plan(robot)
    cases = {"near (collision)": [person(0.3)], "passing (clear)": [person(1.2)],
             "ten people": [person(0.3 + 0.25 * i, f"p{i}") for i in range(10)]}
    rows = []
    for method, settings in (("conservative", WatchdogSettings()),
                             ("paper r=15 8x8", WatchdogSettings(method="paper", resolution=15)),
                             ("paper r=50 8x8", WatchdogSettings(method="paper", resolution=50))):
        dog = Watchdog(robot, settings)
        build = distribution(lambda dog=dog: dog.set_plan(plan), 50)
        dog.set_plan(plan)
        row = {"method": method, "resolution": dog.resolution, "sweep_build": build}
        if hasattr(dog.sweep, "nbytes"):
            row["sweep_bytes"] = dog.sweep.nbytes
        else:
            row["sweep_bytes"] = int(dog.sweep.points.nbytes + dog.sweep.sorted_keys.nbytes * 3)
        for label, obstacles in cases.items():
            verdict = dog.check(obstacles)
            repeat = 300 if method == "conservative" else 60
            row[label] = {**distribution(lambda obs=obstacles, dog=dog: dog.check(obs), repeat),
                          "collision": verdict.collision}
        rows.append(row)
    print("UR5, 100-waypoint plan over 5 s (targets for conservative: re-check p50 <= 0.5 ms, p99 <= 1 ms; "
          "build <= 20 ms; ten obstacles <= 5 ms)")
    print(f"{'method':<16} {'res':>5} {'build p50':>9} {'near p50/p99':>14} {'clear p50/p99':>14} "
          f"{'ten p50/p99':>14} {'sweep KiB':>9}")
    for r in rows:
        near, clear, ten = (f"{r[key]['p50_ms']:.2f}/{r[key]['p99_ms']:.2f}" for key in cases)
        print(f"{r['method']:<16} {r['resolution']:>5} {r['sweep_build']['p50_ms']:>9.2f} {near:>14} {clear:>14} "
              f"{ten:>14} {r['sweep_bytes'] / 1024:>9.0f}")
    path = write("timing", {"plan": "UR5, 100 waypoints, 5 s", "rows": rows})
    print(f"written {path}")


if __name__ == "__main__":
    main()
