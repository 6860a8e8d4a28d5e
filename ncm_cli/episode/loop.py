"""One episode: scene -> sim -> mapping -> frontiers -> global planner -> local planner ->
controller -> sim, until the map is complete, the step cap is hit, or no robot can move.

The loop only talks to the stages through their public functions and the dataclasses in
``ncm_cli.types``; it never knows which global planner runs. ``Episode`` is the loop in stepping
form, one plan at a time (the Gymnasium env hands the plans in from outside); ``run_episode``
drives it with the configured planner.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from types import SimpleNamespace
from typing import Protocol

import numpy as np
from omegaconf import DictConfig, OmegaConf

from ncm_cli import stop
from ncm_cli.config import robot_spec
from ncm_cli.controller import Controller
from ncm_cli.episode.metrics import longest_stall
from ncm_cli.errors import NcmError
from ncm_cli.frontiers import extract_frontiers, is_frontier
from ncm_cli.geodesic import GeodesicOracle, GeodesicSettings
from ncm_cli.local_planner import LocalPlanner
from ncm_cli.mapping import Mapper
from ncm_cli.planners import make_planner, planner_label
from ncm_cli.planners.base import GlobalPlanner, PlanningContext, ReplanEvents
from ncm_cli.scene import ground_truth_open, load_scene, sample_start_poses, scene_bin
from ncm_cli.sim import make_simulator
from ncm_cli.types import Action, Assignment, FrontierSet, GridGeometry, Observation, OccupancyMap, Scene


@dataclass
class EpisodeResult:
    scene: str
    area_m2: float
    size_bin: str
    planner: str
    robots: int
    seed: int
    sim: str
    steps: int
    coverage: float
    done_reason: str
    plan_ms_mean: float
    plan_ms_p95: float
    path_length_m: float
    collisions: int
    wall_s: float  # the whole episode, scene loading included
    loop_s: float  # the step loop alone (sim + mapping + planning)
    steps_to_90: int  # -1 when never reached
    steps_to_95: int
    overlap_ratio: float
    explored_m2: float
    plans: int
    longest_stall_steps: int  # the longest stretch gaining less than episode.stall_gain_pt of coverage
    goal_switches: float  # robots per plan whose unreached, still-frontier goal moved (episode.goal_switch_m)
    coverage_curve: list[float] = field(default_factory=list, repr=False)  # per step

    def row(self) -> dict:
        out = asdict(self)
        out.pop("coverage_curve")
        return out


class EpisodeObserver(Protocol):
    """Receives the loop's data (episode logs, live views). Every method is optional."""

    def on_reset(self, scene: Scene, cfg: DictConfig, obs: Observation, occ: OccupancyMap) -> None: ...
    def on_plan(self, step: int, frontiers: FrontierSet, assignment: Assignment) -> None: ...
    def on_step(self, step: int, obs: Observation, occ: OccupancyMap, waypoints: np.ndarray, metrics: dict) -> None: ...
    def on_end(self, result: EpisodeResult, occ: OccupancyMap, frontiers: FrontierSet) -> None: ...


def map_geometry(scene: Scene, cell_m: float) -> GridGeometry:
    """The fused map covers the whole scene at the mapping resolution, whatever its size."""
    width_m, height_m = scene.geometry.extent
    shape = (int(np.ceil(height_m / cell_m - 1e-9)), int(np.ceil(width_m / cell_m - 1e-9)))
    return GridGeometry(shape=shape, resolution=cell_m, origin=scene.geometry.origin)


def resample_mask(mask: np.ndarray, src: GridGeometry, dst: GridGeometry) -> np.ndarray:
    """A dst cell is set when more than half of the src cells inside it are set (a cell that
    is half wall is mapped occupied, so it must not count as open ground truth)."""
    rows, cols = np.nonzero(np.ones(src.shape, dtype=bool))
    centres = src.cell_to_world(np.stack([rows, cols], axis=1))
    target = dst.world_to_cell(centres)
    ok = dst.inside(target)
    flat = target[ok, 0] * dst.shape[1] + target[ok, 1]
    total = np.bincount(flat, minlength=dst.shape[0] * dst.shape[1])
    hits = np.bincount(flat, weights=mask.ravel()[ok].astype(np.float64), minlength=total.size)
    return ((hits * 2 > total) & (total > 0)).reshape(dst.shape)


