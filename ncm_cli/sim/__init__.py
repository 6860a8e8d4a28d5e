"""Simulators: the interface (``Simulator``, base.py), its two backends (grid.py, pybullet_sim.py)
and ``make_simulator`` (factory.py), which builds the one that ``sim.name`` names."""

from ncm_cli.sim.base import Simulator
from ncm_cli.sim.factory import make_simulator

__all__ = ["Simulator", "make_simulator"]
