"""Greedy (Visser & Slamet 2013, as in the paper's section 5.2): frontier nodes go to robots
in order of geodesic distance, globally closest (robot, node) pair first."""

from __future__ import annotations

import numpy as np

from ncm_cli.planners.base import PlanningContext
from ncm_cli.planners.classical import ClassicalPlanner, greedy_assign


class GreedyPlanner(ClassicalPlanner):
    name = "greedy"

    def assign(self, ctx: PlanningContext) -> np.ndarray:
        return greedy_assign(self.node_costs(ctx))