def max_steps_for(cfg_episode: DictConfig, open_area_m2: float) -> int:
    return int(cfg_episode.max_steps_base + cfg_episode.max_steps_per_m2 * open_area_m2)


def cycle_rewards(steps: list[int], coverage: list[float], final_step: int, final_coverage: float,
                  area_m2: float, reward_step: float, reward_area: float) -> np.ndarray:
    """Reward of each planning cycle (from one decision to the next, the last one to the end):
    ``reward_step`` x steps + ``reward_area`` x new ground-truth open m2. PPO rollouts and the
    Gymnasium env both score cycles with it."""
    s = np.array([*steps, final_step], dtype=np.float64)
    c = np.array([*coverage, final_coverage], dtype=np.float64)
    return reward_step * np.diff(s) + reward_area * np.diff(c) * area_m2


FRONTIER_REACHABILITY = ("known", "optimistic")


def frontier_reachability(cfg: DictConfig) -> str:
    """``episode.frontier_reachability``; a config stored before the key existed ran optimistic."""
    value = str(cfg.episode.get("frontier_reachability", "optimistic"))
    if value not in FRONTIER_REACHABILITY:
        raise NcmError(f"episode.frontier_reachability={value!r} is not valid; choose one of: {', '.join(FRONTIER_REACHABILITY)}")
    return value


# Configs stored before these keys existed (a resumed run) get the values of conf/episode/default.yaml.
EPISODE_METRIC_DEFAULTS = {"stall_gain_pt": 0.1, "goal_switch_m": 1.0}


def check_episode_config(cfg: DictConfig) -> None:
    """Fail before any episode starts on a value the loop would only trip over later."""
    frontier_reachability(cfg)
    base, per_m2 = cfg.episode.max_steps_base, cfg.episode.max_steps_per_m2
    for key, value in (("max_steps_base", base), ("max_steps_per_m2", per_m2)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
            raise NcmError(f"episode.{key} must be a number >= 0, got {value!r}")
    if base + per_m2 <= 0:
        raise NcmError("the step cap episode.max_steps_base + episode.max_steps_per_m2 x area must be > 0; both are 0")
    for key, low in (("stall_gain_pt", "> 0"), ("goal_switch_m", ">= 0")):
        value = cfg.episode.get(key, EPISODE_METRIC_DEFAULTS[key])
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) \
                or value < 0 or (low == "> 0" and value == 0):
            raise NcmError(f"episode.{key} must be a number {low}, got {value!r}")
    plan_every = cfg.planner.get("plan_every")
    if isinstance(plan_every, bool) or not isinstance(plan_every, int) or plan_every < 0:
        raise NcmError(f"planner.plan_every must be a whole number of steps >= 0 (0: no timer), got {plan_every!r}")


