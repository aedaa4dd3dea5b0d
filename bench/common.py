"""Shared by the benchmark scripts: the corpus, the labels, scoring of verdicts against labels."""

from __future__ import annotations

import importlib.util
import json
import os
import platform
import random
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("PACI_SCENARIOS", REPO / "test" / "scenarios"))
RESULTS = REPO / "bench" / "results"  # the maintained benchmarks' latest results, one JSON each (summary.py)
DIAGNOSIS = REPO / "out" / "diagnose"  # bench/diagnose's A/B and per-revision results: out of the tree
CLEAR_MARGIN = 0.05
LATE_TOLERANCE = 0.1


def python_loop_s(additions: int = 10**7) -> float:
    """Seconds for a plain Python loop of `additions` additions: how fast this shared machine ran when a result
    was written (0.5-0.9 s on a day at its usual speed, 2.3-4.3 s on its slowest, as `python -c` timed it), so
    that results of different days can be compared."""
    start = time.perf_counter()
    # at module level, as `python -c` runs it (the figures above): globals, not a function's fast locals
    exec(f"total = 0\nfor i in range({int(additions)}):\n    total += i\n", {})
    return round(time.perf_counter() - start, 2)


def machine() -> dict:
    return {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
            "python": platform.python_version(), "system": platform.platform(), "python_loop_1e7_s": python_loop_s()}


GENERATED = REPO / "out" / "generated"


def load_tree(tree: str, alias: str) -> ModuleType:
    """The package paci_watchdog of source tree `tree`, imported as `alias` (its modules as alias.*), beside
    this tree's: for benchmarks that time two versions in one process."""
    package = os.path.join(tree, "paci_watchdog")
    spec = importlib.util.spec_from_file_location(alias, os.path.join(package, "__init__.py"),
                                                  submodule_search_locations=[package])
    if spec is None or spec.loader is None:
        raise SystemExit(f"no package paci_watchdog in {tree}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[alias] = module
    spec.loader.exec_module(module)
    return module


def load_corpus(path: Path = CORPUS, skip_unloadable: bool = False):
    """(scenarios as the product loads them, labels); skip_unloadable: also return the names of the
    files the product's loader rejects (left out) instead of raising."""
    from paci_watchdog.tools.scenario import load_scenario

    labels = json.loads((path / "labels.json").read_text())
    scenarios, rejected = [], []
    for p in sorted(path.glob("*.yaml")):
        try:
            scenarios.append(load_scenario(str(p)))
        except Exception:
            if not skip_unloadable:
                raise
            rejected.append(p.stem)
    return (scenarios, labels, rejected) if skip_unloadable else (scenarios, labels)


def score(verdicts: dict, labels: dict) -> dict:
    """verdicts: scenario -> {obstacle id -> ObstacleVerdict}. Same rules as shared/tools/score_scenarios.py."""
    pos = miss = clear = fa = late = near = segs_true = segs_hit = 0
    errors = []
    for name, expected in labels.items():
        for label in expected:
            got = verdicts[name][label["id"]]
            if label["collision"]:
                pos += 1
                if not got.collision:
                    miss += 1
                    continue
                errors.append(got.first_collision_time - label["first_collision_time"])
                late += got.first_collision_time > label["first_collision_time"] + LATE_TOLERANCE
                segs_true += len(label["at_risk_segments"])
                segs_hit += len(set(label["at_risk_segments"]) & set(got.at_risk_segments))
            elif label["min_distance"] > CLEAR_MARGIN:
                clear += 1
                fa += got.collision
            else:
                near += got.collision
    return {"collisions": pos, "misses": miss, "clear": clear, "false_alarms": fa, "near_miss_alarms": near,
            "late_first": late, "seg_recall": segs_hit / segs_true if segs_true else 1.0,
            "first_time_error_mean": sum(errors) / len(errors) if errors else None,
            "first_time_error_max": max(errors) if errors else None}


def family(name: str) -> str:
    """A scenario's family (test/scenarios/README.md): the end of its name, e.g. `short_horizon`."""
    from bench.reference import family as of

    return of(name)


def score_by_family(verdicts: dict, labels: dict) -> dict:
    """score() for each family of scenarios separately: family -> score (plus `scenarios`)."""
    groups: dict[str, dict] = {}
    for name, expected in labels.items():
        groups.setdefault(family(name), {})[name] = expected
    return {fam: {"scenarios": len(group), **score(verdicts, group)} for fam, group in sorted(groups.items())}


def family_cell(scores: dict | None, template: str) -> str:
    """One family's misses/collisions, false alarms/clear and segment recall, as `template` places them."""
    if scores is None:
        return "-"
    return template.format(m=f"{scores['misses']}/{scores['collisions']}",
                           f=f"{scores['false_alarms']}/{scores['clear']}", r=f"{scores['seg_recall']:.2f}")


@contextmanager
def check_path(mode: str):
    """Run the conservative method through the compiled kernel ("kernel") or its numpy original ("numpy")."""
    from paci_watchdog.check import kernels

    compiled = kernels.check
    if mode == "kernel" and not kernels.ready():
        raise RuntimeError(f"the compiled kernel is unavailable: {kernels.compile_error}")
    if mode == "numpy":
        kernels.check = lambda *args, **kwargs: None  # type: ignore[assignment]  # None: the numpy path answers
    try:
        yield
    finally:
        kernels.check = compiled


def write(name: str, payload: dict, folder: Path = RESULTS) -> Path:
    """folder/name.json: the payload with the machine it ran on."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.json"
    path.write_text(json.dumps({"machine": machine(), **payload}, indent=1))
    return path


def write_diagnosis(name: str, payload: dict) -> Path:
    """write() for bench/diagnose: out/diagnose/name.json (a question of one revision, not a maintained result)."""
    return write(name, payload, DIAGNOSIS)


@contextmanager
def running_node(probe_name: str, *params: str, command: list[str] | None = None, env: dict | None = None):
    """The installed `paci_watchdog` executable (or `command`) on a private loopback domain, plus a probe node."""
    import rclpy

    domain = random.randint(150, 200)
    env = dict(os.environ, **(env or {}), ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    args = [*(command or [str(Path(sys.executable).with_name("paci_watchdog"))]), "--ros-args", "--log-level",
            "error"]
    # predictions go out on the plan's clock, for plans up to a minute ahead: max_prediction_lead raised for them
    for p in ("publish_markers:=false", "prediction_timeout:=30.0", "max_prediction_lead:=60.0", *params):
        args += ["-p", p]
    proc = subprocess.Popen(args, env=env)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    probe = rclpy.create_node(probe_name, context=context)
    try:
        yield proc, probe
    finally:
        probe.destroy_node()
        rclpy.try_shutdown(context=context)
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=10)
