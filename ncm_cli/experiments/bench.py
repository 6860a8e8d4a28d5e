"""``ncm bench``: the speed figures the README quotes.

- ``bench sim``: simulator robot-steps per second per backend (random actions, depth included).
- ``bench episode``: the whole loop (sim + mapping + planning) in robot-steps per second per
  backend, and the global planning time of every classical planner; ``--profile x.prof`` runs
  it under cProfile. ``--robots N`` (other than
  ``bench.robots``): the loop with a team of N on the grid backend and a scene sized for it
  (``bench_team``), as a ``robots_N`` record.
- ``bench stages`` (``ncm_cli/experiments/bench_stages.py``): one call of frontier extraction,
  the local planner, the mapper and scene loading / start placement, each against its target.

Every result carries a ``host`` record (CPU, vector unit, cores, torch's kernel level): the same
code has given figures a third apart here on different days, so a figure means little without it.
"""

from __future__ import annotations

import json
import sys

from omegaconf import DictConfig
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from ncm_cli.config import with_group, with_values
from ncm_cli.experiments.host import host_record


def bench_sim_cli(cfg: DictConfig, steps: int | None, as_json: bool) -> dict:
    from ncm_cli.scene import load_scene
    from ncm_cli.sim.bench import bench_sim

    steps = int(steps or cfg.bench.steps)
    scenes = [load_scene(str(spec), cfg) for spec in cfg.bench.sim_scenes]
    cfg = with_values(cfg, robots=int(cfg.bench.robots))
    result = bench_sim(cfg, scenes, steps)
    _emit(result, as_json, "ncm bench sim: robot-steps per second (3 robots, depth images)")
    return result


def bench_episode_cli(cfg: DictConfig, steps: int | None, as_json: bool, robots: int | None = None) -> dict:
    from ncm_cli.episode import run_episode

    if robots is not None and int(robots) != int(cfg.bench.robots):
        return bench_team_cli(cfg, int(robots), steps, as_json)
    steps = int(steps or cfg.bench.steps)
    scene = str(cfg.bench.episode_scene)
    base = with_values(cfg, robots=int(cfg.bench.robots), episode={"max_steps_base": steps, "max_steps_per_m2": 0})
    runs = [("grid", str(cfg.planner.name)), ("pybullet", str(cfg.planner.name))]
    runs += [("grid", str(p)) for p in cfg.bench.planners if str(p) != str(cfg.planner.name)]
    results = {}
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=Console(stderr=True)) as progress:
        task = progress.add_task("bench episode", total=len(runs))
        for backend, planner in runs:
            progress.update(task, description=f"{planner} on {backend}")
            run_cfg = with_group(with_group(base, "planner", planner), "sim", backend)
            results[(backend, planner)] = run_episode(run_cfg, scene, int(cfg.seed))
            progress.advance(task)

    result: dict = {}
    for backend in ("grid", "pybullet"):
        run = results[(backend, str(cfg.planner.name))]
        result[backend] = {
            "robot_steps_per_s": run.steps * run.robots / run.loop_s,
            "robot_steps_per_s_with_setup": run.steps * run.robots / run.wall_s,
            "steps": run.steps,
            "wall_s": run.wall_s,
            "coverage": run.coverage,
        }
    grid_runs = {p: r for (b, p), r in results.items() if b == "grid"}
    result["plan_ms"] = {p: r.plan_ms_mean for p, r in grid_runs.items()}
    result["grid_robot_steps_per_s_by_planner"] = {p: r.steps * r.robots / r.loop_s for p, r in grid_runs.items()}
    _emit(result, as_json, f"ncm bench episode: {scene}, {cfg.bench.robots} robots, {steps} steps")
    return result


def bench_team_cli(cfg: DictConfig, robots: int, steps: int | None, as_json: bool) -> dict:
    """``bench episode --robots N``: the whole loop with a large team on the grid backend, on
    a scene sized for it (``bench_team``), as ``{"robots_N": {...}}``."""
    from ncm_cli.episode import run_episode
    from ncm_cli.errors import NcmError

    if robots < 1:
        raise NcmError(f"--robots must be at least 1, got {robots}")
    team = cfg.bench_team
    steps = int(steps or team.steps)
    scene = str(team.scene)
    planners = [str(cfg.planner.name)] + [str(p) for p in team.planners if str(p) != str(cfg.planner.name)]
    base = with_values(cfg, robots=robots, episode={"max_steps_base": steps, "max_steps_per_m2": 0})
    runs = {}
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=Console(stderr=True)) as progress:
        task = progress.add_task("bench episode", total=len(planners))
        for planner in planners:
            progress.update(task, description=f"{planner}, {robots} robots on grid")
            run_cfg = with_group(with_group(base, "planner", planner), "sim", "grid")
            runs[planner] = run_episode(run_cfg, scene, int(cfg.seed))
            progress.advance(task)
    rate = {p: r.steps * r.robots / r.loop_s for p, r in runs.items()}
    record = {
        "robot_steps_per_s": rate[planners[0]],
        "robot_steps_per_s_by_planner": rate,
        "plan_ms": {p: r.plan_ms_mean for p, r in runs.items()},
        "coverage": {p: r.coverage for p, r in runs.items()},
        "steps": {p: r.steps for p, r in runs.items()},
        "scene": scene,
        "area_m2": runs[planners[0]].area_m2,
    }
    result = {f"robots_{robots}": record}
    _emit(result, as_json, f"ncm bench episode: {scene}, {robots} robots, {steps} steps, grid backend")
    return result


def profiled(run, path, top: int = 30):
    """``run()`` under cProfile (profile before you optimise): the stats go to ``path`` (for
    ``python -m pstats`` or snakeviz), the ``top`` functions by cumulative time to stderr. The
    profiler slows Python-heavy code more than compiled code, so read shares, not speeds."""
    import cProfile
    import io
    import pstats

    profiler = cProfile.Profile()
    try:
        return profiler.runcall(run)
    finally:
        profiler.dump_stats(str(path))
        text = io.StringIO()
        pstats.Stats(profiler, stream=text).sort_stats("cumulative").print_stats(top)
        sys.stderr.write(text.getvalue())


def _emit(result: dict, as_json: bool, title: str) -> None:
    result = {**result, "host": host_record()}
    if as_json:
        sys.stdout.write(json.dumps(result) + "\n")
        return
    table = Table(title=title)
    table.add_column("figure")
    table.add_column("value", justify="right")
    for group, values in result.items():
        for key, value in values.items():
            for name, v in (value.items() if isinstance(value, dict) else [(None, value)]):
                label = f"{group}.{key}" if name is None else f"{group}.{key}.{name}"
                table.add_row(label, f"{v:.3f}" if isinstance(v, float) else str(v))
    Console().print(table)
