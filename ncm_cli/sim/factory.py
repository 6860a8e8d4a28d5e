"""``make_simulator``: the backend that ``sim.name`` names. It stands above the interface
(base.py) and both backends, and imports a backend only when it builds one."""

from __future__ import annotations

from omegaconf import DictConfig

from ncm_cli.errors import NcmError
from ncm_cli.sim.base import Simulator


def make_simulator(cfg: DictConfig) -> Simulator:
    """The backend named by ``cfg.sim.name`` ("pybullet" or "grid"), for ``cfg.robot``."""
    from ncm_cli.config import robot_spec

    name = str(cfg.sim.name)
    robot = robot_spec(cfg)
    if name == "grid":
        from ncm_cli.sim.grid import GridSimulator

        return GridSimulator(robot, cfg.sim)
    if name == "pybullet":
        from ncm_cli.sim.pybullet_sim import PyBulletSimulator

        return PyBulletSimulator(robot, cfg.sim)
    raise NcmError(f"unknown simulator '{name}'; valid choices: grid, pybullet")
