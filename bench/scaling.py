"""Speed and scaling, as distributions, with the alternatives measured in the same run.

usage: .venv/bin/python -m bench.scaling   (writes bench/results/scaling.json)
- plan ingest (sweep build) and re-check vs plan length (10 -> 10 000 waypoints, 0.05 s apart);
- re-check vs number of obstacles (1 -> 50), the numpy check vs the compiled kernel in the same run,
  and vs prediction horizon (1 -> 10 s);
- the same inputs through the exact reference (2 ms coal distances) and the waypoint baseline
  (coal at the plan's points only): the ratio of their time to the conservative re-check.
"""

from __future__ import annotations

import time

import numpy as np

from bench.common import write
from bench.reference import label_data, waypoint_times
from bench.timing import MODES, compared, distribution
from paci_watchdog.check.watchdog import Watchdog, WatchdogSettings
from paci_watchdog.core.obstacles import make_obstacle
from paci_watchdog.core.plan import make_plan
from paci_watchdog.tools.scenario import cached_robot


def plan_arrays(waypoints: int, dt: float = 0.05, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(waypoints) * dt
    duration = max(t[-1], dt)
    base = np.array([0.0, -1.2, 1.4, -1.0, -1.57, 0.0])
    q = base + rng.uniform(0.3, 1.0, 6) * np.sin(2 * np.pi * t[:, None] / min(duration, 5.0) + rng.uniform(0, 3, 6))
    return t, q


def plan_of(robot, waypoints: int, dt: float = 0.05, seed: int = 0):
    t, q = plan_arrays(waypoints, dt, seed)
    return make_plan(robot, robot.joint_names, t, q)


def walker_samples(offset: float, horizon: float, speed: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, horizon + 1e-9, 0.1)
    pos = np.column_stack([-0.5 * horizon * speed + speed * t, np.full_like(t, offset), np.full_like(t, 0.85)])
    return t, pos


def walker(offset: float, horizon: float, name: str = "p", speed: float = 1.0):
    t, pos = walker_samples(offset, horizon, speed)
    return make_obstacle(name, 0.45, 1.7, 0.3, t, pos, growth_rate=0.05)


def raw_scenario(robot, waypoints: int, offset: float) -> dict:
    """The same plan and person as a scenario file's mapping, for the reference."""
    t, q = plan_arrays(waypoints)
    st, sp = walker_samples(offset, float(t[-1]))
    return {"robot": {"model": "ur5"},
            "plan": {"joint_names": list(robot.joint_names),
                     "points": [{"t": float(ti), "positions": [float(x) for x in qi]}
                                for ti, qi in zip(t, q, strict=True)]},
            "obstacles": [{"id": "p", "size": {"width": 0.45, "height": 1.7, "depth": 0.3}, "growth_rate": 0.05,
                           "samples": [{"t": float(ti), "position": [float(x) for x in pi]}
                                       for ti, pi in zip(st, sp, strict=True)]}]}


def build_and_check(robot, plan, duration: float) -> dict:
    """Sweep build and re-check (one person walking across the plan's whole duration) distributions."""
    dog = Watchdog(robot, WatchdogSettings())
    build = distribution(lambda: dog.set_plan(plan), 20)
    dog.set_plan(plan)
    obstacles = [walker(0.4, duration, speed=5.0 / max(duration, 1e-9))]
    return {"slabs": dog.resolution, "build": build, "check": distribution(lambda: dog.check(obstacles), 100)}


def main() -> None:
    robot = cached_robot("ur5", None, ())
    rows = {"plan_length": [], "duration": [], "spline": [], "obstacles": [], "horizon": [], "alternatives": []}
    for n in (10, 30, 100, 300, 1000, 10000):
        plan = plan_of(robot, n)
        dog = Watchdog(robot, WatchdogSettings())
        build = distribution(lambda p=plan, d=dog: d.set_plan(p), 20)
        dog.set_plan(plan)
        obstacles = [walker(0.4, float(plan.times[-1]))]
        check = distribution(lambda d=dog, o=obstacles: d.check(o), 100 if n <= 1000 else 20)
        rows["plan_length"].append({"waypoints": n, "duration_s": float(plan.times[-1]), "slabs": dog.resolution,
                                    "build": build, "check": check, "sweep_bytes": dog.sweep.nbytes})
    for duration in (1.0, 5.0, 20.0, 100.0):  # the same 100 waypoints, slower or faster
        plan = plan_of(robot, 100, dt=duration / 99)
        rows["duration"].append({"duration_s": duration, **build_and_check(robot, plan, duration)})
    t, q = plan_arrays(100)
    velocity = np.gradient(q, t, axis=0)
    for kind, extra in (("linear", {}), ("cubic", {"velocities": velocity}),
                        ("quintic", {"velocities": velocity, "accelerations": np.gradient(velocity, t, axis=0)})):
        plan = make_plan(robot, robot.joint_names, t, q, **extra)
        rows["spline"].append({"kind": kind, **build_and_check(robot, plan, float(t[-1]))})
    plan = plan_of(robot, 100)
    dog = Watchdog(robot, WatchdogSettings())
    dog.set_plan(plan)
    for count in (1, 2, 5, 10, 20, 50):
        obstacles = [walker(0.3 + 0.15 * i, 5.0, f"p{i}") for i in range(count)]
        both = compared(lambda o=obstacles: dog.check(o), 100)
        rows["obstacles"].append({"obstacles": count, "check": both["kernel"]["check"],
                                  "by_path": {m: both[m] for m in MODES}})
    for horizon in (1.0, 2.0, 5.0, 10.0):
        obstacles = [walker(0.4, horizon)]
        rows["horizon"].append({"horizon_s": horizon, "check": distribution(lambda o=obstacles: dog.check(o), 100)})
    for n in (10, 100):
        plan = plan_of(robot, n)
        dog = Watchdog(robot, WatchdogSettings())
        dog.set_plan(plan)
        obstacles = [walker(0.4, float(plan.times[-1]))]
        ours = distribution(lambda d=dog, o=obstacles: d.check(o), 50)
        raw = raw_scenario(robot, n, 0.4)
        label_data(raw)  # loads the reference's robot once, outside the timing
        start = time.perf_counter()
        exact = label_data(raw)
        exact_ms = (time.perf_counter() - start) * 1e3
        start = time.perf_counter()
        label_data(raw, check_times=waypoint_times(raw))
        waypoint_ms = (time.perf_counter() - start) * 1e3
        verdict = dog.check(obstacles).obstacles[0]
        rows["alternatives"].append({"waypoints": n, "conservative_p50_ms": ours["p50_ms"], "exact_ms": exact_ms,
                                     "waypoint_baseline_ms": waypoint_ms,
                                     "exact_over_conservative": exact_ms / ours["p50_ms"],
                                     "waypoints_over_conservative": waypoint_ms / ours["p50_ms"],
                                     "same_verdict": verdict.collision == exact[0]["collision"]})
    print("plan length (UR5, waypoints 0.05 s apart, one walking person):")
    print(f"  {'waypoints':>9} {'slabs':>6} {'build p50/p99 ms':>17} {'check p50/p99 ms':>17} {'sweep KiB':>9}")
    for r in rows["plan_length"]:
        print(f"  {r['waypoints']:>9} {r['slabs']:>6} {r['build']['p50_ms']:>8.2f}/{r['build']['p99_ms']:<8.2f} "
              f"{r['check']['p50_ms']:>8.2f}/{r['check']['p99_ms']:<8.2f} {r['sweep_bytes'] / 1024:>9.0f}")
    for key, name, unit in (("duration", "duration_s", " s"), ("spline", "kind", "")):
        print(f"100 waypoints by {key}: " + "  ".join(
            f"{r[name]}{unit}: {r['slabs']} slabs, build {r['build']['p50_ms']:.2f} ms, check "
            f"{r['check']['p50_ms']:.2f}/{r['check']['p99_ms']:.2f} ms" for r in rows[key]))
    print("obstacles (100-waypoint plan), re-check p50/p99 ms, numpy original -> compiled kernel:")
    for r in rows["obstacles"]:
        b = r["by_path"]
        print(f"  {r['obstacles']:>3}: " + " -> ".join(f"{b[m]['check']['p50_ms']:.2f}/{b[m]['check']['p99_ms']:.2f}"
                                                   for m in MODES))
    print("prediction horizon:             " + "  ".join(
        f"{r['horizon_s']:.0f} s: {r['check']['p50_ms']:.2f}/{r['check']['p99_ms']:.2f} ms" for r in rows["horizon"]))
    print("against the alternatives (same plan and person):")
    for r in rows["alternatives"]:
        print(f"  {r['waypoints']:>4} waypoints: conservative {r['conservative_p50_ms']:.2f} ms, exact reference "
              f"{r['exact_ms']:.0f} ms (x{r['exact_over_conservative']:.0f}), waypoint baseline "
              f"{r['waypoint_baseline_ms']:.1f} ms (x{r['waypoints_over_conservative']:.1f}), "
              f"verdicts agree: {r['same_verdict']}")
    write("scaling", rows)


if __name__ == "__main__":
    main()
