"""CoScan (Dong et al. 2019, as in the paper's section 5.2 and the authors' release).

1. Geodesic k-means over the reachable frontier nodes, k = robots: centres drawn from
   ``ctx.rng`` (weighted by node size, i.e. uniformly over frontier cells), each member goes to
   its geodesically nearest centre, each new centre is the member closest to the cluster's
   size-weighted Euclidean mean; ``planner.iterations`` updates or until the centres settle.
2. Clusters go to robots by optimal transport: Hungarian assignment on the geodesic
   robot-to-centre cost (the cost is tiled when there are more robots than clusters).
3. Each robot visits its cluster on an ordered tour and heads for its first node:
   ``tour: nearest`` (nearest-neighbour order, as the authors do: the first node is the
   cluster's nearest frontier) or ``tour: tsp`` (an open OR-Tools TSP through at most
   ``tour_max_nodes`` pooled cluster nodes).

Speed: the robots' fields come from the planning oracle (cached); the k-means and TSP fields
may use a coarser grid (``planner.cluster_downsample``), since they only shape the clusters and
the tour order; reachability and goal choice always use the planning grid.
"""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig
from scipy.optimize import linear_sum_assignment

from ncm_cli.errors import NcmError
from ncm_cli.geodesic import GeodesicOracle
from ncm_cli.planners.base import PlanningContext
from ncm_cli.planners.goal_hold import hold_on_near_tie
from ncm_cli.planners.classical import (
    ClassicalPlanner,
    check_solver_names,
    coarser_oracle,
    fill_unassigned,
    greedy_assign,
    pool_nodes,
    solve_open_routes,
    validate_choice,
)


