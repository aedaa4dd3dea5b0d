"""bench/results/*.json -> bench/results/SUMMARY.md (the README links it).

usage: .venv/bin/python bench/summary.py
"""

from __future__ import annotations

import json

from common import RESULTS, family_cell


def _load(name: str) -> dict | None:
    path = RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def main() -> None:
    out = ["# Benchmark results", "",
           "Produced by `bash bench/run_all.sh`; each section names its script and JSON.", ""]
    acc = _load("accuracy")
    if acc:
        m = acc["machine"]
        out += [f"Machine: {m['cores']} cores, {m['cpu']}, Python {m['python']}, {m['system']}.", ""]
        for corpus, rows in acc["corpora"].items():
            out += [f"## Accuracy on `{corpus}` (`bench/accuracy.py`)", "",
                    "| method | resolution | mesh | misses | false alarms | near-miss alarms | late first | "
                    "segment recall | first-time error (mean, s) | sweep ms | check ms |",
                    "|---|---|---|---|---|---|---|---|---|---|---|"]
            for r in rows:
                err = "-" if r["first_time_error_mean"] is None else f"{r['first_time_error_mean']:+.3f}"
                out.append(f"| {r['method']} | {r['resolution']} | {r['mesh']} | {r['misses']}/{r['collisions']} | "
                           f"{r['false_alarms']}/{r['clear']} | {r['near_miss_alarms']} | {r['late_first']} | "
                           f"{r['seg_recall']:.3f} | {err} | {r['sweep_ms_mean']:.2f} | {r['check_ms_mean']:.2f} |")
            out.append("")
            picked = [r for r in rows if r["method"] in ("conservative", "waypoints") and "families" in r]
            if picked:
                unloaded = acc.get("unloaded", {}).get(corpus, {})
                out += [f"Per family on `{corpus}`: misses / labelled collisions, false alarms / clear, segment recall"
                        " (unloaded: scenarios the product's loader rejected)", "",
                        "| family | scenarios | unloaded | " + " | ".join(r["method"] for r in picked) + " |",
                        "|---|---|---|" + "---|" * len(picked)]
                for fam in sorted(set(picked[0]["families"]) | set(unloaded)):
                    cells = [family_cell(r["families"].get(fam), "{m}, {f}, {r}") for r in picked]
                    count = picked[0]["families"].get(fam, {}).get("scenarios", 0)
                    out.append(f"| {fam} | {count} | {unloaded.get(fam, 0)} | " + " | ".join(cells) + " |")
                out.append("")
    tables = _load("paper_tables")
    if tables:
        out += ["## The paper's Tables I and II (`bench/paper_tables.py`, figure `figure10.png`)", "",
                "| resolution | A 16x16 ours / paper (s) | B 16x16 | C 16x16 | A 8x8 ours / paper (s) | B 8x8 "
                "| C 8x8 | detected A/B/C (ours, 16x16) |", "|---|---|---|---|---|---|---|---|"]
        for i, res in enumerate(tables["resolutions"]):
            cells = [f"{tables['ours']['16x16'][n][i]['run_time_s']:.4f} / {tables['paper_table_I'][n][i]:.4f}"
                     for n in "ABC"]
            cells += [f"{tables['ours']['8x8'][n][i]['run_time_s']:.4f} / {tables['paper_table_II'][n][i]:.4f}"
                      for n in "ABC"]
            det = "/".join("yes" if tables["ours"]["16x16"][n][i]["detected"] else "no" for n in "ABC")
            out.append(f"| {res} | " + " | ".join(cells) + f" | {det} |")
        out += ["", f"Smallest speed-up over the paper: Table I x{tables['speedup_table_I_min']:.0f}, "
                f"Table II x{tables['speedup_table_II_min']:.0f} (the issue's target was x50).", "",
                "![Figure 10](figure10.png)", ""]
    timing = _load("timing")
    if timing:
        out += ["## Re-check speed (`bench/timing.py`): UR5, 100-waypoint plan over 5 s", "",
                "| method | resolution | build p50 ms | 1 person near p50/p99 ms | 1 person passing | 10 people | "
                "sweep KiB |", "|---|---|---|---|---|---|---|"]
        for r in timing["rows"]:
            cell = [f"{r[k]['p50_ms']:.2f} / {r[k]['p99_ms']:.2f}" for k in
                    ("near (collision)", "passing (clear)", "ten people")]
            out.append(f"| {r['method']} | {r['resolution']} | {r['sweep_build']['p50_ms']:.2f} | "
                       + " | ".join(cell) + f" | {r['sweep_bytes'] / 1024:.0f} |")
        out.append("")
        previous = timing.get("previous", {})
        compared = [(label, r[label]["by_path"], previous.get(label, "-")) for r in timing["rows"][:1]
                    for label in ("near (collision)", "passing (clear)", "ten people") if "by_path" in r[label]]
        for name, key in (("generated", "generated_per_obstacle"), ("labelled", "corpus_per_obstacle")):
            compared += [(f"{name} corpus, {robot}, per obstacle", v, previous.get(f"corpus {robot}", "-"))
                         for robot, v in timing.get(key, {}).items() if robot != "exact_reference"]
        if compared:
            out += ["Conservative re-check, same run (p50 / p99 ms), and the previous release:", "",
                    "| case | compiled kernel | numpy original | previous release |", "|---|---|---|---|"]
            for label, v, before in compared:
                cells = [f"{v[m]['check']['p50_ms']:.3f} / {v[m]['check']['p99_ms']:.3f}" for m in ("kernel", "numpy")]
                out.append(f"| {label} | " + " | ".join(cells) + f" | {before} |")
            out.append("")
        exact = timing.get("generated_per_obstacle", {}).get("exact_reference")
        if exact:
            ratio = exact["speedup_per_scenario"]
            whole = exact.get("speedup_of_totals_whole_scenarios")
            how = exact.get("timed", "in a phase of its own, the same run")  # (files before the timing in turns)
            out += [f"Exact reference on {exact['scenarios']} generated scenarios ({exact['obstacles']} obstacles), "
                    f"{how}: {exact['reference_ms_per_obstacle_p50']:.1f} ms per obstacle (p50) against "
                    f"{exact['ours_ms_per_obstacle_p50']:.3f} ms: x{exact['speedup_of_totals']:.0f} in total, per "
                    f"scenario x{ratio['p50']:.0f} p50 (x{ratio['min']:.0f} - x{ratio['max']:.0f})"
                    + (f"; whole scenarios in one call x{whole:.0f}." if whole is not None else "."), ""]
    scaling = _load("scaling")
    if scaling:
        out += ["## Scaling (`bench/scaling.py`)", "", "| waypoints | slabs | build p50/p99 ms | check p50/p99 ms | "
                "sweep KiB |", "|---|---|---|---|---|"]
        for r in scaling["plan_length"]:
            out.append(f"| {r['waypoints']} | {r['slabs']} | {r['build']['p50_ms']:.2f} / {r['build']['p99_ms']:.2f} "
                       f"| {r['check']['p50_ms']:.2f} / {r['check']['p99_ms']:.2f} | {r['sweep_bytes'] / 1024:.0f} |")
        for key, name, unit in (("duration", "duration_s", " s"), ("spline", "kind", "")):
            if scaling.get(key):
                out += ["", f"| 100 waypoints, {key} | slabs | build p50/p99 ms | check p50/p99 ms |",
                        "|---|---|---|---|"]
                out += [f"| {r[name]}{unit} | {r['slabs']} | {r['build']['p50_ms']:.2f} / {r['build']['p99_ms']:.2f} | "
                        f"{r['check']['p50_ms']:.2f} / {r['check']['p99_ms']:.2f} |" for r in scaling[key]]
        out += ["", "| obstacles | check p50/p99 ms, compiled kernel | numpy original |", "|---|---|---|"]
        for r in scaling["obstacles"]:
            b = r.get("by_path")
            extra = f"{b['numpy']['check']['p50_ms']:.2f} / {b['numpy']['check']['p99_ms']:.2f}" if b else "-"
            out.append(f"| {r['obstacles']} | {r['check']['p50_ms']:.2f} / {r['check']['p99_ms']:.2f} | {extra} |")
        out += ["", "| prediction horizon s | check p50/p99 ms |", "|---|---|"]
        out += [f"| {r['horizon_s']:.0f} | {r['check']['p50_ms']:.2f} / {r['check']['p99_ms']:.2f} |"
                for r in scaling["horizon"]]
        out += ["", "| waypoints | conservative p50 ms | exact reference ms | waypoint baseline ms | verdicts agree |",
                "|---|---|---|---|---|"]
        out += [f"| {r['waypoints']} | {r['conservative_p50_ms']:.2f} | {r['exact_ms']:.0f} "
                f"(x{r['exact_over_conservative']:.0f}) | {r['waypoint_baseline_ms']:.1f} "
                f"(x{r['waypoints_over_conservative']:.1f}) | {r['same_verdict']} |" for r in scaling["alternatives"]]
        out.append("")
    latency = _load("latency")
    if latency and "rows" in latency:
        out += ["## End-to-end latency of the running node (`bench/latency.py`)", "",
                f"Obstacle message published -> `~/at_risk_segments` received, {latency['rate_hz']:.0f} Hz, "
                f"{latency['seconds_per_run']:.0f} s per run; ranges over runs.", "",
                "| variant | probe | people | runs | p50 ms | p99 ms | from the publish's start, p50 / p99 (medians) "
                "| node CPU per message ms |", "|---|---|---|---|---|---|---|---|"]
        for r in latency["rows"]:
            session = f" ({r['session']})" if "session" in r else ""
            start = (f"{r['from_publish_start_p50_ms_median']:.2f} / {r['from_publish_start_p99_ms_median']:.2f}"
                     if "from_publish_start_p50_ms_median" in r else "-")
            cpu = f"{r['node_cpu_ms_per_message_median']:.2f}" if "node_cpu_ms_per_message_median" in r else "-"
            out.append(f"| {r['variant']}{session} | {r.get('probe', 'rclpy')} | {r['people']} | {len(r['runs'])} | "
                       f"{r['p50_ms_range'][0]:.2f}-{r['p50_ms_range'][1]:.2f} | "
                       f"{r['p99_ms_range'][0]:.2f}-{r['p99_ms_range'][1]:.2f} | {start} | {cpu} |")
        out += ["", latency.get("note", ""), ""]
    startup = _load("startup")
    if startup:
        out += ["## Start-up (`bench/startup.py`): node started -> first verdict on a latched plan", "",
                "| variant | runs | p50 s | min-max s |", "|---|---|---|---|"]
        for name, r in startup["rows"].items():
            out.append(f"| {name} | {r['runs']} | {r['p50_s']:.2f} | {r['min_s']:.2f}-{r['max_s']:.2f} |")
        out.append("")
    outputs = _load("outputs")
    if outputs:
        out += ["## The node's outputs: message objects against CDR bytes built directly (`bench/outputs.py`)", "",
                "Build + publish per message, microseconds (best of 5 blocks), a publisher without subscribers.", "",
                "| message | object: build + publish | CDR bytes: build + publish | object / bytes |",
                "|---|---|---|---|"]
        for name, r in outputs["messages"].items():
            obj, cdr = r["object"], r["cdr"]
            out.append(f"| {name} | {obj['build_us']:.1f} + {obj['publish_us']:.1f} | {cdr['build_us']:.1f} + "
                       f"{cdr['publish_us']:.1f} | x{obj['total_us'] / cdr['total_us']:.2f} |")
        out.append("")
    keys = _load("key_lookup")
    if keys:
        out += ["## Grid-key lookup of the paper method (`bench/key_lookup.py`)", ""]
        out += [f"- {name}: {ms:.3f} ms" for name, ms in keys["median_ms"].items()]
        out.append("")
    (RESULTS / "SUMMARY.md").write_text("\n".join(out))
    print(f"written {RESULTS / 'SUMMARY.md'}")


if __name__ == "__main__":
    main()
