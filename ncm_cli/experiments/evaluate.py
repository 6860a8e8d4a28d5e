"""``ncm eval``: every (scene, seed, planner) of a sweep, in parallel workers, resumable."""

from __future__ import annotations

import hashlib
import re
import shlex
import tempfile
from collections import defaultdict
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from ncm_cli import stop
from ncm_cli.config import to_yaml
from ncm_cli.errors import NcmError, RunAborted
from ncm_cli.experiments import executors, runio
from ncm_cli.experiments.host import environment_line, host_label
from ncm_cli.experiments.keys import bin_sort_key, job_key
from ncm_cli.planners.registry import planner_label

EPISODE_COLUMNS = [
    "scene", "area_m2", "size_bin", "planner", "robots", "seed", "sim", "steps", "coverage", "done_reason",
    "plan_ms_mean", "plan_ms_p95", "path_length_m", "collisions", "wall_s",
    "steps_to_90", "steps_to_95", "overlap_ratio", "explored_m2", "plans", "longest_stall_steps", "goal_switches",
    "scene_spec", "host",
]
CURVES_DIR = "curves"  # <run dir>/curves/<scene>_<planner>_s<seed>.npy: coverage (0-1) after each step
CURVE_KEY = "coverage_curve"  # the per-step curve travels from a worker beside its row, not in episodes.csv
LOG_KEY = "episode_log"  # (path under the run dir, bytes) of the MCAP log, from a worker that cannot write the run dir


def _episode_job(cfg_container: dict, scene_spec: str, seed: int, run_dir: str | None, local_files: bool = True) -> dict:
    """One episode's row. ``local_files``: the worker shares this machine's disk and writes its
    log into ``run_dir`` as the episode runs; otherwise (a Ray node may be another machine) it
    logs to a file of its own and returns the bytes, for the driver to write."""
    from ncm_cli.episode import run_episode
    from ncm_cli.logs import episode_log_path, run_logged_episode

    cfg = OmegaConf.create(cfg_container)
    log = None
    if run_dir is not None and cfg.log.mcap and local_files:
        log_path = episode_log_path(Path(run_dir), scene_spec, planner_label(cfg.planner), seed)
        result = run_logged_episode(cfg, scene_spec, seed, log_path)
    elif run_dir is not None and cfg.log.mcap:
        with tempfile.TemporaryDirectory(prefix="ncm-episode-") as scratch:
            log_path = episode_log_path(Path(scratch), scene_spec, planner_label(cfg.planner), seed)
            result = run_logged_episode(cfg, scene_spec, seed, log_path)
            log = (log_path.relative_to(scratch).as_posix(), log_path.read_bytes())
    else:
        result = run_episode(cfg, scene_spec, seed)
    row = result.row()
    row["scene_spec"] = scene_spec
    row["host"] = host_label()  # the worker's: a resumed run may span machines
    row[CURVE_KEY] = np.asarray(result.coverage_curve, dtype=np.float32)
    if log is not None:
        row[LOG_KEY] = log
    return row


def curve_path(run_dir: Path, scene_spec: str, planner: str, seed: int) -> Path:
    """The file of one job's coverage curve. A scene given as a file is named by its stem plus a
    hash of the whole spec: two maps called ``office.yaml`` in different folders must not share one."""
    spec = str(scene_spec)
    if "/" in spec or Path(spec).suffix:
        stem = f"{Path(spec).stem}-{hashlib.sha1(spec.encode('utf-8')).hexdigest()[:8]}"
    else:
        stem = spec
    safe = re.sub(r"[^A-Za-z0-9._-]+", "-", stem).strip("-") or "scene"
    return Path(run_dir) / CURVES_DIR / f"{safe}_{planner}_s{int(seed)}.npy"


def save_curve(run_dir: Path, row: dict, curve: np.ndarray) -> None:
    scene_spec, planner, seed = job_key(row)
    path = curve_path(run_dir, scene_spec, planner, seed)
    runio.atomic_write(path, lambda handle: np.save(handle, np.asarray(curve, dtype=np.float32)), binary=True)


