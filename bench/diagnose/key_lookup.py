"""Which lookup of obstacle grid keys in the cached robot keys is fastest (paper method, section 2.4)?

usage: .venv/bin/python -m bench.diagnose.key_lookup
"""

from __future__ import annotations

import time

import numpy as np

from bench.common import write_diagnosis as write
from bench.timing import person, smooth_plan
from paci_watchdog.check import paper
from paci_watchdog.core.settings import WatchdogSettings
from paci_watchdog.tools.scenario import cached_robot


def best_of(fn, repeat: int = 30) -> float:
    fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e3)


def main() -> None:
    robot = cached_robot("ur5", None, ())
    settings = WatchdogSettings(method="paper", resolution=50)
    sweep = paper.build_robot_sweep(robot, smooth_plan(robot), settings)
    cloud = paper.obstacle_cloud(person(0.3), settings)
    keys, _ = paper.grid_keys(cloud[:, :3], cloud[:, 3], settings.grid, settings.time_step)
    robot_set = set(sweep.unique_keys.tolist())

    def sorted_search():
        pos = np.minimum(np.searchsorted(sweep.unique_keys, keys), len(sweep.unique_keys) - 1)
        return np.unique(keys[sweep.unique_keys[pos] == keys])

    results = {
        "searchsorted on cached sorted keys": best_of(sorted_search),
        "np.isin (sorts both every time)": best_of(lambda: np.unique(keys[np.isin(keys, sweep.unique_keys)])),
        "np.intersect1d": best_of(lambda: np.intersect1d(keys, sweep.unique_keys)),
        "python set of cached keys": best_of(lambda: sorted(robot_set.intersection(keys.tolist()))),
    }
    assert len({len(v) for v in (sorted_search(), np.intersect1d(keys, sweep.unique_keys))}) == 1
    print(f"robot keys: {len(sweep.unique_keys)}, obstacle keys: {len(keys)}")
    for name, ms in results.items():
        print(f"  {name:<38} {ms:8.3f} ms")
    write("key_lookup", {"robot_keys": len(sweep.unique_keys), "obstacle_keys": len(keys),
                         "median_ms": results})


if __name__ == "__main__":
    main()
