"""``ncm bench``: the speed figures the README quotes.

- ``bench sim``: simulator robot-steps per second per backend (random actions, depth included).
- ``bench episode``: the whole loop (sim + mapping + planning) in robot-steps per second per
  backend, and the global planning time of every classical planner.
"""

from __future__ import annotations

import json
import sys

from omegaconf import DictConfig, OmegaConf
from rich.console import Console
from rich.table import Table

from ncm_cli.config import compose


def _with(cfg: DictConfig, **updates) -> DictConfig:
    merged = OmegaConf.merge(cfg, OmegaConf.create(updates))
    return merged


def _backend_cfg(cfg: DictConfig, backend: str) -> DictConfig:
    """The composed config with another `sim` group, keeping every other choice and override."""
    other = compose([f"sim={backend}"])
    out = OmegaConf.merge(cfg, {"sim": other.sim})
    return out


def bench_sim_cli(cfg: DictConfig, steps: int | None, as_json: bool) -> dict:
    from ncm_cli.scene import load_scene
    from ncm_cli.sim.bench import bench_sim

    steps = int(steps or cfg.bench.steps)
    scenes = [load_scene(str(spec), cfg) for spec in cfg.bench.sim_scenes]
    cfg = _with(cfg, robots=int(cfg.bench.robots))
    result = bench_sim(cfg, scenes, steps)
    _emit(result, as_json, "ncm bench sim: robot-steps per second (3 robots, depth images)")
    return result


def bench_episode_cli(cfg: DictConfig, steps: int | None, as_json: bool) -> dict:
    from ncm_cli.episode import run_episode

    steps = int(steps or cfg.bench.steps)
    scene = str(cfg.bench.episode_scene)
    base = _with(cfg, robots=int(cfg.bench.robots), episode={"max_steps_base": steps, "max_steps_per_m2": 0})
    result: dict = {}
    for backend in ("grid", "pybullet"):
        run = run_episode(_backend_cfg(base, backend), scene, int(cfg.seed))
        result[backend] = {
            "robot_steps_per_s": run.steps * run.robots / run.wall_s,
            "steps": run.steps,
            "wall_s": run.wall_s,
            "coverage": run.coverage,
        }
    plan_ms = {}
    for planner in cfg.bench.planners:
        planner_cfg = OmegaConf.merge(base, {"planner": compose([f"planner={planner}"]).planner})
        run = run_episode(_backend_cfg(planner_cfg, "grid"), scene, int(cfg.seed))
        plan_ms[str(planner)] = run.plan_ms_mean
    result["plan_ms"] = plan_ms
    _emit(result, as_json, f"ncm bench episode: {scene}, {cfg.bench.robots} robots, {steps} steps")
    return result


def _emit(result: dict, as_json: bool, title: str) -> None:
    if as_json:
        sys.stdout.write(json.dumps(result) + "\n")
        return
    table = Table(title=title)
    table.add_column("figure")
    table.add_column("value", justify="right")
    for group, values in result.items():
        for key, value in values.items():
            table.add_row(f"{group}.{key}", f"{value:.3f}" if isinstance(value, float) else str(value))
    Console().print(table)
