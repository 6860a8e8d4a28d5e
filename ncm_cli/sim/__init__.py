"""Simulators: the interface (``Simulator``, ``make_simulator``) and its two backends."""

from ncm_cli.sim.base import Simulator, make_simulator

__all__ = ["Simulator", "make_simulator"]
