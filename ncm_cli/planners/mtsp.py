"""mTSP (after Faigl et al. 2012, as in the paper's section 5.2): a frontier-node graph with
geodesic edge weights, solved as a multiple travelling salesman problem (OR-Tools routing,
one vehicle per robot, open tours); each robot heads for the first node of its tour.

Node-to-node weights need one FMM field per node, so the graph is limited to
``planner.max_nodes`` representative nodes (grid pooling that keeps every frontier region and
each robot's nearest node; see ``pool_nodes``).
"""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from ncm_cli.errors import NcmError
from ncm_cli.planners.base import PlanningContext
from ncm_cli.planners.classical import (
    ClassicalPlanner,
    check_solver_names,
    coarser_oracle,
    fill_unassigned,
    pool_nodes,
    solve_open_routes,
    validate_choice,
)


class MTSPPlanner(ClassicalPlanner):
    name = "mtsp"

    def __init__(self, cfg: DictConfig):
        super().__init__(cfg)
        self.max_nodes = int(cfg.max_nodes)
        if self.max_nodes < 1:
            raise NcmError(f"planner.max_nodes must be at least 1, got {self.max_nodes}")
        objective = validate_choice(cfg, "objective", ("minmax", "sum"))
        self.span_cost_coefficient = int(cfg.span_cost_coefficient) if objective == "minmax" else 0
        self.time_limit_ms = int(cfg.time_limit_ms)
        self.graph_downsample = int(cfg.graph_downsample)
        check_solver_names(cfg)
        self.last_routes: list[np.ndarray] = []

    def assign(self, ctx: PlanningContext) -> np.ndarray:
        nodes, sizes = ctx.frontiers.nodes, ctx.frontiers.node_sizes
        cost = self.node_costs(ctx)
        idx = np.full(len(cost), -1, dtype=np.int64)
        self.last_routes = [np.zeros(0, dtype=np.int64) for _ in range(len(cost))]
        candidates = np.flatnonzero(np.isfinite(cost).any(axis=0))
        robots = np.flatnonzero(np.isfinite(cost).any(axis=1))
        if len(candidates) == 0:
            return idx
        nearest = np.argmin(cost[robots], axis=1)
        keep = np.searchsorted(candidates, nearest)
        chosen = candidates[pool_nodes(nodes[candidates], sizes[candidates], self.max_nodes, keep=keep)]

        oracle = coarser_oracle(ctx, self.graph_downsample)
        node_costs = oracle.matrix(nodes[chosen], nodes[chosen])
        routes = solve_open_routes(
            cost[np.ix_(robots, chosen)],
            node_costs,
            span_cost_coefficient=self.span_cost_coefficient,
            time_limit_ms=self.time_limit_ms,
            solution_limit=int(self.cfg.solution_limit),
            first_solution=str(self.cfg.first_solution),
            metaheuristic=str(self.cfg.metaheuristic),
        )
        if routes is not None:
            for robot, route in zip(robots, routes):
                if route:
                    idx[robot] = chosen[route[0]]
                    self.last_routes[robot] = chosen[np.asarray(route, dtype=np.int64)]
        # Robots with an empty tour (more robots than nodes, or no solution in time) still
        # take the nearest frontier nobody else chose.
        return fill_unassigned(cost, idx)
