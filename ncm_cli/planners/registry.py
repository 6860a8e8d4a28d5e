"""Planner name (``planner.name`` in conf/planner/<name>.yaml) -> class.

``planner=custom`` builds a user's planner from ``planner.target``: ``module:Class`` (the
import-path form of Python entry points), or the name of an entry point in the ``ncm.planners``
group, which an installed package declares in its metadata:

    [project.entry-points."ncm.planners"]
    frontier-lottery = "my_pkg.planners:FrontierLottery"

Nothing is imported from a file path: a target must be importable as a module, as
``importlib.metadata`` entry points are.
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points
from typing import Callable

from omegaconf import DictConfig

from ncm_cli.errors import NcmError
from ncm_cli.planners.base import GlobalPlanner
from ncm_cli.planners.coscan import CoScanPlanner
from ncm_cli.planners.coscan_oracle import CoScanOraclePlanner
from ncm_cli.planners.greedy import GreedyPlanner
from ncm_cli.planners.mtsp import MTSPPlanner
from ncm_cli.planners.voronoi import VoronoiPlanner


ENTRY_POINT_GROUP = "ncm.planners"


def _installed_planners() -> dict[str, str]:
    return {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}


def resolve_target(target: object) -> type[GlobalPlanner]:
    """The GlobalPlanner subclass that ``planner.target`` names; NcmError (one line) otherwise."""
    if target in (None, ""):
        installed = ", ".join(sorted(_installed_planners())) or "none installed"
        raise NcmError(
            "planner=custom needs planner.target=module:Class (a GlobalPlanner subclass) "
            f"or an '{ENTRY_POINT_GROUP}' entry point name ({installed})"
        )
    spec = str(target)
    if ":" not in spec:
        installed = _installed_planners()
        if spec not in installed:
            names = ", ".join(sorted(installed)) or "none installed"
            raise NcmError(
                f"planner.target={spec!r} is neither module:Class nor an '{ENTRY_POINT_GROUP}' entry point ({names})"
            )
        spec = installed[spec]
    module_name, _, attr = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # any failure inside the user's module is reported, not raised
        hint = " (is it installed, or on PYTHONPATH, e.g. PYTHONPATH=. ncm eval ...?)" if isinstance(exc, ImportError) else ""
        raise NcmError(f"planner.target={target!r}: cannot import {module_name!r}: {type(exc).__name__}: {exc}{hint}") from None
    obj = module
    for part in attr.split(".") if attr else []:
        obj = getattr(obj, part, None)
        if obj is None:
            raise NcmError(f"planner.target={target!r}: module {module_name!r} has no attribute {attr!r}")
    if not (isinstance(obj, type) and issubclass(obj, GlobalPlanner)):
        raise NcmError(f"planner.target={target!r} is not a subclass of ncm_cli.planners.GlobalPlanner")
    if getattr(obj, "__abstractmethods__", None):
        missing = ", ".join(sorted(obj.__abstractmethods__))
        raise NcmError(f"planner.target={target!r} does not implement {missing} of GlobalPlanner")
    return obj


def _custom(cfg_planner: DictConfig) -> GlobalPlanner:
    return resolve_target(cfg_planner.get("target"))(cfg_planner)


# Built-in planners; users' planners come in through planner=custom (above), not by editing this.
# The learned planners are entries, "module:Class", imported when one is built: they need torch,
# and their packages (ncm_cli/ncm/, ncm_cli/ans/) build on this one, which imports nothing of them.
PLANNERS: dict[str, type[GlobalPlanner] | Callable[[DictConfig], GlobalPlanner] | str] = {
    "greedy": GreedyPlanner,
    "voronoi": VoronoiPlanner,
    "mtsp": MTSPPlanner,
    "coscan": CoScanPlanner,
    "coscan_oracle": CoScanOraclePlanner,
    "ncm": "ncm_cli.ncm.planner:NeuralCoMappingPlanner",
    "ans_cen": "ncm_cli.ans.planner:ANSCenPlanner",
    "ans_decen": "ncm_cli.ans.planner:ANSDeCenPlanner",
    "custom": _custom,
}


def _load_entry(entry: str) -> type[GlobalPlanner]:
    """The class of a built-in ``module:Class`` entry (an import error is raised as it is)."""
    module_name, _, attr = entry.partition(":")
    return getattr(importlib.import_module(module_name), attr)


def make_planner(cfg_planner: DictConfig) -> GlobalPlanner:
    """Build the planner that the composed ``planner`` config group names."""
    name = cfg_planner.get("name") if cfg_planner is not None else None
    cls = PLANNERS.get(str(name)) if name is not None else None
    if cls is None:
        raise NcmError(f"unknown planner {name!r}; valid planners: {', '.join(sorted(PLANNERS))}")
    if isinstance(cls, str):
        cls = _load_entry(cls)
    return cls(cfg_planner)


def planner_label(cfg_planner: DictConfig) -> str:
    """The name results, tables and logs give this planner: ``label`` if set, else ``name``."""
    label = cfg_planner.get("label")
    if label not in (None, ""):
        return str(label)
    if cfg_planner.get("name") == "custom" and cfg_planner.get("target") not in (None, ""):
        # The class name (`my_pkg.planners:MyPlanner` -> MyPlanner), so two custom planners of
        # one sweep get distinct labels; an entry point's name is already a label.
        return str(cfg_planner.target).replace(":", ".").rsplit(".", 1)[-1]
    return str(cfg_planner.get("name"))
