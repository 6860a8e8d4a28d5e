"""Global planners: frontier goals for every robot behind one interface (see base.py)."""

from ncm_cli.planners.base import GlobalPlanner, PlanningContext, ReplanEvents
from ncm_cli.planners.registry import PLANNERS, make_planner, planner_label

__all__ = ["GlobalPlanner", "PlanningContext", "ReplanEvents", "PLANNERS", "make_planner", "planner_label"]
