"""Figures beside the tables: ``ncm eval`` (coverage against steps, mean steps per size bin),
``ncm generalize`` (steps against team size), ``ncm ablate`` (variants against the full model)
and ``ncm train`` (the training curve from metrics.csv).

matplotlib is imported inside the drawing functions, so ``import ncm_cli`` stays light, and only
its object-oriented API is used (``Figure`` rendered by Agg): no pyplot, no global backend or
figure state, the same PNG bytes for the same data. Settings come from ``plots`` in
conf/config.yaml.
"""

from __future__ import annotations

import math
import os
import zlib
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ncm_cli.experiments import runio
from ncm_cli.experiments.keys import bin_sort_key, job_key

COVERAGE_FIGURE = "coverage_vs_steps.png"
STEPS_FIGURE = "steps_per_bin.png"
GENERALIZE_FIGURE = "steps_vs_robots.png"
ABLATION_FIGURE = "ablation_steps.png"
TRAINING_FIGURE = "training_curve.png"
WARMSTART_FIGURE = "warmstart_curve.png"

# Labels the config gives no colour (ncm-<variant>, custom planners) draw from these, picked by a
# checksum of the label: the same label gets the same colour in every figure and every run.
FALLBACK_COLOURS = ["#ff7f0e", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#aec7e8", "#ffbb78", "#98df8a",
                    "#c5b0d5", "#c49c94", "#f7b6d2", "#dbdb8d", "#9edae5"]

# metrics.csv column -> panel title, y label and a factor to its unit; panels appear for the
# columns a run's metrics.csv has values in (older runs lack some).
TRAINING_PANELS = [
    ("episode_steps_mean", "Episode length", "steps (mean per update)", 1.0),
    ("coverage_mean", "Coverage at episode end", "coverage (%)", 100.0),
    ("complete_frac", "Episodes mapped completely", "episodes (%)", 100.0),
    ("return_mean", "Return", "return per episode (mean)", 1.0),
    ("pg_loss", "Policy loss", "PPO clipped surrogate loss", 1.0),
    ("v_loss", "Value loss", "critic loss", 1.0),
    ("entropy", "Policy entropy", "entropy (nats)", 1.0),
    ("approx_kl", "Approximate KL", "KL per update", 1.0),
]


@dataclass(frozen=True)
class PlotSettings:
    dpi: int
    band: tuple[float, float]  # percentiles over episodes drawn as the spread around a mean
    smooth_updates: int
    colors: dict

    @classmethod
    def from_cfg(cls, cfg=None) -> "PlotSettings":
        """``cfg.plots``; a config stored before that key existed (a resumed training run) uses
        the root config's block, so the numbers live in conf/ only."""
        from omegaconf import OmegaConf

        block = cfg.get("plots") if cfg is not None else None
        if block is None:
            import yaml

            from ncm_cli.config import config_dir

            block = (yaml.safe_load((config_dir() / "config.yaml").read_text(encoding="utf-8")) or {})["plots"]
        else:
            block = OmegaConf.to_container(block, resolve=True)
        low, high = (float(v) for v in block["band"])
        return cls(dpi=int(block["dpi"]), band=(low, high), smooth_updates=max(1, int(block["smooth_updates"])),
                   colors={str(k): str(v) for k, v in (block.get("colors") or {}).items()})

    def colour(self, label: str) -> str:
        if label in self.colors:
            return self.colors[label]
        return FALLBACK_COLOURS[zlib.crc32(label.encode("utf-8")) % len(FALLBACK_COLOURS)]

    def spread_words(self) -> str:
        low, high = self.band
        if (low, high) == (0.0, 100.0):
            return "min-max over episodes"
        return f"{low:g}-{high:g} percentile over episodes"

    def spread(self, values) -> tuple[float, float]:
        values = np.asarray(values, dtype=np.float64)
        return float(np.percentile(values, self.band[0])), float(np.percentile(values, self.band[1]))


def strict() -> bool:
    """Under pytest (its variable reaches the ``ncm`` subprocesses a test starts) a failing
    figure is a failing test, not a warning."""
    return "PYTEST_CURRENT_TEST" in os.environ


def draw_safely(what: str, draw: Callable[[], list[Path]], console=None) -> list[Path]:
    """``draw()`` -> the figures it wrote; on an error a warning and no figures: the result files
    are written before any figure, and a broken figure must not cost a finished sweep."""
    try:
        return list(draw())
    except Exception as exc:
        if strict():
            raise
        message = f"could not draw the {what} ({type(exc).__name__}: {exc}); the tables are complete"
        if console is not None:
            console.print(f"[yellow]warning[/]: {message}")
        else:
            import sys

            print(f"warning: {message}", file=sys.stderr)
        return []


