"""Pictures like the paper's Figures 5-7: sweeps coloured by time, collisions in red, plus a
timeline of the predicted separation. Headless (Agg backend)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from paci_watchdog.check import conservative, paper
from paci_watchdog.check.advice import Advice, advise
from paci_watchdog.check.watchdog import Watchdog, WatchdogSettings
from paci_watchdog.core.errors import InputError, cannot_write
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.obstacles import ObstaclePrediction
from paci_watchdog.core.plan import Plan


def _ellipse_rings(ob: ObstaclePrediction, count: int = 6) -> list[np.ndarray]:
    """A few cross-section ellipses (Eq. 5-9) along the obstacle's path, for drawing."""
    times = np.linspace(ob.times[0], ob.times[-1], count)
    theta = np.linspace(0, 2 * np.pi, 40)
    rings = []
    for t in times:
        frame = ob.frames[ob.segment_index(np.array([t]))[0]]
        g = float(ob.growth(np.array([t]))[0])
        centre = ob.centre(np.array([t]))[0]
        w, h = 0.5 * ob.width + g, 0.5 * ob.height + g
        rings.append(centre + np.outer(w * np.cos(theta), frame[:, 1]) + np.outer(h * np.sin(theta), frame[:, 2]))
    return rings


def _segment_span(plan: Plan, segment: int) -> tuple[float, float]:
    """The plan times of a segment: from point s to s + 1, the approach (-1) from the start to point 0 (indexing
    plan.times by -1 would span the whole plan)."""
    pieces = np.flatnonzero(plan.piece_segment == segment)
    if not len(pieces):
        return plan.window
    return float(plan.piece_start[pieces[0]]), float(plan.piece_end[pieces[-1]])


def plot_judgement(robot: RobotModel, plan: Plan, obstacles: Sequence[ObstaclePrediction],
                   settings: WatchdogSettings, out: str, title: str = "", ladder: Sequence[float] = ()) -> str:
    """Write one PNG: 3-D sweeps (robot and obstacles coloured by time, collisions red) and a timeline; with a
    ladder (conservative method), a third panel: the separation of the plan run at each speed scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dog = Watchdog(robot, settings)
    dog.set_plan(plan)
    verdict = dog.check(obstacles)
    duration = float(plan.times[-1] - plan.times[0]) or 1.0
    panels = 3 if ladder and settings.method == "conservative" else 2
    fig = plt.figure(figsize=(6 * panels, 5.5))
    ax = fig.add_subplot(1, panels, 1, projection="3d")
    cmap = plt.get_cmap("viridis")
    sweep = dog.sweep
    if isinstance(sweep, conservative.ConservativeSweep):
        step = max(1, len(sweep.slab_start) // 60)
        for k in range(0, len(sweep.slab_start), step):
            colour = cmap((sweep.slab_start[k] - plan.times[0]) / duration)
            for c in range(sweep.a.shape[1]):
                seg = np.stack([sweep.a[k, c], sweep.b[k, c]])
                ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color=colour, linewidth=1.0, alpha=0.6)
    else:
        pts = sweep.points[:: max(1, len(sweep.points) // 6000)]
        ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=(pts[:, 3] - plan.times[0]) / duration, cmap=cmap, s=1)
    for ob in obstacles:
        ax.scatter(ob.positions[:, 0], ob.positions[:, 1], ob.positions[:, 2], c=ob.times / duration, cmap=cmap,
                   marker="^", s=12)
        for ring in _ellipse_rings(ob):
            ax.plot(ring[:, 0], ring[:, 1], ring[:, 2], color="tab:orange", linewidth=0.8, alpha=0.7)
    for o in verdict.obstacles:
        detail = o.detail
        if isinstance(detail, conservative.ConservativeVerdict) and len(detail.colliding_slabs):
            slab = np.clip(np.searchsorted(sweep.boundaries, detail.colliding_slabs.mean(axis=1), "right") - 1, 0,
                           len(sweep.slab_start) - 1)
            mid = 0.5 * (sweep.a[slab, detail.colliding_capsules] + sweep.b[slab, detail.colliding_capsules])
            ax.scatter(mid[:, 0], mid[:, 1], mid[:, 2], color="red", s=25, label="predicted collision")
        elif isinstance(detail, paper.PaperVerdict) and len(detail.colliding_points):
            p = detail.colliding_points
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], color="red", s=6, label="predicted collision")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("sweeps coloured by time; red: predicted collision")

    tl = fig.add_subplot(1, panels, 2)
    for o in verdict.obstacles:
        detail = o.detail
        if isinstance(detail, conservative.ConservativeVerdict) and len(detail.timeline):
            mid = detail.timeline[:, :2].mean(axis=1)
            tl.plot(mid, detail.timeline[:, 2], label=f"{o.id}")
        for s in o.at_risk_segments:
            tl.axvspan(*_segment_span(plan, s), color="red", alpha=0.12)
    for t in plan.times:
        tl.axvline(t, color="grey", linewidth=0.3)
    tl.axhline(0.0, color="red", linewidth=1.0)
    tl.set_xlabel("plan time (s); grey lines: plan points, red bands: at-risk segments")
    tl.set_ylabel("predicted separation lower bound (m)")
    tl.set_title(f"{settings.method}: " + ("COLLISION" if verdict.collision else "clear"))
    if verdict.obstacles:
        tl.legend(loc="best")
    if panels == 3:
        _plot_advice(fig.add_subplot(1, 3, 3), advise(dog, obstacles, ladder))
    fig.suptitle(title)
    _save(fig, out)
    return out


def _plot_advice(ax, advice: Advice) -> None:
    """Per speed scale, the separation lower bound over wall time of the plan run at that scale."""
    for v in advice.scales:
        rows = v.timeline()
        if len(rows):
            mid = rows[:, :2].mean(axis=1)
            ax.plot(mid, np.maximum(rows[:, 2], -1.0), label=f"{v.scale:g}: " + ("clear" if v.clear else "contact"))
    ax.axhline(0.0, color="red", linewidth=1.0)
    ax.set_ylim(top=min(ax.get_ylim()[1], 1.0))  # what matters is near contact
    ax.set_xlabel("wall time (s, plan clock)")
    ax.set_ylabel("separation lower bound (m)")
    ax.set_title(f"speed scales: safe speed scale {advice.safe_speed_scale:g}")
    ax.legend(loc="best", fontsize="small")


def picture_formats() -> set[str]:
    """The file suffixes (no dot) matplotlib writes pictures in: png, svg, pdf, ..."""
    from matplotlib.backend_bases import FigureCanvasBase

    return set(FigureCanvasBase.get_supported_filetypes())


def picture_format(out: str) -> str:
    """The format a picture at `out` is written in: its suffix, none meaning PNG. The commands ask before
    they judge, so a long replay never ends in "no such format"."""
    kind = os.path.splitext(out)[1][1:].lower() or "png"
    known = picture_formats()
    if kind not in known:
        raise InputError(f"cannot write {out}: no picture format '{kind}' (use one of {', '.join(sorted(known))})")
    return kind


def _save(fig, out: str) -> None:
    """Lay the figure out, write it exactly at `out` (matplotlib would append `.png` to a name without a suffix)
    and close it, whatever happens. A path the OS refuses is bad input naming `out`: one line and exit 2, never a
    traceback whose exit code reads "collision"."""
    import matplotlib.pyplot as plt  # loaded by the caller already (as there, not at import time)

    try:
        fig.tight_layout()
        kind = picture_format(out)
        parent = os.path.dirname(os.path.abspath(out))
        if not os.path.exists(parent):  # a file there: savefig says "Not a directory", not makedirs' "File exists"
            os.makedirs(parent)
        fig.savefig(out, dpi=90, format=kind)
    except OSError as exc:
        raise cannot_write(out, exc) from exc
    finally:
        plt.close(fig)


def plot_scenario(scenario, settings: WatchdogSettings, out: str, ladder: Sequence[float] = ()) -> str:
    """A scenario's picture (plot_judgement), titled with its name; with the speed advice over `ladder`."""
    return plot_judgement(scenario.robot, scenario.plan, scenario.obstacles, settings, out, scenario.name, ladder)


