"""``ncm/Exploration-v0``: the planning-cycle decision of the episode loop as a Gymnasium env.

One ``step`` is one planning cycle: the action gives every robot a frontier goal, the loop
(``ncm_cli.episode.Episode``, the very code ``run_episode`` and the PPO rollouts run) drives the
robots with the local planner and controller until the next plan falls due, and the env returns
that plan's observation and the cycle's reward. When plans fall due is the loop's rule: every
``planner.plan_every`` steps, and earlier on the events that ``planner.replan_on_events`` and
``episode.replan_when_idle`` switch on. docs/gym.md has the spaces, reward, termination and seeding.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from omegaconf import DictConfig, ListConfig

from ncm_cli.config import compose
from ncm_cli.episode import Episode, check_episode_config, cycle_rewards
from ncm_cli.episode.loop import _reachable_frontiers
from ncm_cli.errors import NcmError
from ncm_cli.geodesic import GeodesicSettings
from ncm_cli.planners.base import PlanningContext
from ncm_cli.planners.classical import ClassicalPlanner
from ncm_cli.scene.sets import resolve_scene_set
from ncm_cli.types import Assignment, FrontierSet

# Map image channels (docs/gym.md).
EXPLORED, OCCUPIED, FRONTIER, ROBOTS = range(4)
CHANNELS = 4
# Seeds drawn for unseeded resets stay in the range every numpy seeding API accepts.
_SEED_LIMIT = 2**31 - 1
_FLOAT_MAX = float(np.finfo(np.float32).max)


class _AgentGoals(ClassicalPlanner):
    """The loop's planner while the agent decides: ``plan`` hands out the agent's goals, and the
    event triggers (``needs_replan``) are the classical planners' own, so that a cycle ends
    where it would under ``ncm eval`` with the same ``planner.*`` settings."""

    name = "agent"

    def __init__(self, cfg_planner: DictConfig):
        super().__init__(cfg_planner)
        self.indices = np.zeros(0, dtype=np.int64)

    def assign(self, ctx: PlanningContext) -> np.ndarray:
        return self.indices


class ExplorationEnv(gym.Env):
    """Multi-robot frontier exploration, one planning cycle per step.

    ``overrides``: Hydra overrides as on the command line (``["sim=grid", "robots=3"]``);
    ``cfg``: an already composed config instead (``ncm_cli.config.compose``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, overrides: list[str] | None = None, cfg: DictConfig | None = None, render_mode: str | None = None):
        if overrides is not None and cfg is not None:
            raise NcmError("give the env either overrides or a composed cfg, not both")
        if isinstance(overrides, str) or not isinstance(overrides, (list, tuple, ListConfig, type(None))):
            raise NcmError(f"overrides must be a list of key=value strings, got {type(overrides).__name__}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise NcmError(f"render_mode={render_mode!r} is not supported; choose one of: {', '.join(self.metadata['render_modes'])}")
        self.cfg = compose([str(o) for o in overrides or []]) if cfg is None else cfg
        if self.cfg.get("gym") is None:
            raise NcmError("the config has no gym section: compose it with ncm_cli.config.compose")
        check_episode_config(self.cfg)
        gcfg = self.cfg.gym
        self.n_robots = int(self.cfg.robots)
        self.map_size = int(gcfg.map_size)
        self.max_frontiers = int(gcfg.max_frontiers)
        for key, value in (("robots", self.n_robots), ("gym.map_size", self.map_size), ("gym.max_frontiers", self.max_frontiers)):
            if value < 1:
                raise NcmError(f"{key} must be at least 1, got {value}")
        self.scene_set = resolve_scene_set(str(gcfg.scenes), self.cfg) if gcfg.scenes not in (None, "") else None
        self.reward_step = float(self.cfg.train.reward_step)
        self.reward_area = float(self.cfg.train.reward_area)
        self.render_mode = render_mode

        n, f, s = self.n_robots, self.max_frontiers, self.map_size
        self.no_goal = f  # the action value that leaves a robot without a goal
        self.observation_space = spaces.Dict({
            "map": spaces.Box(0, 255, (CHANNELS, s, s), np.uint8),
            "poses": spaces.Box(np.array([[0.0, 0.0, -np.pi]] * n, np.float32), np.array([[1.0, 1.0, np.pi]] * n, np.float32)),
            "frontiers": spaces.Box(0.0, 1.0, (f, 2), np.float32),
            "frontier_sizes": spaces.Box(0, np.iinfo(np.int32).max, (f,), np.int32),
            "frontier_mask": spaces.MultiBinary(f),
            # A geodesic can be longer than the map side, so there is no natural upper bound.
            "distances": spaces.Box(-1.0, _FLOAT_MAX, (n, f), np.float32),
        })
        self.action_space = spaces.MultiDiscrete(np.full(n, f + 1, dtype=np.int64))

        self._goals = _AgentGoals(self.cfg.planner)
        self._geodesic = GeodesicSettings.from_cfg(self.cfg.geodesic)
        self.episode: Episode | None = None
        self.context: PlanningContext | None = None  # the plan now due (None once the episode ended)
        self.result = None  # the finished episode's EpisodeResult
        self._slots = np.zeros(0, dtype=np.int64)  # frontier node index of each filled slot
        self._coverage = 0.0
        self._final: tuple[FrontierSet, Any] | None = None  # frontiers and oracle after the last cycle
        self._reachable = np.zeros((self.n_robots, self.max_frontiers), dtype=bool)

    # ---- Gymnasium API -------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is None and self._np_random is None:
            seed = int(self.cfg.seed)  # ncm never seeds from the OS: an unseeded first reset is the config's seed
        super().reset(seed=seed)
        episode_seed = int(seed) if seed is not None else int(self.np_random.integers(_SEED_LIMIT))
        options = dict(options or {})
        unknown = sorted(set(options) - {"scene"})
        if unknown:
            raise NcmError(f"unknown reset option(s) {', '.join(map(repr, unknown))}; the env takes 'scene'")
        if "scene" in options:
            scene = str(options["scene"])
        elif self.scene_set is not None:
            scene = self.scene_set[int(self.np_random.integers(len(self.scene_set)))]
        else:
            scene = str(self.cfg.scene)
        self._close_episode()
        self.result = None
        self.episode = Episode(self.cfg, scene, episode_seed, planner=self._goals)
        self.context = self.episode.start()
        if self.context is None:
            self._close_episode()
            raise NcmError(f"scene {scene!r} (seed {episode_seed}) has no reachable frontier at the start: nothing to explore")
        self._coverage = self.episode.coverage()
        return self._observation(), self._info()

    def step(self, action):
        if self.episode is None or self.context is None:
            raise NcmError("the episode is over (or never started): call reset() first")
        indices, invalid = self._goal_indices(action)
        step_before, coverage_before = self.episode.step, self._coverage
        self._goals.indices = indices
        self.context = self.episode.advance(self._goals.plan(self.context))
        if self.context is None:
            self.result = self.episode.result
        self._coverage = self.episode.coverage()
        reward = float(cycle_rewards([step_before], [coverage_before], self.episode.step, self._coverage,
                                     self.episode.area_m2, self.reward_step, self.reward_area)[0])
        reason = self.result.done_reason if self.result is not None else None
        # Only a completed map ends the task; the step cap and "stuck" cut it short, and the
        # remaining map still has value (the PPO trainer bootstraps there too).
        terminated = reason == "complete"
        truncated = reason in ("max_steps", "stuck")
        obs = self._observation()
        info = self._info()
        info["invalid_goals"] = invalid
        return obs, reward, terminated, truncated, info

    def render(self):
        """(H, W, 3) uint8, north up, at map resolution: unknown grey, open white, occupied black,
        reachable frontier cells blue, robots red."""
        if self.render_mode != "rgb_array" or self.episode is None:
            return None
        occ = self.episode.occ
        image = np.full((*occ.explored.shape, 3), 128, dtype=np.uint8)
        image[occ.explored & ~occ.occupied] = 255
        image[occ.occupied] = 0
        cells = self._frontiers().cells
        image[cells[:, 0], cells[:, 1]] = (40, 90, 220)
        robots = occ.geometry.world_to_cell(self.episode.obs.poses[:, :2])
        ok = occ.geometry.inside(robots)
        image[robots[ok, 0], robots[ok, 1]] = (220, 30, 30)
        return image[::-1].copy()  # row 0 of the grid is the south edge

    def close(self):
        self._close_episode()
        super().close()

    # ---- helpers -------------------------------------------------------------------------

    def action_for(self, assignment: Assignment) -> np.ndarray:
        """The action that hands the robots these goals (e.g. a classical planner's plan of
        ``self.context``: baselines, imitation); a goal that is no filled slot's node means no goal."""
        action = np.full(self.n_robots, self.no_goal, dtype=np.int64)
        if self.context is None:
            return action
        slot_nodes = self.context.frontiers.nodes[self._slots]
        for i, goal in enumerate(np.asarray(assignment.goals, dtype=np.int64)):
            hit = np.flatnonzero((slot_nodes == goal).all(axis=1))
            if goal[0] >= 0 and len(hit):
                action[i] = hit[0]
        return action

    def _goal_indices(self, action) -> tuple[np.ndarray, int]:
        """Frontier node index per robot (-1: no goal) and how many robots named an empty slot."""
        try:
            values = np.asarray(action)
        except Exception:
            raise NcmError(f"action must be {self.n_robots} integers (a frontier slot per robot), got {action!r}") from None
        if values.shape != (self.n_robots,):
            raise NcmError(f"action must have shape ({self.n_robots},), one frontier slot per robot; got shape {values.shape}")
        if not (np.issubdtype(values.dtype, np.integer) or (np.issubdtype(values.dtype, np.floating) and np.all(values == np.round(values)))):
            raise NcmError(f"action must hold integers (frontier slots 0-{self.no_goal - 1}, {self.no_goal} = no goal); got {values.dtype}")
        values = values.astype(np.int64)
        if values.min() < 0 or values.max() > self.no_goal:
            raise NcmError(f"action values must be in 0-{self.no_goal} ({self.no_goal} = no goal); got {values.tolist()}")
        filled = values < len(self._slots)
        indices = np.full(self.n_robots, -1, dtype=np.int64)
        indices[filled] = self._slots[values[filled]]
        # An empty slot is read as "no goal" rather than refused: a space sample (a random
        # agent, Gymnasium's checker) names one often, and the action mask says which are filled.
        return indices, int((~filled & (values != self.no_goal)).sum())

    def _frontiers(self) -> FrontierSet:
        return self.context.frontiers if self.context is not None else self._final[0]

    def _close_episode(self) -> None:
        if self.episode is not None:
            self.episode.close()
        self.context = None

    def _frame(self) -> tuple[np.ndarray, float, int]:
        """Map origin (x, y), the image side in metres, and map cells per pixel side."""
        g = self.episode.geometry
        k = max(1, math.ceil(max(g.shape) / self.map_size))
        return np.asarray(g.origin, dtype=np.float64), self.map_size * k * g.resolution, k

    def _observation(self) -> dict[str, np.ndarray]:
        ep = self.episode
        occ, poses = ep.occ, ep.obs.poses
        if self.context is not None:
            frontiers, oracle, robot_cells = self.context.frontiers, self.context.geodesic, self.context.robot_cells
        else:
            self._final = self._final_frontiers()
            frontiers, oracle = self._final
            robot_cells = ep.geometry.world_to_cell(poses[:, :2])
        origin, side_m, k = self._frame()
        n, f, s = self.n_robots, self.max_frontiers, self.map_size

        distances = oracle.matrix(robot_cells, frontiers.nodes) if not frontiers.empty else np.zeros((n, 0))
        if len(frontiers.nodes) > f:
            nearest = np.sort(np.argsort(np.min(distances, axis=0), kind="stable")[:f])
            self._slots = nearest
        else:
            self._slots = np.arange(len(frontiers.nodes))
        m = len(self._slots)

        h, w = occ.explored.shape
        planes = np.zeros((3, s * k, s * k), dtype=np.float32)
        planes[EXPLORED, :h, :w] = occ.explored
        planes[OCCUPIED, :h, :w] = occ.occupied
        planes[FRONTIER, frontiers.cells[:, 0], frontiers.cells[:, 1]] = 1.0
        image = np.zeros((CHANNELS, s, s), dtype=np.uint8)
        # Area fractions, so a pixel of many cells says how much of it is explored / a wall.
        image[:3] = np.round(planes.reshape(3, s, k, s, k).mean(axis=(2, 4)) * 255.0).astype(np.uint8)
        px = np.clip(robot_cells // k, 0, s - 1)
        image[ROBOTS, px[:, 0], px[:, 1]] = 255  # max-pooled: a robot is never averaged away

        norm_poses = np.empty((n, 3), dtype=np.float32)
        norm_poses[:, :2] = np.clip((poses[:, :2] - origin) / side_m, 0.0, 1.0)
        norm_poses[:, 2] = np.angle(np.exp(1j * poses[:, 2]))
        node_xy = np.zeros((f, 2), dtype=np.float32)
        node_xy[:m] = np.clip((ep.geometry.cell_to_world(frontiers.nodes[self._slots]) - origin) / side_m, 0.0, 1.0)
        sizes = np.zeros(f, dtype=np.int32)
        sizes[:m] = frontiers.node_sizes[self._slots]
        mask = np.zeros(f, dtype=np.int8)
        mask[:m] = 1
        dist = np.full((n, f), -1.0, dtype=np.float32)
        chosen = distances[:, self._slots]
        dist[:, :m] = np.where(np.isfinite(chosen), np.minimum(chosen / side_m, _FLOAT_MAX), -1.0)
        self._reachable = dist >= 0
        return {"map": image, "poses": norm_poses, "frontiers": node_xy, "frontier_sizes": sizes,
                "frontier_mask": mask, "distances": dist}

    def _final_frontiers(self):
        """Frontiers for the observation after the last cycle. A completed map has none; a cut-short
        episode ended between plans, so they are found afresh as the loop would at its next plan."""
        ep = self.episode
        if self.result is not None and self.result.done_reason == "complete":
            empty = np.zeros((0, 2), np.int64)
            frontiers, oracle = FrontierSet(empty, empty, np.zeros(0, np.int64)), None
            return frontiers, oracle
        robot_cells = ep.geometry.world_to_cell(ep.obs.poses[:, :2])
        return _reachable_frontiers(ep.occ, robot_cells, self.cfg, self._geodesic, np.zeros((0, 2), np.int64))

    def _info(self) -> dict[str, Any]:
        ep = self.episode
        origin, side_m, k = self._frame()
        mask = np.zeros((self.n_robots, self.max_frontiers + 1), dtype=np.int8)
        mask[:, : self.max_frontiers] = self._reachable
        mask[:, self.no_goal] = 1
        frontiers = self._frontiers()
        return {
            "scene": ep.scene.name,
            "seed": ep.seed,
            "step": int(ep.step),
            "max_steps": int(ep.max_steps),
            "coverage": self._coverage,  # ground truth: for logging, not part of the observation
            "done_reason": self.result.done_reason if self.result is not None else None,
            "frontiers": len(frontiers.nodes),
            "frontiers_dropped": len(frontiers.nodes) - len(self._slots),
            "action_mask": mask,  # (robots, max_frontiers + 1): action_space.sample(mask=tuple(mask))
            "map_origin": origin,  # world (x, y) of the image's corner; positions are fractions of map_side_m
            "map_side_m": float(side_m),
            "map_cells_per_pixel": int(k),
        }