def markdown_images(run_dir: Path, figures: list[tuple[str, Path]]) -> str:
    """Markdown image links, relative to ``run_dir`` (so the run dir can be moved or published)."""
    lines = [f"![{alt}]({Path(path).relative_to(run_dir).as_posix()})" for alt, path in figures]
    return "\n\n".join(lines) + "\n" if lines else ""


def _figure(width_in: float, height_in: float):
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), layout="constrained")


def _save(fig, path: Path, settings: PlotSettings) -> Path:
    """PNG written atomically; no 'Software' tag, so the bytes do not depend on the matplotlib release."""
    path = Path(path)
    runio.atomic_write(path, lambda handle: fig.savefig(handle, format="png", dpi=settings.dpi,
                                                          metadata={"Software": None}), binary=True)
    return path


def _setup_words(rows: list[dict]) -> str:
    """'3 robots, grid sim': what the episodes ran with, so a figure read alone says it."""
    robots = sorted({int(r["robots"]) for r in rows if r.get("robots") not in (None, "")})
    sims = sorted({str(r["sim"]) for r in rows if r.get("sim")})
    parts = []
    if robots:
        parts.append(f"{'/'.join(map(str, robots))} robots")
    if sims:
        parts.append(f"{'/'.join(sims)} sim")
    return ", ".join(parts)


def _bin_order(bins) -> list[str]:
    return sorted(set(bins), key=bin_sort_key)


def padded(curves: list[np.ndarray], length: int | None = None) -> np.ndarray:
    """Curves (one per episode) as rows of one array: an episode that ended early keeps its final
    coverage to the longest one's end (as the paper averages them)."""
    length = length if length is not None else max(len(c) for c in curves)
    out = np.zeros((len(curves), length), dtype=np.float64)
    for row, curve in zip(out, curves):
        curve = np.asarray(curve, dtype=np.float64)
        n = min(len(curve), length)
        row[:n] = curve[:n]
        row[n:] = curve[n - 1] if n else 0.0
    return out


def coverage_figure(rows: list[dict], curves: dict, path: Path, settings: PlotSettings) -> Path:
    """One panel per size bin: per planner the mean coverage against steps with its spread.
    ``curves``: job key (scene_spec, planner, seed) -> per-step coverage (0-1); rows without one
    (episodes run before curves were stored) are left out, and the figure says how many."""
    by_bin: dict = defaultdict(lambda: defaultdict(list))
    areas: dict = defaultdict(dict)
    missing = 0
    for row in rows:
        curve = curves.get(job_key(row))
        if curve is None or len(curve) == 0:
            missing += 1
            continue
        by_bin[str(row["size_bin"])][str(row["planner"])].append(curve)
        areas[str(row["size_bin"])][str(row.get("scene_spec") or row["scene"])] = float(row["area_m2"])
    bins = _bin_order(by_bin)
    fig = _figure(max(4.6, 4.0 * len(bins)), 3.6)
    axes = fig.subplots(1, max(1, len(bins)), sharey=True, squeeze=False)[0]
    if not bins:
        axes[0].text(0.5, 0.5, "no episode of this run has a stored coverage curve", ha="center", va="center",
                     transform=axes[0].transAxes)
        axes[0].set_axis_off()
    for ax, size_bin in zip(axes, bins):
        planners = by_bin[size_bin]
        length = max(len(c) for items in planners.values() for c in items)
        steps = np.arange(1, length + 1)
        for planner in sorted(planners):
            stack = padded(planners[planner], length) * 100.0
            colour = settings.colour(planner)
            low, high = np.percentile(stack, settings.band, axis=0)
            ax.fill_between(steps, low, high, color=colour, alpha=0.2, linewidth=0)
            ax.plot(steps, stack.mean(axis=0), color=colour, linewidth=1.8, label=f"{planner} ({len(stack)} episodes)")
        scene_areas = list(areas[size_bin].values())
        ax.set_title(f"{size_bin}: {len(scene_areas)} scene(s), mean {np.mean(scene_areas):.0f} m²", fontsize=10)
        ax.set_xlabel("step")
        ax.set_xlim(0, length)
        ax.set_ylim(0, 100)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    axes[0].set_ylabel("coverage (% of open area)")
    setup = _setup_words(rows)
    title = f"Coverage against steps{f' ({setup})' if setup else ''}; line: mean, band: {settings.spread_words()}"
    if missing:
        title += f"\n{missing} episode(s) left out: run before coverage curves were stored"
    fig.suptitle(title, fontsize=11)
    return _save(fig, path, settings)