def load_curves(run_dir: Path, rows: list[dict]) -> dict:
    """job key -> coverage curve, for the rows whose curve file exists (a run begun before
    curves were stored has none for its early episodes)."""
    out = {}
    for row in rows:
        key = job_key(row)
        path = curve_path(run_dir, *key)
        if path.is_file():
            out[key] = np.load(path, allow_pickle=False)
    return out


LABEL_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9.+-]*")


def check_sweep(configs: list[DictConfig]) -> list[str]:
    """The scene specs of a sweep, after failing fast (before any worker starts or any file is
    written) on a scene that cannot load or cannot hold the team, a planner that cannot be built (e.g. a missing model),
    and planner labels that clash or cannot name a log file."""
    from ncm_cli.episode import check_episode_config, check_starts
    from ncm_cli.planners import make_planner
    from ncm_cli.scene import load_scene, resolve_scene_set

    base = configs[0]
    labels = [planner_label(c.planner) for c in configs]
    for label in labels:
        if not LABEL_PATTERN.fullmatch(label):
            raise NcmError(f"planner label {label!r} must be letters, digits, '.', '+' or '-' (it names log files)")
    if len(set(labels)) != len(labels):
        raise NcmError(f"two planners of one sweep share the label {labels!r}; give them distinct planner.label values")
    scene_specs = resolve_scene_set(str(base.scenes if base.scenes else base.scene))
    for spec in scene_specs:
        check_starts(load_scene(spec, base), base, int(base.seed))
    for cfg in configs:
        check_episode_config(cfg)
        make_planner(cfg.planner)
    return scene_specs


def run_eval(configs: list[DictConfig], overrides: list[str], run_dir: Path | None, resuming: bool,
             command: str = "eval", resume_hint: str | None = None) -> Path:
    """Run the sweep of ``configs`` (one per planner label) and write the run directory.

    ``command`` names the run in its run.yaml (``ncm <command> resume=<dir>`` continues it) and
    in the messages (``resume_hint``: another command line to print for resuming); ``ncm ablate``
    and ``ncm generalize`` run their sweeps through here."""
    console = Console(stderr=True)
    base = configs[0]
    run_dir = Path(run_dir) if run_dir is not None else (
        Path(base.out) if base.out else runio.default_run_dir(command)
    )
    scene_specs = check_sweep(configs)
    labels = [planner_label(c.planner) for c in configs]  # check_sweep made sure they are distinct
    seeds = [int(base.seed) + k for k in range(int(base.episodes))]

    rows: list[dict] = []
    episodes_csv = run_dir / "episodes.csv"
    if resuming and episodes_csv.is_file():
        rows = runio.read_csv(episodes_csv)
    done = {job_key(r) for r in rows}
    jobs = [
        (cfg, spec, seed)
        for cfg, label in zip(configs, labels)
        for spec in scene_specs
        for seed in seeds
        if (spec, label, seed) not in done
    ]
    # Opened before anything is written: a missing Ray or an unreachable cluster is bad input
    # that leaves no run directory behind.
    executor = executors.open_executor(base.executor, min(int(base.jobs), len(jobs))) if jobs else None
    try:
        if not resuming:
            runio.save_run_spec(run_dir, command, overrides, {"planners": labels})
            runio.atomic_write_text(run_dir / "config.yaml", "\n---\n".join(to_yaml(c) for c in configs))
        # One line per start and resume: a rerun on another machine or release can differ (host.py).
        runio.append_text(run_dir / runio.ENVIRONMENT_FILE, environment_line(shlex.join(runio.COMMAND_LINE) or f"ncm {command}"))
        total = len(jobs) + len(done)
        on = f" on {executor.description}" if executor is not None and executor.description else ""
        console.print(
            f"[bold]ncm {command}[/]: {len(scene_specs)} scene(s) x {len(seeds)} seed(s) x {len(configs)} planner(s) "
            f"= {total} episodes ({len(done)} already done){on} -> {run_dir}"
        )
        _run_jobs(executor, jobs, rows, run_dir, episodes_csv, total, len(done), console,
                  resume_hint or f"ncm {command} resume={run_dir}")
    except BaseException:
        if executor is not None:
            executor.close(now=True)  # drop queued episodes, end running ones: finished rows are on disk
        raise
    if executor is not None:
        executor.close()

    summary = summarise(rows)
    runio.write_json(run_dir / "summary.json", summary)
    runio.atomic_write_text(run_dir / "summary.md", summary_markdown(summary))
    figures = write_figures(run_dir, rows, base, console)
    if figures:
        runio.atomic_write_text(run_dir / "summary.md", summary_markdown(summary, run_dir, figures, rows))
    Console(width=max(Console().width, 110)).print(summary_table(summary, f"ncm {command}: mean over episodes"))
    drawn = "".join(f", {path}" for _, path in figures)
    console.print(f"wrote {episodes_csv}, {run_dir / 'summary.md'}, {run_dir / 'summary.json'}{drawn}")
    return run_dir