def plot_speed_advice(runs, out: str) -> str:
    """The demo's situation E: the executed clearance over time with the advice applied and without it (top), and
    the advised and applied speed scale (bottom). `runs`: name -> demo.ExecutedRun (t, clearance, factor, advice)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 7), sharex=True, height_ratios=[3, 2])
    colours = {"E_speed_advice": "tab:green", "E_without_advice": "tab:red"}
    for name, run in runs.items():
        least = float(run.clearance.min())
        top.plot(run.t, run.clearance, color=colours.get(name), label=f"{name.replace('_', ' ')}: least {least:+.3f} m")
        end = float(run.t[-1])
        if run.advice:
            times = [a[0] for a in run.advice] + [end]
            values = [a[1] for a in run.advice] + [run.advice[-1][1]]
            bottom.step(times, values, where="post", color=colours.get(name), linestyle="--", alpha=0.8,
                        label=f"advised (~/safe_speed_scale), {name.replace('_', ' ')}")
        bottom.step(run.t, run.factor, where="post", color=colours.get(name), linewidth=2, alpha=0.6,
                    label=f"applied (speed_scaling), {name.replace('_', ' ')}")
    top.axhline(0.0, color="black", linewidth=1.0)
    top.set_ylim(top=min(top.get_ylim()[1], 1.0))  # what matters is near contact
    top.axvline(0.0, color="grey", linewidth=0.5)
    top.set_ylabel("executed clearance to the person (m)\n(true distance; <= 0: contact)")
    top.set_title("E: a person crosses in front of the reaching UR5")
    top.legend(loc="best")
    bottom.axvline(0.0, color="grey", linewidth=0.5)
    bottom.set_ylim(-1.1, 1.1)
    bottom.set_xlabel("time (s) from the plan's start")
    bottom.set_ylabel("speed scale")
    bottom.legend(loc="lower right", fontsize="small")
    _save(fig, out)
    return out
