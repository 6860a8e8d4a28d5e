"""``ncm bench stages``: what one call of each stage of the loop costs, against its target.

Speed targets belong here and not in the unit tests, where a loaded machine makes them fail;
the tests check what the stages compute, on the same synthetic setups. Settings:
``bench.stages`` in conf/config.yaml.

- ``frontiers``: ``extract_frontiers`` ms per call on a square map of ``map_cells`` cells per
  side (600: an explored disc of radius 25 m with unknown pockets and lines of wall, a lot of
  frontier), and ``is_frontier`` us per call for 9 goals (the goal check of every step);
- ``local_planner``: ``LocalPlanner.next_waypoint`` ms per robot-step, amortised: one robot
  driven kinematically (discrete noisy moves, a bump cancels a forward move) for ``steps``
  steps on a map of 6 x 8 m rooms with 1 m doors, the walls revealed within 3.2 m of the robot
  as it goes, a new goal 4-6 m away every 25 steps (the global planner's cycle) or when one is
  reached or unreachable;
- ``mapping``: ``Mapper.update`` ms per robot per update: three robots' depth images of a 2.5D
  room of ``map_m`` metres (a wall and a box in view) fused into its map;
- ``scene``: the slowest procedural scene generation (every bin of ``bins``, seeds 0 to
  ``seeds - 1``), loading the ROS map ``rosmap``, and the refusals of ``starts_robots`` robots in
  ``starts_scene``, too many for it (80 in procedural:small:0: tried
  ``scene_loading.start_attempts`` times, then given up; 100 and 500: refused by area before any
  attempt), timed together.

Every figure is ``{"value", "cpu", "target", "met"}``: ``value`` is wall time (what the target
is about), ``cpu`` this process's CPU time over the same calls (steadier on a shared machine);
ms and us figures are means over the timed calls, after untimed warm-up calls (numba
compilation, caches). ``summary`` counts the targets met and names those missed. A missed
target is reported, not an error: the exit status stays 0.
"""

from __future__ import annotations

import time

import numpy as np
from omegaconf import DictConfig

from ncm_cli.config import robot_spec
from ncm_cli.errors import NcmError
from ncm_cli.types import Action, CameraSpec, GridGeometry, Observation, OccupancyMap


def _figure(wall: float, cpu: float, target: float) -> dict:
    return {"value": round(wall, 4), "cpu": round(cpu, 4), "target": float(target), "met": bool(wall <= target)}


def _positive(value, key: str) -> int:
    n = int(value)
    if n < 1:
        raise NcmError(f"bench.stages.{key} must be at least 1, got {value!r}")
    return n


# ------------------------------------------------------------------ frontiers


def frontier_map(side: int = 600) -> OccupancyMap:
    """A square map with a lot of frontier: an explored disc (radius 5/12 of the side), specks
    of unknown, unknown pockets in a regular pattern and lines of wall."""
    rng = np.random.default_rng(0)
    geom = GridGeometry(shape=(side, side), resolution=0.1, origin=(0.0, 0.0))
    yy, xx = np.mgrid[0:side, 0:side]
    c, r = side / 2, side * 250 / 600
    explored = ((yy - c) ** 2 + (xx - c) ** 2 < r**2) & (rng.random(geom.shape) < 0.995)
    explored &= ~((yy % 60 < 8) & (xx % 70 < 10))
    occupied = explored & ((yy % 50 == 0) | (xx % 50 == 0)) & (xx % 50 > 10)
    return OccupancyMap(geom, explored, occupied)


def bench_frontiers(cfg: DictConfig) -> dict:
    from ncm_cli.frontiers import extract_frontiers, is_frontier

    s = cfg.bench.stages.frontiers
    reps, checks = _positive(s.repeats, "frontiers.repeats"), _positive(s.checks, "frontiers.checks")
    occ = frontier_map(_positive(s.map_cells, "frontiers.map_cells"))
    fs = extract_frontiers(occ, cfg.frontiers)  # warm-up
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(reps):
        fs = extract_frontiers(occ, cfg.frontiers)
    wall, cpu = (time.perf_counter() - t0) / reps, (time.process_time() - c0) / reps
    goals = fs.nodes[:9]
    is_frontier(occ, goals, cfg.frontiers)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(checks):
        is_frontier(occ, goals, cfg.frontiers)
    check_wall, check_cpu = (time.perf_counter() - t0) / checks, (time.process_time() - c0) / checks
    return {
        "extract_ms": _figure(wall * 1e3, cpu * 1e3, float(s.target_ms)),
        "is_frontier_us": _figure(check_wall * 1e6, check_cpu * 1e6, float(s.check_target_us)),
        "setup": {"map_cells": occ.geometry.shape[0], "frontier_cells": len(fs.cells), "nodes": len(fs.nodes),
                  "goals_checked": len(goals), "repeats": reps, "checks": checks},
    }


