"""VorSEG (after Bhattacharya et al. 2014, as in the paper's section 5.2): a geodesic Voronoi
segmentation of the frontier nodes among the robots; each robot scans its own region greedily."""

from __future__ import annotations

import numpy as np

from ncm_cli.planners.base import PlanningContext
from ncm_cli.planners.classical import ClassicalPlanner, fill_unassigned


def voronoi_regions(cost: np.ndarray) -> np.ndarray:
    """(M,) owning robot of each node: its geodesically nearest robot (ties: lower index),
    -1 where no robot reaches it."""
    owner = np.argmin(cost, axis=0).astype(np.int64)
    owner[~np.isfinite(cost).any(axis=0)] = -1
    return owner


class VoronoiPlanner(ClassicalPlanner):
    name = "voronoi"

    def assign(self, ctx: PlanningContext) -> np.ndarray:
        cost = self.node_costs(ctx)
        owner = voronoi_regions(cost)
        idx = np.full(len(cost), -1, dtype=np.int64)
        for i in range(len(cost)):
            own = np.where(owner == i, cost[i], np.inf)
            if np.isfinite(own).any():
                idx[i] = int(np.argmin(own))
        # A robot whose region is empty (another robot is nearer to every frontier, e.g. they
        # stand together) takes the nearest node nobody chose, so the team still spreads.
        self.last_regions = owner
        return fill_unassigned(cost, idx)
