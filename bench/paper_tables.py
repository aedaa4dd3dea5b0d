"""The paper's Table I (16x16 mesh) and Table II (8x8) and Figure 10, reproduced on cases like A, B, C.

usage: .venv/bin/python -m bench.paper_tables   (writes bench/results/paper_tables.json and
bench/results/figure10.png)
Run time per resolution = robot sweep + obstacle sweep + overlay, mean of ten runs as in the paper,
with the detection result; printed beside the paper's own numbers (Intel i7-7500).
"""

from __future__ import annotations

import time

import numpy as np

from bench.common import RESULTS, write
from paci_watchdog.check.watchdog import Watchdog, WatchdogSettings
from paci_watchdog.tools.scenario import cached_robot
from paci_watchdog.tools.situations import paper_situations

RESOLUTIONS = (5, 10, 15, 20, 25, 30, 35, 40, 45, 50, 60, 70, 80, 90, 100)
# The paper's Table I (16x16): run time (s) and detection per case; Table II (8x8): run time (s).
TABLE_I = {
    "A": [0.1297, 0.1750, 0.2313, 0.3250, 0.3719, 0.4906, 0.6234, 0.7500, 0.7891, 0.9734, 1.4063, 1.9219, 2.8344,
          3.7781, 6.5359],
    "B": [0.1266, 0.1969, 0.2297, 0.3203, 0.3344, 0.4938, 0.5734, 0.7031, 0.8078, 1.0047, 1.4500, 2.0938, 2.6953,
          3.8141, 6.0875],
    "C": [0.1328, 0.1813, 0.2922, 0.3234, 0.3438, 0.4625, 0.5938, 0.6328, 0.7984, 0.9766, 1.4984, 1.9703, 2.7203,
          3.7781, 6.0750],
}
TABLE_I_DETECTED = {"A": ["yes"] * 15, "B": ["yes", "yes"] + ["no"] * 13, "C": ["no"] + ["yes"] * 14}
TABLE_II = {
    "A": [0.0922, 0.0969, 0.1469, 0.1672, 0.1344, 0.1484, 0.1891, 0.1797, 0.1922, 0.2641, 0.2687, 0.3281, 0.3656,
          0.4922, 0.4750],
    "B": [0.0938, 0.1000, 0.1203, 0.1891, 0.1328, 0.1547, 0.1688, 0.1781, 0.1969, 0.2594, 0.2734, 0.3141, 0.4078,
          0.4234, 0.4750],
    "C": [0.1094, 0.1016, 0.1422, 0.1437, 0.1359, 0.1516, 0.1594, 0.2203, 0.2031, 0.2844, 0.2656, 0.3344, 0.3969,
          0.4250, 0.4797],
}


def one_run(robot, situation, settings) -> tuple[float, bool]:
    start = time.perf_counter()
    dog = Watchdog(robot, settings)
    dog.set_plan(situation.plan)
    verdict = dog.check(situation.obstacles)
    return time.perf_counter() - start, verdict.collision


def main() -> None:
    robot = cached_robot("ur5", None, ())
    cases = dict(zip("ABC", paper_situations(robot), strict=True))
    results = {}
    for mesh in ((16, 16), (8, 8)):
        key = f"{mesh[0]}x{mesh[1]}"
        results[key] = {}
        for name, situation in cases.items():
            rows = []
            for resolution in RESOLUTIONS:
                settings = WatchdogSettings(method="paper", resolution=resolution, mesh=mesh)
                one_run(robot, situation, settings)  # warm
                runs = [one_run(robot, situation, settings) for _ in range(10)]
                rows.append({"resolution": resolution, "run_time_s": float(np.mean([r[0] for r in runs])),
                             "detected": runs[0][1]})
            results[key][name] = rows
    conservative = {name: one_run(robot, s, WatchdogSettings()) for name, s in cases.items()}
    expected = {name: s.expect_collision for name, s in cases.items()}

    print("Table I - mesh 16x16: run time (s) ours / paper, detection ours / paper "
          "(truth: A collision, B none, C collision)")
    print(f"{'res':>4} " + " ".join(f"{'case ' + n:^31}" for n in "ABC"))
    for i, resolution in enumerate(RESOLUTIONS):
        cells = []
        for n in "ABC":
            r = results["16x16"][n][i]
            cells.append(f"{r['run_time_s']:.4f}/{TABLE_I[n][i]:.4f} {'yes' if r['detected'] else 'no':>3}/"
                         f"{TABLE_I_DETECTED[n][i]:<3}  ")
        print(f"{resolution:>4} " + " ".join(f"{c:^31}" for c in cells))
    print("\nTable II - mesh 8x8: run time (s) ours / paper, speed-up")
    for i, resolution in enumerate(RESOLUTIONS):
        cells = []
        for n in "ABC":
            r = results["8x8"][n][i]
            cells.append(f"{r['run_time_s']:.4f}/{TABLE_II[n][i]:.4f} x{TABLE_II[n][i] / r['run_time_s']:5.0f}"
                         f" {'yes' if r['detected'] else 'no':>3}")
        print(f"{resolution:>4} " + "   ".join(cells))
    ratios = [TABLE_II[n][i] / results["8x8"][n][i]["run_time_s"] for n in "ABC" for i in range(len(RESOLUTIONS))]
    ratios_i = [TABLE_I[n][i] / results["16x16"][n][i]["run_time_s"] for n in "ABC" for i in range(len(RESOLUTIONS))]
    print(f"\nspeed-up over the paper: Table II (8x8) min x{min(ratios):.0f}, median x{np.median(ratios):.0f}; "
          f"Table I (16x16) min x{min(ratios_i):.0f}, median x{np.median(ratios_i):.0f}")
    print("conservative method on the same cases: " + ", ".join(
        f"{n}: {'collision' if c else 'clear'} in {t * 1e3:.1f} ms ({'right' if c == expected[n] else 'WRONG'})"
        for n, (t, c) in conservative.items()))
    _figure(results)
    write("paper_tables", {"resolutions": RESOLUTIONS, "ours": results, "paper_table_I": TABLE_I,
                           "paper_table_I_detected": TABLE_I_DETECTED, "paper_table_II": TABLE_II,
                           "speedup_table_II_min": min(ratios), "speedup_table_I_min": min(ratios_i),
                           "conservative": {n: {"run_time_s": t, "collision": c} for n, (t, c) in
                                            conservative.items()}})


def _figure(results) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5))
    for mesh, style in (("16x16", "-"), ("8x8", "--")):
        for n, colour in zip("ABC", ("tab:blue", "tab:orange", "tab:green"), strict=True):
            ax.plot(RESOLUTIONS, [r["run_time_s"] for r in results[mesh][n]], style, color=colour,
                    label=f"ours {mesh} case {n}")
    for n, colour in zip("ABC", ("tab:blue", "tab:orange", "tab:green"), strict=True):
        ax.plot(RESOLUTIONS, TABLE_I[n], ":", color=colour, alpha=0.5, label=f"paper 16x16 case {n}")
        ax.plot(RESOLUTIONS, TABLE_II[n], "-.", color=colour, alpha=0.5, label=f"paper 8x8 case {n}")
    ax.set_yscale("log")
    ax.set_xlabel("resolution (robot poses)")
    ax.set_ylabel("run time (s)")
    ax.set_title("Figure 10 reproduced: run time vs resolution")
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    RESULTS.mkdir(parents=True, exist_ok=True)
    fig.savefig(RESULTS / "figure10.png", dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    main()
