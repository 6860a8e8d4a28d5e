"""``planner=ans_decen`` and ``planner=ans_cen``: the paper's learned baselines (section 5.2).

Both run the ANS global policy (``ncm_cli.ans.model``) once per plan the episode loop asks for
(every ``plan_every`` steps, and early when a robot has reached its goal, as for every planner),
turn its action into one goal per robot (``ncm_cli.ans.obs.goal_cells``) and move each goal to a
cell the robot can reach (``ncm_cli.ans.projection``).

- ANS-DeCen: every robot has its own map, built from its own depth images only (the loop keeps
  per-robot maps because ``per_robot_maps`` is set, and hands them in ``ctx.robot_maps``); each
  robot's goal comes from its own map alone, through the same network (shared weights, a batch of
  one row per robot); its goal is projected on its own map, and its local planner drives on it.
  Nothing else passes between the robots. The team's map (coverage, the end of the episode) is
  the loop's fused map, whose explored cells are the union of the robots' explored cells
  (``ncm_cli.mapping``).
- ANS-Cen: one network row sees the fused map with every robot's position and trajectory and
  outputs all N goals (a Gaussian over 2N numbers). Its model fits one team size: another one
  is refused at ``reset`` (before any episode of an ``ncm eval`` sweep: ``check_sweep``).

``sample: false`` (evaluation default) takes the Gaussian's mean; ``true`` samples with ``ctx.rng``.
Training: inside ``with training_session(net) as session:`` every ANS planner built uses that
network, samples, and appends a ``Decision`` per plan (its planes, orientations, raw action and
joint log-prob) to ``session.decisions``, which PPO re-evaluates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from omegaconf import DictConfig

from ncm_cli.ans.io import load_net
from ncm_cli.ans.model import ANSArch, ANSNet
from ncm_cli.ans.obs import Trajectories, goal_cells, orientation_bins, robot_planes, team_planes
from ncm_cli.ans.projection import Reachability, check_projection, nearest_frontier, project_goal, uses_known_space
from ncm_cli.errors import NcmError
from ncm_cli.planners.base import GlobalPlanner, PlanningContext
from ncm_cli.planners.training import SessionSlot
from ncm_cli.types import Assignment, OccupancyMap


@dataclass
class Decision:
    step: int
    planes: np.ndarray  # (B, C, G, ceil(G / 8)) uint8: the binary planes, np.packbits along the last axis
    orientation: np.ndarray  # (B, K) int64 bins
    action: np.ndarray  # (B, 2K) float32 raw Gaussian sample
    log_prob: float  # joint: summed over rows and dimensions
    size: int  # G, to unpack ``planes``

    def unpacked(self) -> np.ndarray:
        return np.unpackbits(self.planes, axis=-1, count=self.size)


_SESSIONS = SessionSlot()


def training_session(net: ANSNet):
    """ANS planners built inside the block use ``net``, sample, and record their decisions."""
    return _SESSIONS.open(net)


def new_arch(cfg_planner: DictConfig, mode: str, robots: int, cell_m: float) -> ANSArch:
    """The architecture of a model built from the config (``ncm train``): G = window_m / cell_m."""
    size = int(round(float(cfg_planner.window_m) / float(cell_m)))
    arch = ANSArch(
        mode=mode, robots=int(robots) if mode == "cen" else 1, size=size, cell_m=float(cell_m),
        channels=tuple(int(c) for c in cfg_planner.channels), pooled_convs=int(cfg_planner.pooled_convs),
        hidden=int(cfg_planner.hidden), orientation_bins=int(cfg_planner.orientation_bins),
        orientation_embed=int(cfg_planner.orientation_embed), mark_radius=int(cfg_planner.mark_radius),
        log_std_init=float(cfg_planner.log_std_init),
    )
    arch.validate()
    return arch


class ANSPlanner(GlobalPlanner):
    name = "ans"
    mode = "decen"

    def __init__(self, cfg: DictConfig, net: ANSNet | None = None):
        """``net``: use this network (benchmarks, tests) instead of ``cfg.checkpoint``."""
        super().__init__(cfg)
        self.projection = check_projection(str(cfg.goal_projection))
        self.clearance_m = float(cfg.goal_clearance_m)
        self.min_goal_m = float(cfg.min_goal_distance_m)
        self.given_up_radius_m = float(cfg.given_up_radius_m)
        self.given_up_memory = int(cfg.given_up_memory_steps)
        self.fallbacks = 0  # robots of the last plan sent to a frontier because their goal was at their feet
        self.sample = bool(cfg.sample)
        threads = int(cfg.threads)
        if threads > 0 and torch.get_num_threads() != threads:
            torch.set_num_threads(threads)
        self.session = _SESSIONS.current
        self.model_path = None
        if self.session is not None:
            net, self.sample = self.session.policy, True
        elif net is None:
            net, self.model_path = load_net(self.name, cfg.checkpoint)
        if net.arch.mode != self.mode:
            raise NcmError(f"planner={self.name} needs an ANS-{self.mode} network, got an ANS-{net.arch.mode} one")
        self.net = net.eval()
        self.arch = net.arch
        self.trajectories: Trajectories | None = None
        self.last_regressed = np.zeros((0, 2), dtype=np.int64)  # before projection, for analysis

    def reset(self, n_robots: int) -> None:
        super().reset(n_robots)
        self.trajectories = None
        self._last_goals: np.ndarray | None = None
        self._given_up: list[tuple[int, np.ndarray, int]] = []
        self.given_up: dict[int, np.ndarray] = {}

    def plan(self, ctx: PlanningContext) -> Assignment:
        res = ctx.map.geometry.resolution
        if abs(res - self.arch.cell_m) > 1e-9:
            raise NcmError(
                f"the {self.name} model was trained on {self.arch.cell_m} m cells ({self.arch.size}-cell window); "
                f"this map has {res} m cells (set mapping.cell_m={self.arch.cell_m} or train a model for it)"
            )
        cells = np.asarray(ctx.robot_cells, dtype=np.int64)
        if self.trajectories is None:
            self.trajectories = Trajectories(ctx.map.geometry, len(cells), self.arch.mark_radius)
        self.trajectories.add(cells)
        maps = self.robot_views(ctx)
        planes, orientation = self.observe(ctx, maps)
        action, log_prob, _ = self.net.act(planes, orientation, ctx.rng if self.sample else None)
        regressed = goal_cells(action, cells, self.arch.size)
        self.last_regressed = regressed
        self.remember_given_up(ctx, res)
        goals = self.project(regressed, cells, maps, ctx.map.geometry.shape, res)
        self._last_goals = goals.copy()
        if self.session is not None:
            self.session.decisions.append(Decision(
                int(ctx.step), np.packbits(planes.astype(bool), axis=-1), orientation, action, log_prob, self.arch.size,
            ))
        return Assignment(goals)

    def final_observation(self, occ: OccupancyMap, poses: np.ndarray, robot_maps) -> Decision:
        """The planes of an episode's end state (no action): PPO bootstraps a cut-off episode
        from its value. The trajectories gain the final cells; the planner is done after this."""
        cells = occ.geometry.world_to_cell(np.asarray(poses)[:, :2])
        if self.trajectories is None:
            self.trajectories = Trajectories(occ.geometry, len(cells), self.arch.mark_radius)
        self.trajectories.add(cells)
        end = PlanningContext(step=-1, map=occ, frontiers=None, robot_cells=cells, robot_poses=np.asarray(poses),
                              geodesic=None, previous=Assignment.none(len(cells)), goal_reached=np.zeros(len(cells), bool),
                              rng=None, robot_maps=robot_maps)
        planes, orientation = self.observe(end, self.robot_views(end))
        k = orientation.shape[1]
        return Decision(-1, np.packbits(planes.astype(bool), axis=-1), orientation,
                        np.zeros((len(planes), 2 * k), np.float32), 0.0, self.arch.size)

    def robot_views(self, ctx: PlanningContext) -> list[OccupancyMap]:
        """The map each robot plans on."""
        return [ctx.map] * len(ctx.robot_cells)

    def observe(self, ctx: PlanningContext, maps: list[OccupancyMap]) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def project(self, regressed: np.ndarray, cells: np.ndarray, maps: list[OccupancyMap],
                shape: tuple[int, int], res: float) -> np.ndarray:
        """Each robot's regressed goal moved onto a cell it can reach (``ncm_cli.ans.projection``).

        Two cases would leave a robot standing, where the release waits for the next cycle and a
        deterministic policy, given the same input, hands back the same goal forever:

        - the goal lands within ``min_goal_distance_m`` of the robot: it goes to the reachable
          frontier cell (explored, next to unknown) nearest the regressed point instead, keeping
          the direction the network chose; with no such cell it stays;
        - the robot gave up on its last goal (the local planner found no way, e.g. another robot
          plugs the corridor): goals within ``given_up_radius_m`` of it are kept out for
          ``given_up_memory_steps`` steps, as the loop does with frontier goals."""
        inflate = self.clearance_m / res
        near = self.min_goal_cells(res)
        keep_cells = self.given_up_radius_m / res
        reach: dict[tuple[int, bool], Reachability] = {}

        def reachability(occ: OccupancyMap, known: bool) -> Reachability:
            key = (id(occ), known)  # one per distinct map (ANS-Cen: the fused one) and kind
            if key not in reach:
                reach[key] = Reachability(occ, inflate, known=known)
            return reach[key]

        goals = np.empty_like(regressed)
        self.fallbacks = 0
        for i, (goal, cell, occ) in enumerate(zip(regressed, cells, maps)):
            if self.projection == "none":
                goals[i] = project_goal(goal, cell, None, "none", shape)
                continue
            avoid = self.given_up.get(i)
            r = reachability(occ, uses_known_space(self.projection))
            goals[i] = project_goal(goal, cell, r, self.projection, shape, avoid, keep_cells)
            if goals[i, 0] < 0 or np.hypot(*(goals[i] - cell)) >= near:
                continue
            edge = nearest_frontier(goal, cell, reachability(occ, True), near, avoid, keep_cells)
            if edge is not None:
                goals[i] = edge
                self.fallbacks += 1
        return goals

    def remember_given_up(self, ctx: PlanningContext, res: float) -> None:
        """Goals of the last plan that a robot left unreached (it gave up), by robot, for a while."""
        step = int(ctx.step)
        self._given_up = [(i, cell, s) for i, cell, s in self._given_up if step - s < self.given_up_memory]
        last = self._last_goals
        if last is not None and len(last) == len(ctx.robot_cells):
            for i, (goal, cell) in enumerate(zip(last, ctx.robot_cells)):
                if ctx.goal_reached[i] and goal[0] >= 0 and np.hypot(*(goal - cell)) * res > self.min_goal_m:
                    self._given_up.append((i, goal.copy(), step))
        self.given_up = {}
        for i, cell, _ in self._given_up:
            self.given_up.setdefault(i, []).append(cell)
        self.given_up = {i: np.array(c) for i, c in self.given_up.items()}

    def min_goal_cells(self, res: float) -> float:
        return self.min_goal_m / res


class ANSDeCenPlanner(ANSPlanner):
    name = "ans_decen"
    mode = "decen"
    per_robot_maps = True  # the episode loop keeps per-robot maps and hands them in ctx.robot_maps

    def robot_views(self, ctx: PlanningContext) -> list[OccupancyMap]:
        maps = getattr(ctx, "robot_maps", None)
        if maps is None or len(maps) != len(ctx.robot_cells):
            raise RuntimeError("ANS-DeCen needs the per-robot maps in ctx.robot_maps (the loop keeps them for per_robot_maps planners)")
        return list(maps)

    def observe(self, ctx, maps):
        planes = np.stack([
            robot_planes(m.explored, m.occupied, cell, traj, self.arch.size, self.arch.mark_radius)
            for m, cell, traj in zip(maps, ctx.robot_cells, self.trajectories.masks)
        ])
        return planes, orientation_bins(ctx.robot_poses[:, 2], self.arch.orientation_bins)[:, None]


class ANSCenPlanner(ANSPlanner):
    name = "ans_cen"
    mode = "cen"

    def __init__(self, cfg: DictConfig, net: ANSNet | None = None):
        super().__init__(cfg, net)
        # A planner group inside a whole config (``ncm eval``'s check_sweep builds every planner
        # before any worker or progress bar starts) knows the team: refuse a wrong one right here.
        root = cfg._get_root() if isinstance(cfg, DictConfig) else None
        robots = root.get("robots") if root is not None and root is not cfg else None
        if isinstance(robots, int) and not isinstance(robots, bool):
            self.check_team(robots)

    def reset(self, n_robots: int) -> None:
        self.check_team(n_robots)
        super().reset(n_robots)

    def check_team(self, n_robots: int) -> None:
        if int(n_robots) != self.arch.robots:
            source = self.model_path if self.model_path is not None else "the network in use"
            raise NcmError(
                f"the ANS-Cen model {source} was trained for a team of {self.arch.robots} robots, not {n_robots}; "
                f"train one with `ncm train planner=ans_cen robots={n_robots}` and pass planner.checkpoint=<run dir>"
            )

    def observe(self, ctx, maps):
        occ = ctx.map
        planes = team_planes(occ.explored, occ.occupied, np.asarray(ctx.robot_cells), self.trajectories.masks,
                             self.arch.size, self.arch.mark_radius)
        return planes[None], orientation_bins(ctx.robot_poses[:, 2], self.arch.orientation_bins)[None, :]