def _grouped_bars(ax, groups: list, planners: list[str], values: dict, settings: PlotSettings) -> bool:
    """``values[(group, planner)]`` -> (steps per episode, complete per episode): bars of the mean
    with the spread as an error bar, the mean written above, and k/n when not all completed
    (returns whether any bar got one)."""
    width = 0.8 / max(1, len(planners))
    top = 0.0
    labelled: set[str] = set()
    incomplete = False
    for j, planner in enumerate(planners):
        for i, group in enumerate(groups):
            if (group, planner) not in values:
                continue
            steps, complete = values[(group, planner)]
            x = i + (j - (len(planners) - 1) / 2) * width
            mean = float(np.mean(steps))
            low, high = settings.spread(steps)
            ax.bar(x, mean, width * 0.92, color=settings.colour(planner), label=None if planner in labelled else planner)
            labelled.add(planner)
            # The bar is the mean and the whisker the spread; a percentile band need not contain the
            # mean, so the whisker is drawn from its own ends rather than as +- around the bar.
            ax.errorbar(x, (low + high) / 2, yerr=[[(high - low) / 2]], fmt="none", ecolor="black",
                        elinewidth=1, capsize=3)
            note = f"{mean:.1f}"  # as summary.md writes it
            if sum(complete) < len(complete):
                note += f"\n{sum(complete)}/{len(complete)} done"
                incomplete = True
            ax.annotate(note, (x, max(mean, high)), xytext=(0, 2), textcoords="offset points", ha="center",
                        va="bottom", fontsize=7)
            top = max(top, mean, high)
    ax.set_xticks(range(len(groups)), [str(g) for g in groups])
    ax.set_ylim(0, top * 1.18 if top > 0 else 1)
    ax.grid(True, axis="y", alpha=0.3)
    ax.set_axisbelow(True)
    return incomplete


def steps_figure(rows: list[dict], path: Path, settings: PlotSettings) -> Path:
    """Mean steps per size bin and planner as grouped bars."""
    values: dict = defaultdict(lambda: ([], []))
    for row in rows:
        steps, complete = values[(str(row["size_bin"]), str(row["planner"]))]
        steps.append(float(row["steps"]))
        complete.append(row["done_reason"] == "complete")
    bins = _bin_order(b for b, _ in values)
    planners = sorted({p for _, p in values})
    fig = _figure(max(6.0, 1.0 + len(bins) * (0.5 + 0.45 * len(planners))), 3.8)
    ax = fig.subplots()
    incomplete = _grouped_bars(ax, bins, planners, dict(values), settings)
    ax.set_xlabel("size bin")
    ax.set_ylabel("steps (mean per episode)")
    setup = _setup_words(rows)
    fig.suptitle(f"Steps to finish per size bin{f' ({setup})' if setup else ''}", fontsize=11)
    note = f"error bar: {settings.spread_words()}"
    if incomplete:
        note += ("; 'k/n done': k of n episodes mapped everything\n"
                 "(the others stopped at the step cap or stuck, so their steps understate)")
    ax.set_title(note, fontsize=8)
    ax.legend(fontsize=8, loc="upper left")
    return _save(fig, path, settings)


def eval_figures(rows: list[dict], curves: dict, run_dir: Path, settings: PlotSettings) -> list[tuple[str, Path]]:
    """The figures of an eval run dir, as (alt text, path)."""
    run_dir = Path(run_dir)
    return [
        ("coverage against steps per planner and size bin", coverage_figure(rows, curves, run_dir / COVERAGE_FIGURE, settings)),
        ("mean steps per planner and size bin", steps_figure(rows, run_dir / STEPS_FIGURE, settings)),
    ]


def generalize_figure(rows: list[dict], path: Path, settings: PlotSettings) -> Path:
    """Mean steps against team size, one line per planner, with the spread as a band."""
    by_planner: dict = defaultdict(lambda: defaultdict(list))
    for row in rows:
        by_planner[str(row["planner"])][int(row["robots"])].append(float(row["steps"]))
    fig = _figure(5.2, 3.6)
    ax = fig.subplots()
    counts = sorted({n for per in by_planner.values() for n in per})
    for planner in sorted(by_planner):
        robots = sorted(by_planner[planner])
        means = [float(np.mean(by_planner[planner][n])) for n in robots]
        spreads = np.array([settings.spread(by_planner[planner][n]) for n in robots])
        colour = settings.colour(planner)
        ax.fill_between(robots, spreads[:, 0], spreads[:, 1], color=colour, alpha=0.2, linewidth=0)
        ax.plot(robots, means, color=colour, marker="o", linewidth=1.8, label=planner)
    ax.set_xticks(counts)
    ax.set_xlabel("robots in the team")
    ax.set_ylabel("steps (mean per episode)")
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.3)
    ax.set_title(f"Steps to finish against team size\n(band: {settings.spread_words()})", fontsize=10)
    ax.legend(fontsize=8)
    return _save(fig, path, settings)


