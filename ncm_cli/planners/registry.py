"""Planner name (``planner.name`` in conf/planner/<name>.yaml) -> class."""

from __future__ import annotations

from omegaconf import DictConfig

from ncm_cli.errors import NcmError
from ncm_cli.planners.base import GlobalPlanner
from ncm_cli.planners.coscan import CoScanPlanner
from ncm_cli.planners.greedy import GreedyPlanner
from ncm_cli.planners.mtsp import MTSPPlanner
from ncm_cli.planners.voronoi import VoronoiPlanner


def _ncm(cfg_planner: DictConfig) -> GlobalPlanner:  # imports torch only when the learned planner runs
    from ncm_cli.ncm.planner import NeuralCoMappingPlanner

    return NeuralCoMappingPlanner(cfg_planner)


# Further planners (the learned one) register by adding an entry here.
PLANNERS: dict[str, type[GlobalPlanner]] = {
    "greedy": GreedyPlanner,
    "voronoi": VoronoiPlanner,
    "mtsp": MTSPPlanner,
    "coscan": CoScanPlanner,
    "ncm": _ncm,
}


def make_planner(cfg_planner: DictConfig) -> GlobalPlanner:
    """Build the planner that the composed ``planner`` config group names."""
    name = cfg_planner.get("name") if cfg_planner is not None else None
    cls = PLANNERS.get(str(name)) if name is not None else None
    if cls is None:
        raise NcmError(f"unknown planner {name!r}; valid planners: {', '.join(sorted(PLANNERS))}")
    return cls(cfg_planner)


def planner_label(cfg_planner: DictConfig) -> str:
    """The name results, tables and logs give this planner: ``label`` if set, else ``name``."""
    label = cfg_planner.get("label")
    return str(label) if label not in (None, "") else str(cfg_planner.get("name"))