# ------------------------------------------------------------------ local planner


def _clearance_m(walls: np.ndarray, xy: np.ndarray, res: float) -> np.ndarray:
    """Distance from points to the nearest wall *square* (exact geometry, not cell centres)."""
    cells = np.argwhere(walls)
    lo = cells[:, ::-1] * res
    d = np.maximum(np.maximum(lo[None] - xy[:, None], 0), xy[:, None] - (lo[None] + res))
    return np.hypot(d[..., 0], d[..., 1]).min(axis=1)


class _KinematicRobot:
    """Discrete moves with seeded noise; a forward move into a wall is cancelled (a bump)."""

    def __init__(self, walls, pose, robot, res, seed):
        self.walls, self.res, self.robot = walls, res, robot
        self.pose = np.array(pose, dtype=np.float64)
        self.rng = np.random.default_rng(seed)
        self.bumps = 0

    def step(self, action) -> bool:
        x, y, th = self.pose
        m = self.robot.motion
        if action == Action.FORWARD:
            d = m.forward_m + self.rng.normal(0, m.forward_noise_m)
            th2 = th + np.deg2rad(self.rng.normal(0, m.turn_noise_deg))
            nxt = np.array([x + d * np.cos(th2), y + d * np.sin(th2)])
            if _clearance_m(self.walls, nxt[None], self.res)[0] < self.robot.radius:
                self.bumps += 1
                return True
            self.pose = np.array([nxt[0], nxt[1], th2])
        elif action in (Action.LEFT, Action.RIGHT):
            sign = 1.0 if action == Action.LEFT else -1.0
            self.pose[2] = th + sign * np.deg2rad(m.turn_deg + self.rng.normal(0, m.turn_noise_deg))
        return False


def rooms_map(h: int = 300, w: int = 400) -> np.ndarray:
    """(h, w) walls: the border, and walls every 6 m (rows) and 8 m (columns) with 1 m doors."""
    walls = np.zeros((h, w), bool)
    walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = True
    for r in range(60, h, 60):
        walls[r, :] = True
        for c in range(20, w, 80):
            walls[r, c : c + 10] = False
    for c in range(80, w, 80):
        walls[:, c] = True
        for r in range(25, h, 60):
            walls[r : r + 10, c] = False
    return walls


def bench_local_planner(cfg: DictConfig) -> dict:
    from scipy import ndimage

    from ncm_cli.controller import Controller
    from ncm_cli.local_planner import OK, REACHED, LocalPlanner

    s = cfg.bench.stages.local_planner
    steps = _positive(s.steps, "local_planner.steps")
    h, w = (_positive(v, "local_planner.map_cells") for v in s.map_cells)
    res = 0.1
    robot = robot_spec(cfg)
    rng = np.random.default_rng(1)
    walls = rooms_map(h, w)
    geom = GridGeometry((h, w), res, (0.0, 0.0))
    free = np.argwhere(ndimage.distance_transform_edt(~walls) > 4)
    known = np.zeros((h, w), bool)  # revealed around the robot as it goes
    occ = OccupancyMap(geom, np.ones((h, w), bool), known)
    planner = LocalPlanner(geom, robot, cfg.planner)
    ctrl = Controller(cfg.controller, robot.motion)
    ctrl.reset(1)
    sim = _KinematicRobot(walls, (*geom.cell_to_world(free[rng.integers(len(free))]), 0.0), robot, res, seed=1)
    yy, xx = np.mgrid[0:h, 0:w]

    def new_goal(cell):
        d = np.hypot(*(free - cell).T) * res
        pick = np.flatnonzero((d > 4.0) & (d < 6.0))
        if len(pick) == 0:
            pick = np.arange(len(free))
        return free[rng.choice(pick)]

    goal = new_goal(geom.world_to_cell(sim.pose[:2]))
    wall = cpu = 0.0
    calls = since_goal = reached = 0
    bumped = False
    for _ in range(steps):
        cell = geom.world_to_cell(sim.pose[:2])
        r0, c0 = max(0, cell[0] - 32), max(0, cell[1] - 32)
        win = (slice(r0, cell[0] + 33), slice(c0, cell[1] + 33))
        known[win] |= walls[win] & ((yy[win] - cell[0]) ** 2 + (xx[win] - cell[1]) ** 2 <= 32**2)
        if since_goal >= 25:
            goal, since_goal = new_goal(cell), 0
        t0, c0_ = time.perf_counter(), time.process_time()
        wp, status = planner.next_waypoint(occ, 0, cell, goal)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0_
        calls += 1
        since_goal += 1
        if status != OK:
            reached += status == REACHED
            goal, since_goal = new_goal(cell), 0
            continue
        action = ctrl.act(sim.pose[None], geom.cell_to_world(wp)[None], np.array([bumped]))[0]
        bumped = sim.step(action)
    return {
        "ms_per_step": _figure(wall / calls * 1e3, cpu / calls * 1e3, float(s.target_ms)),
        "setup": {"map_cells": [h, w], "calls": calls, "fmm_fields": planner.fields_computed,
                  "goals_reached": int(reached), "bumps": sim.bumps},
    }