def ablation_figure(table: list[dict], rows: list[dict], skipped: list[str], path: Path,
                    settings: PlotSettings) -> Path:
    """A bar of mean steps per variant that ran (``ablation_table``'s rows), its change against
    the full model (and the paper's) written above it; skipped variants named below."""
    steps: dict = defaultdict(list)
    for row in rows:
        steps[str(row["planner"])].append(float(row["steps"]))
    fig = _figure(max(6.4, 1.4 + 1.3 * len(table)), 4.0)
    ax = fig.subplots()
    top = 0.0
    full = next((r for r in table if r["planner"] == "ncm"), None)
    for i, entry in enumerate(table):
        low, high = settings.spread(steps[entry["planner"]])
        ax.bar(i, entry["steps"], 0.7, color=settings.colour(entry["planner"]))
        ax.errorbar(i, (low + high) / 2, yerr=[[(high - low) / 2]], fmt="none", ecolor="black", elinewidth=1, capsize=3)
        if entry is full:
            note = f"{entry['steps']:.1f}\n(full)"
        else:
            change, paper = entry["steps_change_pct_vs_full"], entry["paper_steps_change_pct_vs_full"]
            note = f"{entry['steps']:.1f}\n{'' if change is None else f'{change:+.1f}% vs full'}"
            if paper is not None:
                note += f"\npaper {paper:+.1f}%"
        ax.annotate(note, (i, max(entry["steps"], high)), xytext=(0, 2), textcoords="offset points", ha="center",
                    va="bottom", fontsize=7)
        top = max(top, entry["steps"], high)
    if full is not None:
        ax.axhline(full["steps"], color=settings.colour("ncm"), linestyle="--", linewidth=1, alpha=0.8)
    ax.set_xticks(range(len(table)), [r["variant"] for r in table])
    ax.set_ylim(0, top * 1.3 if top > 0 else 1)
    ax.set_ylabel("steps (mean per episode)")
    ax.grid(True, axis="y", alpha=0.3)
    ax.set_axisbelow(True)
    fig.suptitle("Ablations of the learned planner: mean steps against the full model", fontsize=11)
    ax.set_title(f"dashed: the full model; error bar: {settings.spread_words()}; "
                 "'paper': the paper's change on MP3D", fontsize=8)
    ax.set_xlabel("variant")
    if skipped:
        names = ", ".join(line.split(":", 1)[0] for line in skipped)
        # The reader of the figure alone must see that a variant is missing, not that it tied.
        fig.supxlabel(f"not run (no model trained with their settings): {names}", fontsize=8)
    return _save(fig, path, settings)


