"""Simulator speed: robot-steps per second of each backend under random actions, depth included."""

from __future__ import annotations

import time

import numpy as np
from omegaconf import DictConfig, OmegaConf

from ncm_cli.errors import NcmError
from ncm_cli.scene import sample_start_poses
from ncm_cli.sim.factory import make_simulator
from ncm_cli.types import Action, Scene

BACKENDS = ("grid", "pybullet")
# Random driving: mostly forward so that the robots travel and meet walls and each other.
_ACTION_P = {Action.FORWARD: 0.6, Action.LEFT: 0.2, Action.RIGHT: 0.2}


def bench_sim(cfg: DictConfig, scenes: list[Scene], steps: int) -> dict:
    """For each backend: ``cfg.robots`` robots, ``steps`` random actions on each scene.

    Returns ``{backend: {"robot_steps_per_s", "steps_per_s", "cpu_robot_steps_per_s", "load_s",
    "scenes": {name: robot_steps_per_s}}}`` where ``load_s`` is the slowest reset (scene loading)
    over the scenes and the rates cover the stepping only, depth rendering included. The CPU rate
    counts this process's CPU time instead of the wall clock (steadier on a shared machine).
    """
    if not scenes:
        raise NcmError("bench sim needs at least one scene")
    if steps <= 0:
        raise NcmError(f"bench sim needs a positive number of steps, got {steps}")
    n = int(cfg.robots)
    seed = int(cfg.seed)
    result: dict = {}
    for backend in BACKENDS:
        bcfg = _backend_cfg(cfg, backend)
        total_time = 0.0
        total_cpu = 0.0
        total_steps = 0
        per_scene: dict = {}
        load_s = 0.0
        for k, scene in enumerate(scenes):
            rng = np.random.default_rng([seed, k])
            starts = sample_start_poses(scene, n, rng, cfg)
            actions = rng.choice(list(_ACTION_P), size=(steps, n), p=list(_ACTION_P.values()))
            sim = make_simulator(bcfg)
            try:
                t0 = time.perf_counter()
                sim.reset(scene, starts, seed)
                load_s = max(load_s, time.perf_counter() - t0)
                t0 = time.perf_counter()
                c0 = time.process_time()
                for a in actions:
                    sim.step(a)
                elapsed = time.perf_counter() - t0
                total_cpu += time.process_time() - c0
            finally:
                sim.close()
            per_scene[scene.name] = round(steps * n / elapsed, 1)
            total_time += elapsed
            total_steps += steps
        result[backend] = {
            "robot_steps_per_s": total_steps * n / total_time,
            "steps_per_s": total_steps / total_time,
            "cpu_robot_steps_per_s": total_steps * n / max(total_cpu, 1e-9),
            "load_s": load_s,
            "scenes": per_scene,
        }
    return result


def _backend_cfg(cfg: DictConfig, backend: str) -> DictConfig:
    """``cfg`` with the ``sim`` group of ``backend`` (kept as given when it already is)."""
    if str(cfg.sim.name) == backend:
        return cfg
    from ncm_cli.config import compose

    return OmegaConf.merge(cfg, {"sim": compose([f"sim={backend}"]).sim})
