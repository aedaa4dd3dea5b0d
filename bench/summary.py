"""The maintained benchmarks' latest results (bench/results/NAME.json, one each) -> bench/results/SUMMARY.md.

usage: .venv/bin/python -m bench.summary      (the README links SUMMARY.md)
Each section names its script and JSON; a benchmark without a JSON is listed as not run. A/B and per-revision
tools (bench/diagnose) write to out/diagnose and are not summarised.
"""

from __future__ import annotations

import json

from bench.common import RESULTS, family_cell

# the maintained benchmarks, in the order SUMMARY.md shows them (each writes bench/results/NAME.json)
MAINTAINED = ("accuracy", "live_replay", "paper_tables", "timing", "sweep_build", "scaling", "latency", "soak",
              "startup")


def _load(name: str) -> dict | None:
    path = RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def main() -> None:
    out = ["# Benchmark results", "",
           "Produced by `bash bench/run_all.sh`: each maintained benchmark's latest `bench/results/NAME.json`; each "
           "section names its script.", ""]
    missing = [name for name in MAINTAINED if not (RESULTS / f"{name}.json").exists()]
    if missing:
        out += ["Not run yet: " + ", ".join(f"`python -m bench.{name}`" for name in missing) + ".", ""]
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
    replay = _load("live_replay")
    if replay:
        out += [f"## The live cell replayed through bags (`bench/live_replay.py`): warned {replay['warn_s']} s before "
                f"contact, {len(replay['scenarios'])} scenarios", "",
                "| min_speed_scale | timing_tolerance | misses | false alarms | mean warning lead s |",
                "|---|---|---|---|---|"]
        out += [f"| {g['min_speed_scale']} | {g['timing_tolerance']} | {g['misses']}/{g['collisions']} | "
                f"{g['false_alarms']}/{g['clear']} | {g['mean_warning_lead_s']:.2f} |" for g in replay["grid"]]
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
    build = _load("sweep_build")
    if build:
        out += [f"## Sweep build (`bench/sweep_build.py`): this tree against `{build['old_rev']}`, in turns", "",
                "| plan | slabs | old p50 ms | new p50 ms | new / old | largest field difference |",
                "|---|---|---|---|---|---|"]
        out += [f"| {r['plan']} | {r['slabs']} | {r['old']['p50_ms']:.3f} | {r['new']['p50_ms']:.3f} | "
                f"{r['new']['p50_ms'] / r['old']['p50_ms']:.2f} | {r['max_difference']:.3g} |" for r in build["rows"]]
        out.append("")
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
    soak = _load("soak")
    if soak:
        rss = [kib for _, kib in soak.get("rss_kib", [])]
        out += [f"## Soak (`bench/soak.py`): {soak['seconds']:.0f} s, `{soak.get('command', '')}`", "",
                f"- plans judged / sent: {soak['plans_judged']}/{soak['plans_sent']} (dropped {soak['dropped_plans']})",
                f"- obstacle snapshots processed / sent: {soak['obstacle_messages_processed']}/"
                f"{soak['obstacle_messages_sent']} ({soak['sent_back_to_back']} sent back to back)",
                f"- verdict latency over {soak['toggles_measured']} changes: p50 {soak['latency_p50_ms']:.2f} ms, "
                f"p99 {soak['latency_p99_ms']:.2f} ms, max {soak['latency_max_ms']:.2f} ms"]
        if rss:
            out.append(f"- node RSS: {rss[0] / 1024:.0f} MiB at the start, {max(rss) / 1024:.0f} MiB at most, "
                       f"{rss[-1] / 1024:.0f} MiB at the end")
        out.append("")
    for name, on in (("advice", "`test/scenarios/advice`"), ("advice_generated", "crossings of `generate --advice`")):
        if adv := _load(name):  # speed advice against the exact reference's per-scale labels (issue 30 targets)
            out += [f"## Speed advice on {on} (`bench/advice.py` -> `{name}.json`): {adv['scenarios']} scenarios, "
                    f"unsafe {adv['unsafe']}, the largest clear scale {adv['equal']} ({adv['equal_fraction']:.0%}), "
                    f"only a slower clear: positive {adv['only_slower_clear_positive']}/{adv['only_slower_clear']}, "
                    f"advice / re-check p50 x{adv['ratio_to_recheck_p50']['advice_ms']:.1f}", ""]
    startup = _load("startup")
    if startup:
        out += ["## Start-up (`bench/startup.py`): node started -> first verdict on a latched plan", "",
                "| variant | runs | p50 s | min-max s |", "|---|---|---|---|"]
        for name, r in startup["rows"].items():
            out.append(f"| {name} | {r['runs']} | {r['p50_s']:.2f} | {r['min_s']:.2f}-{r['max_s']:.2f} |")
        out.append("")
    (RESULTS / "SUMMARY.md").write_text("\n".join(out))
    print(f"written {RESULTS / 'SUMMARY.md'}")


if __name__ == "__main__":
    main()
