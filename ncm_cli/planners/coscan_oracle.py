"""CoScan-Oracle: CoScan whose clusters split the ground-truth area still to explore.

A *privileged* planner (``privileged = True``): the episode loop hands it the ground-truth open
cells in ``PlanningContext.truth``, which no deployable planner has. It exists as a teacher for
the imitation warm start (``ncm train train.warmstart=coscan_oracle``): the learned planner's
actor never sees the ground truth, but it can learn from a teacher that does, as the critic
already does in PPO, and as published multi-robot exploration systems pretrain on experts with
the full map.

Why this teacher: CoScan clusters the *frontier nodes*, weighted by their size, so a narrow
door that leads into a whole wing weighs as little as a crack in a wall, and the team's work is
split by what the frontiers look like rather than by what lies behind them. Here the geodesic
k-means of ``coscan.py`` runs over the unexplored ground-truth open area instead (sampled every
``oracle_sample_m``), with distances on the ground-truth map, so each robot gets an equal share
of the work that is really left. Then, as in CoScan, clusters go to robots by a Hungarian
assignment on the (ground-truth) geodesic robot-to-centre cost, and each robot heads for the
nearest frontier node of its cluster (nodes belong to the cluster of their nearest centre). A
cluster that no frontier node belongs to yet is entered through the node minimising robot
distance + node-to-centre distance. Once no unexplored ground truth is left (frontiers that only
border walls or the outside remain), it plans as CoScan.
"""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from ncm_cli.errors import NcmError
from ncm_cli.geodesic import GeodesicOracle, GeodesicSettings
from ncm_cli.planners.base import PlanningContext
from ncm_cli.planners.classical import fill_unassigned, greedy_assign
from ncm_cli.planners.coscan import CoScanPlanner, clusters_to_robots, geodesic_kmeans
from ncm_cli.types import OccupancyMap


class CoScanOraclePlanner(CoScanPlanner):
    name = "coscan_oracle"
    privileged = True  # reads PlanningContext.truth

    def __init__(self, cfg: DictConfig):
        super().__init__(cfg)
        self.sample_m = float(cfg.oracle_sample_m)
        if self.sample_m <= 0:
            raise NcmError(f"planner.oracle_sample_m must be > 0, got {self.sample_m}")
        self.node_weight = float(cfg.oracle_node_weight)
        if self.node_weight < 1:
            raise NcmError(f"planner.oracle_node_weight must be >= 1, got {self.node_weight}")
        self.oracle_downsample = int(cfg.oracle_downsample)
        if self.oracle_downsample < 1:
            raise NcmError(f"planner.oracle_downsample must be >= 1, got {self.oracle_downsample}")
        self._truth_oracle: GeodesicOracle | None = None
        self._truth_id: int | None = None

    def reset(self, n_robots: int) -> None:
        super().reset(n_robots)
        self._truth_oracle = None
        self._truth_id = None

    def _oracle_for(self, ctx: PlanningContext) -> GeodesicOracle:
        """Distances on the ground-truth map (one oracle per episode: the truth never changes)."""
        if self._truth_oracle is None or self._truth_id != id(ctx.truth):
            truth = np.asarray(ctx.truth, dtype=bool)
            whole = OccupancyMap(ctx.map.geometry, np.ones_like(truth), ~truth)  # explored: crop to the whole map
            settings = ctx.geodesic.settings
            self._truth_oracle = GeodesicOracle(
                whole, GeodesicSettings(settings.inflate_m, 0.0, self.oracle_downsample))
            self._truth_id = id(ctx.truth)
        return self._truth_oracle

    def _remaining_samples(self, ctx: PlanningContext) -> np.ndarray:
        """(K, 2) map cells on a ``sample_m`` lattice that are ground-truth open and unexplored."""
        step = max(1, int(round(self.sample_m / ctx.map.geometry.resolution)))
        left = np.asarray(ctx.truth, dtype=bool) & ~ctx.map.explored
        lattice = np.zeros_like(left)
        lattice[step // 2 :: step, step // 2 :: step] = True
        return np.argwhere(left & lattice).astype(np.int64)

    def assign(self, ctx: PlanningContext) -> np.ndarray:
        if ctx.truth is None:
            raise NcmError("planner=coscan_oracle needs the ground truth (PlanningContext.truth); "
                           "this loop passed none")
        cost = self.node_costs(ctx)
        n, m = cost.shape
        candidates = np.flatnonzero(np.isfinite(cost).any(axis=0))
        robots = np.flatnonzero(np.isfinite(cost).any(axis=1))
        idx = np.full(n, -1, dtype=np.int64)
        if len(candidates) == 0:
            return idx
        truth_oracle = self._oracle_for(ctx)
        samples = self._remaining_samples(ctx)
        if len(samples):
            # Samples that no robot can get to on the true map (sealed by the inflation) are no work.
            d = truth_oracle.matrix(ctx.robot_cells[robots], samples)
            samples = samples[np.isfinite(d).any(axis=0)]
        if len(samples) == 0:
            return super().assign(ctx)
        # The frontier nodes are work too: the map is complete only once every one has been seen,
        # also those with nothing behind them (a wall's far side), so they join the clusters.
        points = np.concatenate([samples, ctx.frontiers.nodes[candidates]])
        weights = np.concatenate([np.ones(len(samples)), np.full(len(candidates), self.node_weight)])
        k = min(len(robots), len(points))
        labels, centres = geodesic_kmeans(
            truth_oracle, points, weights, k, self.iterations, ctx.rng,
            init_cells=self._previous_centre_cells if self.warm_start else None,
        )
        centre_cells = points[centres]
        self._previous_centre_cells = centre_cells
        to_centre = truth_oracle.matrix(centre_cells, ctx.frontiers.nodes)  # (k, M)
        node_cluster = np.full(m, -1, dtype=np.int64)
        node_cluster[candidates] = labels[len(samples):]
        self.last_labels = node_cluster.astype(np.int64)
        self.last_centres = np.zeros(0, dtype=np.int64)  # centres are area samples, not nodes

        robot_centre = truth_oracle.matrix(ctx.robot_cells[robots], centre_cells)  # (R, k), on the true map
        self.last_clusters = clusters_to_robots(robot_centre, robots, n)

        taken = np.zeros(m, dtype=bool)
        for c in range(k):
            team = np.flatnonzero(self.last_clusters == c)
            if len(team) == 0:
                continue
            members = candidates[node_cluster[candidates] == c]
            if len(members):
                sub = greedy_assign(cost[np.ix_(team, members)], taken=taken[members])
                picks = np.where(sub >= 0, members[np.maximum(sub, 0)], -1)
            else:
                # No frontier of this cluster yet: enter it through the best door towards its centre.
                via = cost[np.ix_(team, candidates)] + to_centre[c, candidates][None, :]
                via = np.where(taken[candidates][None, :], np.inf, via) if (~taken[candidates]).any() else via
                best = np.argmin(via, axis=1)
                picks = np.where(np.isfinite(via[np.arange(len(team)), best]), candidates[best], -1)
            idx[team] = picks
            taken[picks[picks >= 0]] = True
        return fill_unassigned(cost, idx)