# ------------------------------------------------------------------ mapping


def render_depth(heights: np.ndarray, geom: GridGeometry, pose, cam: CameraSpec, step: float = 0.01) -> np.ndarray:
    """z-depth of a 2.5D world (``heights``: obstacle top per cell, solid from the floor up): each
    image column's planar ray marched in fine steps, per row the first sample below the top."""
    f = cam.focal_px
    right = (np.arange(cam.width) + 0.5 - cam.width / 2) / f
    down = (np.arange(cam.height) + 0.5 - cam.height / 2) / f
    t = np.arange(step, cam.far * np.sqrt(2.0) + step, step)
    x0, y0, th = pose
    depth = np.zeros((cam.height, cam.width), dtype=np.float32)
    for c in range(cam.width):
        bearing = th + np.arctan2(-right[c], 1.0)
        cells = geom.world_to_cell(np.stack([x0 + t * np.cos(bearing), y0 + t * np.sin(bearing)], axis=1))
        inside = geom.inside(cells)
        top = np.full(len(t), np.inf)
        top[inside] = heights[cells[inside, 0], cells[inside, 1]]
        z = t / np.sqrt(1.0 + right[c] ** 2)
        ray_h = cam.mount_height - down[:, None] * z[None, :]
        blocked = (ray_h <= top[None, :]) & (ray_h >= 0)
        first = np.where(blocked.any(axis=1), blocked.argmax(axis=1), -1)
        zc = np.where(first >= 0, z[np.maximum(first, 0)], np.inf)
        floor_z = np.where(down > 0, cam.mount_height / np.maximum(down, 1e-12), np.inf)
        zc = np.minimum(zc, floor_z)
        zc[(zc > cam.far) | (zc < cam.near)] = 0.0
        depth[:, c] = zc
    return depth


def mapping_observation(robot, side_m: float = 60.0):
    """(geometry, Observation): three robots near the middle of a ``side_m`` room, a wall 3 m
    east of the middle and a 1 x 1 m box 0.4 m high, each robot's depth rendered."""
    res = 0.1
    n = int(round(side_m / res))
    geom = GridGeometry(shape=(n, n), resolution=res, origin=(0.0, 0.0))
    heights = np.zeros(geom.shape)
    mid, mid_m = n // 2, n // 2 * res
    heights[:, mid + 30] = 2.5
    heights[mid - 50 : mid - 40, mid + 10 : mid + 20] = 0.4
    poses = np.array([[mid_m + 1.05, mid_m + 0.05, 0.1], [mid_m + 0.5, mid_m + 1.0, 0.8], [mid_m, mid_m - 1.0, -0.6]])
    depth = np.stack([render_depth(heights, geom, p, robot.camera) for p in poses])
    return geom, Observation(0, poses, depth, np.zeros(len(poses), bool))