def _run_jobs(executor, jobs: list, rows: list[dict], run_dir: Path, episodes_csv: Path, total: int, done: int,
              console: Console, hint: str) -> None:
    """Run ``jobs`` [(cfg, scene spec, seed)] on ``executor``, appending each row to ``rows`` and
    writing episodes.csv as each ends: an interrupted run keeps every finished episode."""

    def record(row: dict) -> None:
        # The log and the curve first: every row in episodes.csv then has both (but for rows of
        # runs begun before curves were stored), and resume keeps them.
        if LOG_KEY in row:
            relative, data = row.pop(LOG_KEY)
            runio.atomic_write(run_dir / relative, lambda handle: handle.write(data), binary=True)
        save_curve(run_dir, row, row.pop(CURVE_KEY))
        rows.append(row)
        runio.write_csv(episodes_csv, rows, EPISODE_COLUMNS)

    try:
        with _progress(console) as progress:
            task = progress.add_task("episodes", total=total, completed=done)
            if not jobs:
                return
            # One container per config, shared by its jobs: Ray sends each config once.
            containers = {id(cfg): OmegaConf.to_container(cfg, resolve=True) for cfg, _, _ in jobs}
            args = [(containers[id(cfg)], spec, seed, str(run_dir), executor.local_files) for cfg, spec, seed in jobs]

            def started(index: int) -> None:
                cfg, spec, seed = jobs[index]
                progress.update(task, description=f"{planner_label(cfg.planner)} {Path(spec).name} s{seed}")

            for _, row in executor.imap_unordered(_episode_job, args, on_start=started):
                record(row)
                progress.advance(task)
    except BrokenProcessPool as exc:
        died = (f"an episode's Ray worker was lost ({exc.what})" if isinstance(exc, executors.WorkerLost)
                else "an episode worker process died (killed, or out of memory?)")
        raise RunAborted(f"{died}; {len(rows)} episode(s) kept: resume with `{hint}`") from None
    except BaseException as exc:
        if not stop.is_interrupt(exc):
            raise
        console.print(f"interrupted: {len(rows)} episode(s) kept; resume with `{hint}`")
        raise KeyboardInterrupt from exc


def write_figures(run_dir: Path, rows: list[dict], cfg: DictConfig, console=None) -> list[tuple[str, Path]]:
    """The eval figures of ``run_dir`` (after its tables: a figure that fails costs only itself)."""
    from ncm_cli.experiments import plots

    figures: list[tuple[str, Path]] = []

    def draw():
        figures.extend(plots.eval_figures(rows, load_curves(run_dir, rows), run_dir, plots.PlotSettings.from_cfg(cfg)))
        return [path for _, path in figures]

    plots.draw_safely("eval figures", draw, console)
    return figures