def _number(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def training_figure(rows: list[dict], path: Path, settings: PlotSettings, title: str = "Training curve") -> Path:
    """``metrics.csv`` rows (as read back, strings, or as the trainer holds them): one panel per
    metric column that has values, the raw value per update and a trailing mean."""
    updates = np.array([_number(r.get("update")) for r in rows])
    panels = []
    for column, name, unit, factor in TRAINING_PANELS:
        values = np.array([_number(r.get(column)) for r in rows]) * factor
        if np.isfinite(values).any():
            panels.append((name, unit, values))
    ncols = min(4, max(1, len(panels)))
    nrows = max(1, math.ceil(len(panels) / ncols))
    fig = _figure(3.3 * ncols, 2.6 * nrows + 0.4)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    from matplotlib.ticker import MaxNLocator

    window = settings.smooth_updates
    for ax, (name, unit, values) in zip(axes, panels):
        ok = np.isfinite(values) & np.isfinite(updates)
        x, y = updates[ok], values[ok]
        ax.plot(x, y, color="#1f77b4", alpha=0.35 if len(y) > window else 1.0, linewidth=1,
                marker="o" if len(y) < 3 else None, markersize=3)
        if len(y) > window:
            kernel = np.ones(window) / window
            ax.plot(x[window - 1:], np.convolve(y, kernel, mode="valid"), color="#1f77b4", linewidth=1.8,
                    label=f"mean of last {window}")
            ax.legend(fontsize=7)
        ax.set_title(name, fontsize=10)
        ax.set_ylabel(unit, fontsize=8)
        if unit.endswith("(%)") and len(y) and np.ptp(y) < 1e-9:
            ax.set_ylim(min(0.0, float(y.min())), 105.0)  # a flat share: show it against the full scale
        ax.set_xlabel("PPO update", fontsize=8)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
    for ax in axes[len(panels):]:
        ax.set_axis_off()
    env_steps = [_number(r.get("env_steps")) for r in rows]
    last = f", {env_steps[-1]:,.0f} env steps" if env_steps and math.isfinite(env_steps[-1]) else ""
    fig.suptitle(f"{title}: {len(rows)} update(s){last}", fontsize=11)
    return _save(fig, path, settings)


def training_curve(run_dir: Path, rows: list[dict], cfg=None, console=None) -> list[Path]:
    """``<run dir>/training_curve.png`` from the metric rows so far (the trainer calls it at each
    checkpoint, so the figure matches what a resume would continue from)."""
    run_dir = Path(run_dir)
    return draw_safely("training curve", lambda: [training_figure(
        rows, run_dir / TRAINING_FIGURE, PlotSettings.from_cfg(cfg), title=f"Training curve of {run_dir.name}")], console)


def warmstart_figure(rows: list[dict], path: Path, settings: PlotSettings, title: str = "Warm start",
                     teacher_label: str = "teacher") -> Path:
    """``warmstart.csv`` rows: per DAgger iteration, the teacher's and the student's mean steps on
    the same scenes (the curve to watch: imitation works when they meet), the student's agreement
    with the teacher's goals and the label loss. The two drivers take their planners' colours
    (``teacher_label``, e.g. ``coscan``, and ``ncm``), as in the eval figures."""
    from matplotlib.ticker import MaxNLocator

    iterations = np.array([_number(r.get("iteration")) for r in rows])
    teacher = np.array([_number(r.get("teacher_steps_mean")) for r in rows])
    student = np.array([_number(r.get("student_steps_mean")) for r in rows])
    agreement = np.array([_number(r.get("agreement")) for r in rows]) * 100.0
    loss = np.array([_number(r.get("label_loss")) for r in rows])
    fig = _figure(3.3 * 3, 2.9)
    axes = fig.subplots(1, 3, squeeze=False).ravel()
    marker = "o" if len(rows) < 30 else None  # warm starts run a handful of iterations: mark each
    student_colour = settings.colour("ncm")
    axes[0].plot(iterations, teacher, color=settings.colour(teacher_label), marker=marker, markersize=3,
                 label=f"{teacher_label} (teacher) drives")
    axes[0].plot(iterations, student, color=student_colour, marker=marker, markersize=3, label="student drives")
    axes[0].legend(fontsize=7)
    panels = [("Episode length, same scenes", "steps (mean per iteration)"),
              ("Agreement with the teacher", "student's goal = teacher's (%)"),
              ("Label loss", "-log p(teacher's goal)")]
    axes[1].plot(iterations, agreement, color=student_colour, marker=marker, markersize=3)
    axes[1].set_ylim(0.0, 100.0)
    axes[2].plot(iterations, loss, color=student_colour, marker=marker, markersize=3)
    for ax, (name, unit) in zip(axes, panels):
        ax.set_title(name, fontsize=10)
        ax.set_ylabel(unit, fontsize=8)
        ax.set_xlabel("DAgger iteration", fontsize=8)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
    fig.suptitle(f"{title}: {len(rows)} iteration(s)", fontsize=11)
    return _save(fig, path, settings)


def warmstart_curve(run_dir: Path, rows: list[dict], cfg=None, console=None, teacher: str | None = None) -> list[Path]:
    """``<run dir>/warmstart_curve.png`` from the warm-start rows so far (the trainer calls it
    after each iteration's checkpoint). ``teacher``: the teacher planner's name; None reads it
    from the run's ``config.yaml``."""
    run_dir = Path(run_dir)
    if teacher is None:
        teacher = _run_teacher(run_dir)
    return draw_safely("warm-start curve", lambda: [warmstart_figure(
        rows, run_dir / WARMSTART_FIGURE, PlotSettings.from_cfg(cfg), title=f"Warm start of {run_dir.name}",
        teacher_label=teacher)], console)


def _run_teacher(run_dir: Path) -> str:
    """``train.warmstart`` of the run's stored config ("teacher" when it cannot be read: a bare
    ``warmstart.csv`` still draws)."""
    import yaml

    try:
        stored = yaml.safe_load((run_dir / "config.yaml").read_text(encoding="utf-8")) or {}
        return str(stored["train"]["warmstart"] or "teacher")
    except (OSError, KeyError, TypeError, yaml.YAMLError):
        return "teacher"