def episode_rngs(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """(start poses, planner) streams of an episode seed."""
    start, planner = (np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(2))
    return start, planner


def check_starts(scene: Scene, cfg: DictConfig, seed: int) -> None:
    """Place the team as episode ``seed`` will, so that a team too large for the scene fails
    before a sweep starts (the placement is the episode's own: same streams, same call)."""
    sample_start_poses(scene, int(cfg.robots), episode_rngs(seed)[0], cfg)


class Episode:
    """The episode loop in stepping form, shared by ``run_episode`` and the Gymnasium env
    (``ncm_cli.envs``): ``start()`` runs the loop up to the first plan that falls due and returns
    its ``PlanningContext``; ``advance(assignment)`` hands that plan back and runs on to the next
    one. Both return ``None`` once the episode is over; ``result`` then holds its
    ``EpisodeResult``. ``close()`` ends an episode early (the simulator is closed either way).

    Whoever supplies the plans, ``planner`` says when an event-driven replan is due
    (``needs_replan``); it is built from ``cfg.planner`` when not given. The loop is a generator
    so that its state stays in local variables: the per-step work runs exactly as in one
    function, and a plan costs one ``yield``.
    """

    def __init__(self, cfg: DictConfig, scene_spec: str, seed: int, observer: EpisodeObserver | None = None,
                 planner: GlobalPlanner | None = None):
        self._wall_start = time.perf_counter()
        check_episode_config(cfg)
        self.cfg, self.seed, self.observer = cfg, int(seed), observer
        self.scene = load_scene(scene_spec, cfg)
        stop.raise_if_requested()  # scene loading and a large team's start placement take seconds
        self.n = int(cfg.robots)
        self.robot = robot_spec(cfg)
        start_rng, self.planner_rng = episode_rngs(seed)
        self.starts = sample_start_poses(self.scene, self.n, start_rng, cfg)
        stop.raise_if_requested()

        self.geometry = map_geometry(self.scene, float(cfg.mapping.cell_m))
        self.truth = resample_mask(ground_truth_open(self.scene, self.starts), self.scene.geometry, self.geometry)
        self.truth_cells = max(1, int(self.truth.sum()))
        self.area_m2 = self.truth_cells * self.geometry.resolution**2
        self.max_steps = max_steps_for(cfg.episode, self.area_m2)
        self.planner = make_planner(cfg.planner) if planner is None else planner
        self.result: EpisodeResult | None = None
        # The state at the last yield (or the end), for drivers that look beyond the context.
        self.step = 0
        self.occ: OccupancyMap | None = None
        self.obs: Observation | None = None
        self.robot_maps: tuple[OccupancyMap, ...] | None = None  # at the end, for per_robot_maps planners
        self._loop = self._run()
        self._started = False

    def start(self) -> PlanningContext | None:
        if self._started:
            raise RuntimeError("Episode.start() was already called")
        self._started = True
        return self._resume(None)

    def advance(self, assignment: Assignment) -> PlanningContext | None:
        return self._resume(assignment)

    def _resume(self, assignment: Assignment | None) -> PlanningContext | None:
        try:
            return self._loop.send(assignment)
        except StopIteration:
            return None

    def run(self) -> EpisodeResult:
        """The whole episode with ``self.planner`` making every plan; its ``EpisodeResult``."""
        try:
            ctx = self.start()
            while ctx is not None:
                ctx = self.advance(self.planner.plan(ctx))
        finally:
            self.close()  # a planner that raised leaves the loop suspended: close its simulator now
        return self.result

    def coverage(self) -> float:
        """Ground-truth open area seen so far, as a fraction (the loop's coverage)."""
        return self.occ.open_cells(within=self.truth) / self.truth_cells

    def close(self) -> None:
        self._loop.close()

    def _run(self):
        cfg, n, geometry, observer, planner = self.cfg, self.n, self.geometry, self.observer, self.planner
        truth, truth_cells, max_steps, planner_rng, seed = self.truth, self.truth_cells, self.max_steps, self.planner_rng, self.seed
        scene, cell_area = self.scene, geometry.resolution**2
        scratch = np.empty(truth.shape, dtype=bool)  # the coverage count's work array, reused every step
        sim = make_simulator(cfg)
        # A decentralised planner (ANS-DeCen) also gets one map per robot, and each robot's local
        # planner drives on its own map; the fused map stays the team's map for coverage and the end.
        per_robot = bool(getattr(planner, "per_robot_maps", False))
        privileged = bool(getattr(planner, "privileged", False))
        mapper = Mapper(geometry, self.robot, cfg.mapping, per_robot=per_robot)
        local = LocalPlanner(geometry, self.robot, cfg.planner, team_size=n)
        controller = Controller(cfg.controller, self.robot.motion)
        geodesic_settings = GeodesicSettings.from_cfg(cfg.geodesic)
        mapper.reset()
        local.reset()
        controller.reset(n)
        planner.reset(n)

        try:
            obs = sim.reset(scene, self.starts, seed)
            loop_start = time.perf_counter()
            occ = mapper.update(obs)
            if observer is not None and hasattr(observer, "on_reset"):
                observer.on_reset(scene, cfg, obs, occ)

            assignment = Assignment.none(n)
            frontiers = FrontierSet(np.zeros((0, 2), np.int64), np.zeros((0, 2), np.int64), np.zeros(0, np.int64))
            goal_reached = np.zeros(n, dtype=bool)
            plan_ms: list[float] = []
            coverage_curve: list[float] = []
            thresholds = [float(t) for t in cfg.episode.coverage_thresholds]
            first_reach = {t: -1 for t in thresholds}
            path_length = 0.0
            collisions = 0
            still_steps = 0
            done_reason = "max_steps"
            goal_reached_m = float(cfg.episode.goal_reached_m)
            plan_every = int(cfg.planner.plan_every)  # 0: no timer, events alone
            switch_cells = float(cfg.episode.get("goal_switch_m", EPISODE_METRIC_DEFAULTS["goal_switch_m"])) / geometry.resolution
            switches: list[int] = []  # per plan after the first
            min_gap = max(1, int(cfg.episode.min_replan_interval_steps))
            last_plan_step = None
            look_steps = np.zeros(n, dtype=np.int64)
            look_limit = int(cfg.episode.look_at_goal_steps)
            given_up = GivenUpGoals(int(cfg.episode.unreachable_goal_memory_steps))
            # Read once: an OmegaConf lookup costs microseconds, and the loop below makes ~30 a step.
            cfg_frontiers = SimpleNamespace(**OmegaConf.to_container(cfg.frontiers, resolve=True))
            replan_when_idle = bool(cfg.episode.replan_when_idle)
            stuck_limit = int(cfg.episode.stuck_steps)

            step = 0
            while True:
                stop.raise_if_requested()
                robot_cells = geometry.world_to_cell(obs.poses[:, :2])
                has_goal = assignment.has_goal()
                events = ReplanEvents(
                    step=step,
                    goal_reached=goal_reached.copy(),
                    goal_not_frontier=has_goal & ~_frontier_goals(occ, assignment, cfg_frontiers),
                    goals_left=int(has_goal.sum()),
                )
                due = last_plan_step is None or (plan_every > 0 and step - last_plan_step >= plan_every)
                # A robot that reached (or gave up on) its goal since the last plan waits for one; a
                # robot the planner left without a goal does not trigger a replan every step.
                idle = replan_when_idle and bool(goal_reached.any())
                # Event-driven replans (idle robots, planner events) wait a few steps after the last
                # plan: events come in bursts as a goal's surroundings are seen, and each plan costs FMM fields.
                settled = last_plan_step is not None and step - last_plan_step >= min_gap
                if due or (settled and (idle or planner.needs_replan(events))):
                    t0 = time.perf_counter()
                    frontiers, oracle = _reachable_frontiers(occ, robot_cells, cfg, geodesic_settings, given_up.active(step))
                    if frontiers.empty:
                        done_reason = "complete"
                        break
                    ctx = PlanningContext(
                        step=step, map=occ, frontiers=frontiers, robot_cells=robot_cells, robot_poses=obs.poses,
                        geodesic=oracle, previous=assignment, goal_reached=goal_reached.copy(), rng=planner_rng,
                        robot_maps=tuple(mapper.robot_maps()) if per_robot else None,
                        truth=truth if privileged else None,
                    )
                    self.step, self.occ, self.obs = step, occ, obs
                    previous = assignment
                    assignment = yield ctx
                    plan_ms.append((time.perf_counter() - t0) * 1000.0)
                    if last_plan_step is not None:
                        live = previous.has_goal() & ~goal_reached & ~events.goal_not_frontier
                        moved = np.abs(assignment.goals - previous.goals).max(axis=1) > switch_cells
                        switches.append(int((live & moved).sum()))
                    goal_reached[:] = False
                    last_plan_step = step
                    if observer is not None and hasattr(observer, "on_plan"):
                        observer.on_plan(step, frontiers, assignment)

                if step >= max_steps:
                    done_reason = "max_steps"
                    break

                waypoints = np.full((n, 2), np.nan)
                look = np.zeros(n, dtype=bool)
                own_maps = mapper.robot_maps(copy=False) if per_robot else None
                for i in range(n):
                    if not assignment.has_goal()[i] or goal_reached[i]:
                        continue
                    goal = assignment.goals[i]
                    goal_xy = geometry.cell_to_world(goal)
                    near_goal = np.hypot(*(goal_xy - obs.poses[i, :2])) < goal_reached_m
                    if not near_goal:
                        waypoint, status = local.next_waypoint(occ if own_maps is None else own_maps[i], i, robot_cells[i], goal)
                        if status == "ok":
                            waypoints[i] = geometry.cell_to_world(waypoint)
                            continue
                        if status == "blocked":
                            # Teammates plug the way (a large team's start cluster): the goal is
                            # fine, and giving it up would hide it from the whole team. Wait.
                            continue
                        near_goal = status == "reached"
                        if not near_goal:  # unreachable on the fine map though the coarse oracle said yes
                            given_up.add(tuple(int(v) for v in goal), step)
                    # A frontier right behind the robot is only explored once the camera faces it: turn
                    # to it before asking for a new goal, or the planner hands back the same one.
                    if near_goal and look_steps[i] < look_limit and is_frontier(occ, goal[None], cfg_frontiers)[0]:
                        waypoints[i], look[i] = goal_xy, True
                        look_steps[i] += 1
                        continue
                    goal_reached[i] = True
                    look_steps[i] = 0
                actions = controller.act(obs.poses, waypoints, obs.bumped, look_at=look)
                look_steps[look & (actions == Action.STAY)] = look_limit  # facing it already: done looking

                previous_poses = obs.poses
                obs = sim.step(actions)
                occ = mapper.update(obs)
                step += 1

                moved = np.hypot(*(obs.poses[:, :2] - previous_poses[:, :2]).T)
                turned = np.abs(np.angle(np.exp(1j * (obs.poses[:, 2] - previous_poses[:, 2]))))
                path_length += float(moved.sum())
                collisions += int(obs.bumped.sum())
                still_steps = still_steps + 1 if (moved.max() < 1e-4 and turned.max() < 1e-4) else 0
                coverage = occ.open_cells(within=truth, out=scratch) / truth_cells
                coverage_curve.append(coverage)
                for t in thresholds:
                    if first_reach[t] < 0 and coverage >= t:
                        first_reach[t] = step
                if observer is not None and hasattr(observer, "on_step"):
                    observer.on_step(step, obs, occ, waypoints, {"coverage": coverage, "collisions": collisions})
                # Nobody moved or turned for this long, while reachable frontiers remain: waiting
                # robots get new goals within a planning cycle, so this only happens when they cannot.
                if still_steps >= stuck_limit:
                    done_reason = "stuck"
                    break
            loop_s = time.perf_counter() - loop_start
        finally:
            sim.close()

        self.step, self.occ, self.obs = step, occ, obs
        self.robot_maps = tuple(mapper.robot_maps()) if per_robot else None  # the end state, for a learner's bootstrap
        result = EpisodeResult(
            scene=scene.name,
            area_m2=round(truth_cells * cell_area, 2),
            size_bin=scene_bin(scene),
            planner=planner_label(cfg.planner),
            robots=n,
            seed=int(seed),
            sim=str(cfg.sim.name),
            steps=step,
            coverage=round(coverage_curve[-1] if coverage_curve else occ.open_cells(within=truth) / truth_cells, 5),
            done_reason=done_reason,
            plan_ms_mean=round(float(np.mean(plan_ms)) if plan_ms else 0.0, 3),
            plan_ms_p95=round(float(np.percentile(plan_ms, 95)) if plan_ms else 0.0, 3),
            path_length_m=round(path_length, 3),
            collisions=collisions,
            wall_s=round(time.perf_counter() - self._wall_start, 3),
            loop_s=round(loop_s, 3),
            steps_to_90=first_reach.get(0.9, -1),
            steps_to_95=first_reach.get(0.95, -1),
            overlap_ratio=round(float(mapper.overlap_ratio()), 4),
            explored_m2=round(occ.open_cells() * cell_area, 2),
            plans=len(plan_ms),
            longest_stall_steps=longest_stall(
                coverage_curve, float(cfg.episode.get("stall_gain_pt", EPISODE_METRIC_DEFAULTS["stall_gain_pt"])) / 100.0),
            goal_switches=round(float(np.mean(switches)) if switches else 0.0, 3),
            coverage_curve=coverage_curve,
        )
        self.result = result
        if observer is not None and hasattr(observer, "on_end"):
            observer.on_end(result, occ, frontiers)


def run_episode(cfg: DictConfig, scene_spec: str, seed: int, observer: EpisodeObserver | None = None) -> EpisodeResult:
    with stop.deferred():  # a SIGTERM stops the episode at its next step (ncm_cli/stop.py says why)
        return Episode(cfg, scene_spec, seed, observer).run()


def _frontier_goals(occ: OccupancyMap, assignment: Assignment, cfg_frontiers: DictConfig) -> np.ndarray:
    has_goal = assignment.has_goal()
    out = np.zeros(len(has_goal), dtype=bool)
    if has_goal.any():
        out[has_goal] = is_frontier(occ, assignment.goals[has_goal], cfg_frontiers)
    return out


class GivenUpGoals:
    """Goals the local planner could not reach, kept out of planning for a while: the coarse
    global oracle can be more optimistic than the fine map, and the planner would pick them again."""

    def __init__(self, memory_steps: int):
        self.memory_steps = memory_steps
        self._since: dict[tuple[int, int], int] = {}

    def add(self, cell: tuple[int, int], step: int) -> None:
        self._since[cell] = step

    def active(self, step: int) -> np.ndarray:
        self._since = {c: s for c, s in self._since.items() if step - s < self.memory_steps}
        return np.array(list(self._since), dtype=np.int64).reshape(-1, 2)


def _reachable_frontiers(
    occ: OccupancyMap, robot_cells: np.ndarray, cfg: DictConfig, settings: GeodesicSettings, excluded: np.ndarray
) -> tuple[FrontierSet, GeodesicOracle]:
    """Frontiers that at least one robot can reach; none left means the map is complete.

    With ``episode.frontier_reachability: known`` a frontier must also be reachable without
    entering unknown space (``GeodesicOracle.reachable_through_known``); ``optimistic`` only asks
    for a finite optimistic geodesic, which counts frontiers seen through gaps too narrow to pass.

    Nodes in ``excluded`` (goals given up on) are left out; while such nodes are the only ones
    left the episode is not complete, so they come back once their memory expires."""
    frontiers = extract_frontiers(occ, cfg.frontiers)
    oracle = GeodesicOracle(occ, settings)
    if frontiers.empty:
        return frontiers, oracle
    node_d = oracle.matrix(robot_cells, frontiers.nodes)
    cell_d = np.min([oracle.distances(c, frontiers.cells) for c in robot_cells], axis=0)
    keep_nodes = np.isfinite(node_d).any(axis=0)
    keep_cells = np.isfinite(cell_d)
    if frontier_reachability(cfg) == "known":
        known = oracle.reachable_through_known(
            robot_cells, np.concatenate([frontiers.nodes, frontiers.cells]), float(cfg.episode.goal_reached_m)
        )
        keep_nodes &= known[: len(frontiers.nodes)]
        keep_cells &= known[len(frontiers.nodes) :]
    if len(excluded) and keep_nodes.sum() > 0:
        # Node representatives move a little as the map grows: match within one node size.
        node_cells = max(1, int(round(float(cfg.frontiers.node_m) / occ.geometry.resolution)))
        gap = np.abs(frontiers.nodes[:, None, :] - excluded[None, :, :]).max(axis=2)
        skip = (gap < node_cells).any(axis=1)
        if (keep_nodes & ~skip).any():
            keep_nodes &= ~skip
    reachable = FrontierSet(frontiers.cells[keep_cells], frontiers.nodes[keep_nodes], frontiers.node_sizes[keep_nodes])
    return reachable, oracle