def _progress(console: Console) -> Progress:
    return Progress(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
        console=console,
    )


def _column(rows: list[dict], name: str) -> list[float] | None:
    """The rows' values of ``name``; None if there are none or any row predates the column."""
    values = [r.get(name) for r in rows]
    return None if not values or any(v in (None, "") for v in values) else [float(v) for v in values]


def stall_max(rows: list[dict]) -> int | None:
    """The longest ``longest_stall_steps`` of the rows (None: a row predates the column)."""
    values = _column(rows, "longest_stall_steps")
    return None if values is None else int(max(values))


def mean_goal_switches(rows: list[dict]) -> float | None:
    values = _column(rows, "goal_switches")
    return None if values is None else float(np.mean(values))


def group_means(rows: list[dict], key) -> dict:
    """``key(row)`` -> mean coverage %, mean steps, complete count and mean plan ms of its rows."""
    groups: dict = defaultdict(list)
    for row in rows:
        groups[key(row)].append(row)
    return {
        k: {
            "episodes": len(items),
            "coverage_pct": float(np.mean([float(r["coverage"]) for r in items]) * 100.0),
            "steps": float(np.mean([float(r["steps"]) for r in items])),
            "complete": int(sum(r["done_reason"] == "complete" for r in items)),
            "plan_ms": float(np.mean([float(r["plan_ms_mean"]) for r in items])),
            "stall_max": stall_max(items),
            "goal_switches": mean_goal_switches(items),
        }
        for k, items in groups.items()
    }


def compare_within(means: dict, group_name: str, order=None) -> list[dict]:
    """Rows of ``means`` {(group, planner): entry}, groups in ``order`` and planners by name, each
    with its % change in steps against the best other planner of its group."""
    table = []
    for group in sorted({g for g, _ in means}, key=order):
        planners = sorted(p for g, p in means if g == group)
        for planner in planners:
            entry = means[(group, planner)]
            others = [means[(group, p)]["steps"] for p in planners if p != planner]
            best_other = min(others) if others else None
            change = (entry["steps"] - best_other) / best_other * 100.0 if best_other else None
            table.append({group_name: group, "planner": planner, **entry, "steps_change_pct_vs_best_other": change})
    return table


def summarise(rows: list[dict]) -> dict:
    """One row per (size bin, planner): mean coverage %, mean steps and the % change in steps
    against the best other planner of the run in that bin (the layout of the paper's tables);
    and the same means per (scene, planner) under ``scenes``."""
    means = group_means(rows, lambda r: (str(r["size_bin"]), str(r["planner"])))
    table = compare_within(means, "size_bin", bin_sort_key)
    names = {str(r.get("scene_spec") or r["scene"]): str(r["scene"]) for r in rows}
    per_scene = group_means(rows, lambda r: (str(r.get("scene_spec") or r["scene"]), str(r["size_bin"]), str(r["planner"])))
    scenes = [
        {"scene": names[spec], "scene_spec": spec, "size_bin": size_bin, "planner": planner, **entry}
        for (spec, size_bin, planner), entry in sorted(per_scene.items(), key=lambda kv: (_natural(kv[0][0]), kv[0][2]))
    ]
    overall = compare_within({("all", p): e for p, e in group_means(rows, lambda r: str(r["planner"])).items()}, "scope")
    return {"rows": table, "overall": [{k: v for k, v in r.items() if k != "scope"} for r in overall],
            "scenes": scenes, "episodes": len(rows)}


