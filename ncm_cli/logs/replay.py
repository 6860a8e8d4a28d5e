"""``ncm replay``: summarise an episode log and render it as a PNG or a video."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from ncm_cli.episode.loop import EPISODE_METRIC_DEFAULTS
from ncm_cli.episode.metrics import longest_stall
from ncm_cli.errors import NcmError
from ncm_cli.logs.reader import EpisodeLog, read_log

BLOCKS = "▁▂▃▄▅▆▇█"
SPARK_WIDTH = 60
FRONTIERS_LISTED = 8
NO_STEP = "no step was logged"


def log_settings(cfg: DictConfig | None = None) -> DictConfig:
    """``cfg.log`` when the composed config has it, else the packaged ``conf/log/default.yaml``."""
    if cfg is not None and "log" in cfg:
        return cfg.log
    from ncm_cli.config import config_dir

    return OmegaConf.load(config_dir() / "log" / "default.yaml")


def sparkline(values, width: int = SPARK_WIDTH, low: float = 0.0, high: float = 1.0) -> str:
    """Unicode blocks, one per bin of ``values`` (the last value of each bin)."""
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return ""
    width = max(1, min(width, values.size))
    ends = np.ceil(np.arange(1, width + 1) * values.size / width).astype(np.int64) - 1
    picked = np.nan_to_num(values[ends], nan=low)
    scaled = np.clip((picked - low) / max(high - low, 1e-12), 0.0, 1.0)
    return "".join(BLOCKS[int(round(v * (len(BLOCKS) - 1)))] for v in scaled)


def final_numbers(log: EpisodeLog) -> tuple[int, float | None, str]:
    """(steps, coverage, where they came from): the end message, else the last metrics message."""
    if log.end is not None:
        return int(log.end["steps"]), float(log.end["coverage"]), "end message"
    if log.metrics:
        last = log.metrics[-1]
        return int(last["step"]), float(last["coverage"]), "last metrics message: the log has no end"
    return 0, None, NO_STEP


def end_explanation(log: EpisodeLog) -> str:
    if log.end is None:
        if log.truncated:
            return "unknown: the log is cut before the episode ended (the run was killed or crashed)"
        return "unknown: the episode stopped without an end message (it raised or was interrupted)"
    reason = str(log.end["done_reason"])
    left = log.end.get("frontiers_left", {})
    nodes = len(left.get("nodes") or [])
    cells = int(left.get("cells", 0))
    steps = int(log.end["steps"])
    config = (log.episode or {}).get("config", {})
    if reason == "complete":
        return "no reachable frontier left: the map is complete"
    if reason == "max_steps":
        return f"the step cap was reached at step {steps} with {nodes} frontier node(s) ({cells} cells) left"
    if reason == "stuck":
        stuck = config.get("episode", {}).get("stuck_steps")
        span = f"{stuck} steps" if stuck is not None else "too long"
        return f"no robot moved for {span} (every robot stuck) with {nodes} frontier node(s) ({cells} cells) left"
    return f"{reason} with {nodes} frontier node(s) left"


def stall_numbers(log: EpisodeLog) -> tuple[str | None, str | None]:
    """The episode's longest stall and its goal switches per plan, as text: from the end
    message's result row; for a log written before those columns (or without an end), the stall
    from the logged coverage messages, said so, and no switches."""
    result = (log.end or {}).get("result") or {}
    config = (log.episode or {}).get("config", {})
    gain_pt = float(config.get("episode", {}).get("stall_gain_pt", EPISODE_METRIC_DEFAULTS["stall_gain_pt"]))
    unit = f"steps gaining < {gain_pt:g} point of coverage"
    if "longest_stall_steps" in result:
        stall = f"{int(result['longest_stall_steps'])} {unit}"
    elif log.metrics:
        steps = [int(m["step"]) for m in log.metrics]
        curve = [float(m["coverage"]) for m in log.metrics]
        stall = f"{longest_stall(np.asarray(curve), gain_pt / 100.0, np.asarray(steps))} {unit} (from the logged coverage)"
    else:
        stall = None
    switches = None
    if "goal_switches" in result:
        switches = f"{float(result['goal_switches']):.2f} robots per plan moved off a goal they had not reached"
    return stall, switches


def summary_table(log: EpisodeLog) -> Table:
    table = Table.grid(padding=(0, 2))
    table.add_column(style="bold")
    table.add_column()
    scene = log.info("scene")
    source = scene.get("source") if isinstance(scene, dict) else log.info("scene_spec")
    table.add_row("scene", f"{log.scene_name}" + (f" ({source})" if source else ""))
    table.add_row("planner", str(log.info("planner", "?")))
    table.add_row("robots", str(log.info("robots", "?")))
    seed = log.info("seed")
    table.add_row("sim / seed", f"{log.info('sim', '?')} / {seed if seed not in (None, '') else '?'}")
    steps, coverage, source_of = final_numbers(log)
    if log.end is None:
        where = source_of if source_of == NO_STEP else f"from the {source_of}"
        table.add_row("steps", f"{steps}  [yellow]({where})[/]")
    else:
        table.add_row("steps", str(steps))
    table.add_row("coverage", "?" if coverage is None else f"{coverage:.1%} ({round(coverage, 5)})")
    if log.metrics:
        last = log.metrics[-1]
        table.add_row("explored", f"{float(last['explored_m2']):.1f} m2, {int(last['collisions'])} collision(s)")
    table.add_row("done", str(log.end["done_reason"]) if log.end is not None else "[yellow]not recorded[/]")
    curve = [float(m["coverage"]) for m in log.metrics]
    if curve:
        table.add_row("coverage/steps", f"[cyan]{sparkline(curve)}[/] 0..{steps}")
    table.add_row("why it ended", end_explanation(log))
    stall, switches = stall_numbers(log)
    if stall is not None:
        table.add_row("longest stall", stall)
    if switches is not None:
        table.add_row("goal switches", switches)
    if log.end is not None:
        left = log.end.get("frontiers_left", {})
        nodes_xy = left.get("nodes_xy") or []
        sizes = left.get("node_sizes") or []
        if nodes_xy:
            listed = ", ".join(
                f"({x:.1f}, {y:.1f})" + (f" x{sizes[k]}" if k < len(sizes) else "")
                for k, (x, y) in enumerate(nodes_xy[:FRONTIERS_LISTED])
            )
            more = f" and {len(nodes_xy) - FRONTIERS_LISTED} more" if len(nodes_xy) > FRONTIERS_LISTED else ""
            table.add_row("frontiers left", f"{len(nodes_xy)} node(s) at (x, y) m x cells: {listed}{more}")
    table.add_row("plans / maps", f"{len(log.plans)} planning cycle(s), {len(log.maps)} map(s) logged")
    return table


def replay_cli(
    path: Path,
    video: Path | None,
    png: Path | None,
    step: int | None,
    console: Console,
    cfg: DictConfig | None = None,
) -> EpisodeLog:
    """Print the summary of the log at ``path``; with ``png`` / ``video`` also render it."""
    path = Path(path)
    if step is not None and png is None:
        raise NcmError("--step picks the frame of --png; give --png too")
    if png is not None and Path(png).suffix.lower() != ".png":
        raise NcmError(f"--png must end in .png, got {Path(png).name!r}")
    if video is not None and Path(video).suffix.lower() not in (".mp4", ".gif"):
        raise NcmError(f"--video must end in .mp4 or .gif, got {Path(video).name!r}")
    log = read_log(path)
    settings = log_settings(cfg)

    size_mb = log.size_bytes / 1e6
    console.print(f"[bold]ncm replay[/]: {path} ({size_mb:.2f} MB)")
    if log.truncated:
        steps, _, _ = final_numbers(log)
        console.print(
            f"[yellow]truncated[/]: {log.problem or 'the file ends before its footer'}; "
            f"read {log.readable_bytes} of {log.size_bytes} bytes, replaying what is there (steps 0..{steps})"
        )
    elif log.end is None:
        console.print("[yellow]incomplete[/]: the file was closed without an end message")
    console.print(summary_table(log))

    if png is not None:
        last = log.last_step
        if step is not None and not 0 <= step <= last:
            raise NcmError(f"--step {step} is outside the logged steps 0..{last}")
        drawn = _render_png(log, Path(png), step, settings.render)
        what = "trajectory figure" if drawn >= last else "frame"
        console.print(f"wrote {png} ({what}, step {drawn})")
    if video is not None:
        from ncm_cli.logs.render import render_video

        progress = Progress(
            TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
            TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn(), console=console,
        )
        with progress:
            task = progress.add_task(f"rendering {Path(video).name}", total=None)
            frames = render_video(
                log, Path(video), settings.render,
                progress=lambda done, total: progress.update(task, completed=done, total=total),
            )
        console.print(f"wrote {video} ({frames} frames)")
    return log


def _render_png(log: EpisodeLog, out: Path, step: int | None, render_cfg) -> int:
    from ncm_cli.logs.render import render_png

    return render_png(log, out, step, render_cfg)