def bench_mapping(cfg: DictConfig) -> dict:
    from ncm_cli.mapping import Mapper

    s = cfg.bench.stages.mapping
    reps = _positive(s.repeats, "mapping.repeats")
    robot = robot_spec(cfg)
    geom, obs = mapping_observation(robot, float(s.map_m))
    mapper = Mapper(geom, robot, cfg.mapping)
    for _ in range(3):  # warm-up: numba, allocator
        mapper.update(obs, copy=False)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(reps):
        occ = mapper.update(obs, copy=False)
    n = len(obs.poses)
    wall, cpu = (time.perf_counter() - t0) / reps / n, (time.process_time() - c0) / reps / n
    cam = robot.camera
    return {
        "update_ms_per_robot": _figure(wall * 1e3, cpu * 1e3, float(s.target_ms)),
        "setup": {"map_cells": list(geom.shape), "robots": n, "depth": [cam.height, cam.width], "repeats": reps,
                  "explored_m2": round(float(occ.explored.sum()) * geom.resolution**2, 1)},
    }


# ------------------------------------------------------------------ scenes and start poses


def bench_scene(cfg: DictConfig) -> dict:
    from ncm_cli.scene import load_scene, sample_start_poses

    s = cfg.bench.stages.scene
    seeds = _positive(s.seeds, "scene.seeds")
    bins = [str(b) for b in (s.bins if s.bins is not None else cfg.procedural.bins.keys())]
    slowest, slowest_cpu, which = 0.0, 0.0, None
    for name in bins:
        for seed in range(seeds):
            t0, c0 = time.perf_counter(), time.process_time()
            load_scene(f"procedural:{name}:{seed}", cfg)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            if wall >= slowest:
                slowest, slowest_cpu, which = wall, cpu, f"procedural:{name}:{seed}"
    out: dict = {"procedural_load_s": _figure(slowest, slowest_cpu, float(s.target_s))}
    setup: dict = {"procedural_slowest": which, "procedural_scenes": len(bins) * seeds}
    if s.rosmap is not None:
        t0, c0 = time.perf_counter(), time.process_time()
        load_scene(str(s.rosmap), cfg)
        out["rosmap_load_s"] = _figure(time.perf_counter() - t0, time.process_time() - c0, float(s.rosmap_target_s))
        setup["rosmap"] = str(s.rosmap)
    scene = load_scene(str(s.starts_scene), cfg)
    refused = []
    t0, c0 = time.perf_counter(), time.process_time()
    for n in s.starts_robots:
        try:
            sample_start_poses(scene, int(n), np.random.default_rng(0), cfg)
        except NcmError:
            refused.append(int(n))
    out["too_many_robots_s"] = _figure(time.perf_counter() - t0, time.process_time() - c0, float(s.starts_target_s))
    setup.update({"starts_scene": str(s.starts_scene), "starts_robots": [int(n) for n in s.starts_robots],
                  "starts_refused": refused})
    out["setup"] = setup
    return out


STAGES = {"frontiers": bench_frontiers, "local_planner": bench_local_planner, "mapping": bench_mapping,
          "scene": bench_scene}


def bench_stages(cfg: DictConfig, only: list[str] | None = None) -> dict:
    """{stage: {figure: {"value", "cpu", "target", "met"}, ..., "setup": {...}}, "summary": {...}}
    for the stages of ``only`` (default: all of ``STAGES``, in that order)."""
    names = list(STAGES) if not only else list(only)
    unknown = [n for n in names if n not in STAGES]
    if unknown:
        raise NcmError(f"unknown stage {', '.join(unknown)}; stages: {', '.join(STAGES)}")
    result = {name: STAGES[name](cfg) for name in names}
    figures = {f"{stage}.{key}": fig for stage, rec in result.items() for key, fig in rec.items() if key != "setup"}
    result["summary"] = {"met": sum(f["met"] for f in figures.values()), "figures": len(figures),
                         "missed": [k for k, f in figures.items() if not f["met"]]}
    return result


def bench_stages_cli(cfg: DictConfig, as_json: bool, only: list[str] | None = None) -> dict:
    """``ncm bench stages [--json]``: the figures as a table (or one JSON line)."""
    from ncm_cli.experiments.bench import _emit

    result = bench_stages(cfg, only)
    summary = result["summary"]
    _emit(result, as_json, f"ncm bench stages: cost per call against its target ({summary['met']} of "
                           f"{summary['figures']} met)")
    return result