def _natural(text: str) -> list:
    """Sort key that puts procedural:small:2 before procedural:small:10."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", text)]


def summary_markdown(summary: dict, run_dir: Path | None = None, figures: list | None = None,
                     rows: list[dict] | None = None) -> str:
    """The tables; with ``figures`` ((alt text, path) under ``run_dir``) the figures above them."""
    lines = []
    if figures:
        from ncm_cli.experiments.plots import markdown_images

        lines += [markdown_images(run_dir, figures).rstrip("\n"), ""]
        without = sum(1 for r in rows or [] if not curve_path(run_dir, *job_key(r)).is_file())
        if without:
            lines += [f"The coverage figure leaves out {without} episode(s) run before coverage curves "
                      f"were stored ({CURVES_DIR}/); the tables include them.", ""]
    lines += [
        "| size bin | planner | episodes | complete | coverage % | steps | change vs best other | plan ms "
        "| longest stall | goal switches per plan |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in summary["rows"]:
        change = "" if r["steps_change_pct_vs_best_other"] is None else f"{r['steps_change_pct_vs_best_other']:+.1f}%"
        lines.append(
            f"| {r['size_bin']} | {r['planner']} | {r['episodes']} | {r['complete']} | {r['coverage_pct']:.1f} "
            f"| {r['steps']:.1f} | {change} | {r['plan_ms']:.1f} | {_stall_text(r)} |"
        )
    if summary.get("overall"):
        lines += ["", "Over all scenes of the run (mean over every episode, so larger scenes weigh more):", "",
                  "| planner | episodes | complete | coverage % | steps | change vs best other | plan ms "
                  "| longest stall | goal switches per plan |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in summary["overall"]:
            change = "" if r["steps_change_pct_vs_best_other"] is None else f"{r['steps_change_pct_vs_best_other']:+.1f}%"
            lines.append(f"| {r['planner']} | {r['episodes']} | {r['complete']} | {r['coverage_pct']:.1f} "
                         f"| {r['steps']:.1f} | {change} | {r['plan_ms']:.1f} | {_stall_text(r)} |")
    lines += [
        "",
        "Per scene:",
        "",
        "| scene | size bin | planner | episodes | complete | coverage % | steps | longest stall | goal switches per plan |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in summary.get("scenes", []):
        lines.append(
            f"| {r['scene']} | {r['size_bin']} | {r['planner']} | {r['episodes']} | {r['complete']} "
            f"| {r['coverage_pct']:.1f} | {r['steps']:.1f} | {_stall_text(r)} |"
        )
    return "\n".join(lines) + "\n"


def _stall_cells(entry: dict) -> tuple[str, str]:
    """The longest stall (steps, the most of any episode) and the mean goal switches per plan;
    blanks for episodes run before the columns existed."""
    stall = "" if entry.get("stall_max") is None else str(entry["stall_max"])
    switches = "" if entry.get("goal_switches") is None else f"{entry['goal_switches']:.2f}"
    return stall, switches


def _stall_text(entry: dict) -> str:
    return " | ".join(_stall_cells(entry))


def summary_table(summary: dict, title: str = "ncm eval: mean over episodes") -> Table:
    table = Table(title=title)
    for column in ("size bin", "planner", "episodes", "complete", "coverage %", "steps", "vs best other", "plan ms",
                   "longest stall", "switches"):
        table.add_column(column, justify="left" if column in ("size bin", "planner") else "right")
    for r in summary["rows"]:
        change = "" if r["steps_change_pct_vs_best_other"] is None else f"{r['steps_change_pct_vs_best_other']:+.1f}%"
        table.add_row(
            r["size_bin"], r["planner"], str(r["episodes"]), str(r["complete"]), f"{r['coverage_pct']:.1f}",
            f"{r['steps']:.1f}", change, f"{r['plan_ms']:.1f}", *_stall_cells(r),
        )
    return table


def split_sweep(overrides: list[str], key: str) -> tuple[list[str], list[str]]:
    """Pull ``key=a,b,c`` out of the overrides: eval runs one config per value (not a Hydra multirun)."""
    values: list[str] = []
    rest: list[str] = []
    for item in overrides:
        if item.startswith(f"{key}="):
            values = [v.strip() for v in item.split("=", 1)[1].split(",") if v.strip()]
            if not values:
                raise NcmError(f"{key}= needs at least one value")
        else:
            rest.append(item)
    return values, rest