def geodesic_kmeans(
    oracle: GeodesicOracle,
    cells: np.ndarray,
    weights: np.ndarray,
    k: int,
    iterations: int,
    rng: np.random.Generator,
    init_cells: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(labels (M,) in [0, k) or -1 where no centre is reachable, centres (k,) member indices).

    ``init_cells`` (the previous plan's centres) seed the centres at their nearest current
    members; only the missing ones are drawn at random."""
    cells = np.asarray(cells, dtype=np.int64)
    w = np.maximum(np.asarray(weights, dtype=np.float64), 1.0)
    pts = cells.astype(np.float64)
    seeded: list[int] = []
    if init_cells is not None and len(init_cells):
        gap = ((pts[None, :, :] - np.asarray(init_cells, dtype=np.float64)[:, None, :]) ** 2).sum(axis=2)
        for row in gap:
            for j in np.argsort(row):
                if int(j) not in seeded:
                    seeded.append(int(j))
                    break
            if len(seeded) == k:
                break
    free = np.setdiff1d(np.arange(len(cells)), seeded)
    p = w[free] / w[free].sum()
    drawn = rng.choice(free, size=k - len(seeded), replace=False, p=p) if k > len(seeded) else []
    centres = np.concatenate([np.asarray(seeded, dtype=np.int64), np.asarray(drawn, dtype=np.int64)])

    def nearest_centre(centres: np.ndarray) -> np.ndarray:
        d = oracle.matrix(cells[centres], cells)
        labels = np.argmin(d, axis=0).astype(np.int64)
        labels[~np.isfinite(d).any(axis=0)] = -1
        return labels

    labels = nearest_centre(centres)
    for _ in range(iterations):
        new = centres.copy()
        for c in range(k):
            members = np.flatnonzero(labels == c)
            if len(members) == 0:
                continue  # an emptied cluster keeps its centre
            mean = np.average(pts[members], axis=0, weights=w[members])
            new[c] = members[int(np.argmin(((pts[members] - mean) ** 2).sum(axis=1)))]
        if np.array_equal(new, centres):
            break
        centres = new
        labels = nearest_centre(centres)
    return labels, centres


def clusters_to_robots(robot_centre: np.ndarray, robots: np.ndarray, n: int) -> np.ndarray:
    """(n,) cluster of each robot (-1: none) by optimal transport on the (R, k) robot-to-centre
    cost of robots ``robots``: a Hungarian assignment, the cost tiled when robots outnumber clusters."""
    k = robot_centre.shape[1]
    tiled = np.tile(robot_centre, (1, -(-len(robots) // k)))
    finite = np.isfinite(tiled)
    # A stand-in for inf that the Hungarian solver accepts and never prefers.
    big = (tiled[finite].max() + 1.0) * (len(robots) + 1) if finite.any() else 1.0
    rows, cols = linear_sum_assignment(np.where(finite, tiled, big))
    out = np.full(n, -1, dtype=np.int64)
    for r, col in zip(rows, cols):
        if finite[r, col]:
            out[robots[r]] = col % k
    return out


class CoScanPlanner(ClassicalPlanner):
    name = "coscan"

    def __init__(self, cfg: DictConfig):
        super().__init__(cfg)
        self.iterations = int(cfg.iterations)
        if self.iterations < 0:
            raise NcmError(f"planner.iterations must be >= 0, got {self.iterations}")
        self.cluster_downsample = int(cfg.cluster_downsample)
        self.tour = validate_choice(cfg, "tour", ("nearest", "tsp"))
        self.tour_max_nodes = int(cfg.tour_max_nodes)
        if self.tour_max_nodes < 1:
            raise NcmError(f"planner.tour_max_nodes must be at least 1, got {self.tour_max_nodes}")
        if self.tour == "tsp":
            check_solver_names(cfg, "tsp_")
        self.last_labels = np.zeros(0, dtype=np.int64)
        self.last_centres = np.zeros(0, dtype=np.int64)
        self.last_clusters = np.zeros(0, dtype=np.int64)
        # Event-driven replans come often; re-drawing every centre at random each time makes the
        # clusters, and with them the robots' goals, jump about.
        self.warm_start = bool(cfg.warm_start)
        self._previous_centre_cells = np.zeros((0, 2), dtype=np.int64)
        self._previous_clusters = np.zeros(0, dtype=np.int64)

    def reset(self, n_robots: int) -> None:
        super().reset(n_robots)
        self._previous_centre_cells = np.zeros((0, 2), dtype=np.int64)
        self._previous_clusters = np.zeros(0, dtype=np.int64)

    def assign(self, ctx: PlanningContext) -> np.ndarray:
        nodes, sizes = ctx.frontiers.nodes, ctx.frontiers.node_sizes
        cost = self.node_costs(ctx)
        n, m = cost.shape
        idx = np.full(n, -1, dtype=np.int64)
        self.last_labels = np.full(m, -1, dtype=np.int64)
        self.last_clusters = np.full(n, -1, dtype=np.int64)
        candidates = np.flatnonzero(np.isfinite(cost).any(axis=0))
        robots = np.flatnonzero(np.isfinite(cost).any(axis=1))
        if len(candidates) == 0:
            self.last_centres = np.zeros(0, dtype=np.int64)
            self._previous_clusters = self.last_clusters.copy()
            return idx
        k = min(len(robots), len(candidates))
        oracle = coarser_oracle(ctx, self.cluster_downsample)
        init_cells = self._previous_centre_cells if self.warm_start else None
        labels, centres = geodesic_kmeans(
            oracle, nodes[candidates], sizes[candidates], k, self.iterations, ctx.rng, init_cells=init_cells,
        )
        self.last_labels[candidates] = labels
        self.last_centres = candidates[centres]
        self._previous_centre_cells = nodes[self.last_centres]

        self.last_clusters = clusters_to_robots(cost[np.ix_(robots, candidates[centres])], robots, n)
        if self.hold is not None and init_cells is not None:
            self.last_clusters = self._hold_clusters(ctx, cost[:, candidates[centres]], min(len(init_cells), k))
        self._previous_clusters = self.last_clusters.copy()

        taken = np.zeros(m, dtype=bool)
        for c in range(k):
            team = np.flatnonzero(self.last_clusters == c)
            members = candidates[labels == c]
            if len(team) == 0 or len(members) == 0:
                continue
            if self.tour == "tsp" and len(team) == 1:
                first = self._tsp_first(oracle, cost[team[0]], members, nodes, sizes)
                picks = np.array([first])
            else:
                sub = greedy_assign(cost[np.ix_(team, members)], taken=taken[members])
                picks = np.where(sub >= 0, members[np.maximum(sub, 0)], -1)
            idx[team] = picks
            taken[picks[picks >= 0]] = True
        return fill_unassigned(cost, idx)

    def _hold_clusters(self, ctx: PlanningContext, robot_centre: np.ndarray, seeded: int) -> np.ndarray:
        """The cluster of each robot, keeping the previous plan's on a near-tie of the
        robot-to-centre Hungarian: with warm-started k-means, cluster c of this plan grew from
        centre c of the last one (the first ``seeded`` of them), so "the same cluster" is the same
        index. This is where CoScan's swaps start: two robots, two clusters, one total either way."""
        previous = self._previous_clusters
        if len(previous) != len(self.last_clusters) or seeded == 0:
            return self.last_clusters
        live = (previous >= 0) & (previous < seeded) & ~np.asarray(ctx.goal_reached, bool)
        keeps = live[:, None] & (np.arange(robot_centre.shape[1])[None, :] == previous[:, None])
        return hold_on_near_tie(robot_centre, self.last_clusters, keeps, self.hold)

    def _tsp_first(self, oracle, robot_cost, members, nodes, sizes) -> int:
        reach = members[np.isfinite(robot_cost[members])]
        if len(reach) == 0:
            return -1
        nearest = int(np.argmin(robot_cost[reach]))
        chosen = reach[pool_nodes(nodes[reach], sizes[reach], self.tour_max_nodes, keep=np.array([nearest]))]
        if len(chosen) == 1:
            return int(chosen[0])
        routes = solve_open_routes(
            robot_cost[chosen][None, :],
            oracle.matrix(nodes[chosen], nodes[chosen]),
            span_cost_coefficient=0,
            time_limit_ms=int(self.cfg.tsp_time_limit_ms),
            solution_limit=int(self.cfg.tsp_solution_limit),
            first_solution=str(self.cfg.tsp_first_solution),
            metaheuristic=str(self.cfg.tsp_metaheuristic),
        )
        if not routes or not routes[0]:
            return int(reach[nearest])
        return int(chosen[routes[0][0]])
