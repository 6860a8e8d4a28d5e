"""``ncm bench plan``: global planning milliseconds per decision on one synthetic snapshot.

The snapshot (``planner.bench`` in conf/planner/ncm.yaml): a procedural scene explored around
random free points until it has at least ``frontiers`` frontier nodes (then exactly that many are
kept), ``robots`` robots near the first point, and ``history_cycles`` past cycles of history robots
and goals. Figures are medians over ``repeats`` runs (medians resist other processes on the CPU):

- ``ncm_network``: graph tensors -> mGNN -> Sinkhorn -> assignment, distances already computed;
- ``ncm_total``: a fresh geodesic oracle (no cached fields) + the whole ``plan()``;
- ``coscan``: the same fresh oracle + CoScan's ``plan()``, for comparison.

``plan_ms`` is wall time, ``plan_cpu_ms`` this process's CPU time (what the wall time would be
on cores nobody else uses).

Without a trained model the network runs with untrained weights: the cost is the same.
"""

from __future__ import annotations

import time

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from ncm_cli.errors import NcmError
from ncm_cli.frontiers import extract_frontiers
from ncm_cli.geodesic import GeodesicOracle, GeodesicSettings
from ncm_cli.ncm.graph import History, build_graph
from ncm_cli.ncm.planner import NeuralCoMappingPlanner, actor_from_cfg
from ncm_cli.planners.base import PlanningContext
from ncm_cli.types import Assignment, FrontierSet, OccupancyMap


def bench_snapshot(cfg: DictConfig, spec: str, n_robots: int, n_frontiers: int, cycles: int, seed: int,
                   radius_m: float = 3.0):
    """(OccupancyMap, FrontierSet with ``n_frontiers`` nodes, (N, 2) robot cells, History)."""
    from ncm_cli.episode import map_geometry, resample_mask
    from ncm_cli.scene import load_scene

    rng = np.random.default_rng(seed)
    scene = load_scene(spec, cfg)
    geometry = map_geometry(scene, float(cfg.mapping.cell_m))
    solid = resample_mask(~scene.free, scene.geometry, geometry)
    free_cells = np.argwhere(~solid)
    yy, xx = np.mgrid[: geometry.shape[0], : geometry.shape[1]]
    radius = radius_m / geometry.resolution  # the "sensor range" around each explored point
    explored = np.zeros(geometry.shape, dtype=bool)
    centres = []
    frontiers = None
    for _ in range(200):
        c = free_cells[rng.integers(len(free_cells))]
        centres.append(c)
        explored |= (yy - c[0]) ** 2 + (xx - c[1]) ** 2 <= radius**2
        occ = OccupancyMap(geometry, explored.copy(), explored & solid)
        frontiers = extract_frontiers(occ, cfg.frontiers)
        if len(frontiers.nodes) >= n_frontiers:
            break
    if frontiers is None or len(frontiers.nodes) < n_frontiers:
        raise NcmError(f"bench scene {spec} has fewer than {n_frontiers} frontier nodes; use a larger scene")
    keep = np.sort(rng.choice(len(frontiers.nodes), n_frontiers, replace=False))
    frontiers = FrontierSet(frontiers.cells, frontiers.nodes[keep], frontiers.node_sizes[keep])
    open_cells = np.argwhere(occ.open)
    near = open_cells[np.argsort(((open_cells - centres[0]) ** 2).sum(axis=1))[: max(50, 10 * n_robots)]]
    robots = near[rng.choice(len(near), n_robots, replace=False)]
    history = History(float(cfg.planner.history_cell_m))
    res = geometry.resolution
    for _ in range(cycles):
        history.add_robots(open_cells[rng.integers(len(open_cells), size=n_robots)], res)
        history.add_goals(open_cells[rng.integers(len(open_cells), size=n_robots)], res)
    return occ, frontiers, robots.astype(np.int64), history


def snapshot_context(occ, frontiers, robots, settings, seed) -> PlanningContext:
    xy = occ.geometry.cell_to_world(robots)
    return PlanningContext(
        step=0,
        map=occ,
        frontiers=frontiers,
        robot_cells=robots,
        robot_poses=np.concatenate([xy, np.zeros((len(robots), 1))], axis=1),
        geodesic=GeodesicOracle(occ, settings),
        previous=Assignment.none(len(robots)),
        goal_reached=np.zeros(len(robots), dtype=bool),
        rng=np.random.default_rng(seed),
    )


def median_ms(samples: list[float]) -> float:
    return round(float(np.median(samples)) * 1000.0, 3)


def bench_planner(pcfg: DictConfig) -> NeuralCoMappingPlanner:
    """The configured model, or an untrained one of its architecture where there is none: the
    cost is the same."""
    try:
        return NeuralCoMappingPlanner(pcfg)
    except NcmError:
        return NeuralCoMappingPlanner(pcfg, actor=actor_from_cfg(pcfg))


def bench_plan(cfg: DictConfig) -> dict:
    """{"plan_ms": {"ncm_network", "ncm_total", "coscan"}, "plan_cpu_ms": {...}, "snapshot": {...}}."""
    from ncm_cli.config import compose
    from ncm_cli.planners import make_planner

    if cfg.planner.get("name") != "ncm":
        cfg = OmegaConf.merge(cfg, {"planner": compose(["planner=ncm"]).planner})
    pcfg = cfg.planner
    bench = pcfg.bench
    repeats = max(1, int(bench.repeats))
    seed = int(cfg.seed)
    occ, frontiers, robots, history = bench_snapshot(
        cfg, str(bench.scene), int(bench.robots), int(bench.frontiers), int(bench.history_cycles), seed,
        float(bench.explore_radius_m),
    )
    settings = GeodesicSettings.from_cfg(cfg.geodesic)
    planner = bench_planner(pcfg)
    coscan = make_planner(compose(["planner=coscan"]).planner)

    def ncm_plan(ctx):
        planner.reset(len(robots))
        planner.history = history.copy()
        return planner.plan(ctx)

    graph, _ = build_graph(snapshot_context(occ, frontiers, robots, settings, seed), history, planner.settings)
    rng = np.random.default_rng(seed)
    for _ in range(2):  # warm-up: torch kernels, allocator
        planner.decide(graph, rng)
    runs = {
        "ncm_network": lambda r: planner.decide(graph, rng),
        "ncm_total": lambda r: ncm_plan(snapshot_context(occ, frontiers, robots, settings, seed + r)),
        "coscan": lambda r: _coscan_plan(coscan, snapshot_context(occ, frontiers, robots, settings, seed + r)),
    }
    wall: dict[str, list[float]] = {k: [] for k in runs}
    cpu: dict[str, list[float]] = {k: [] for k in runs}
    for r in range(repeats):
        for key, fn in runs.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fn(r)
            wall[key].append(time.perf_counter() - t0)
            cpu[key].append(time.process_time() - c0)
    return {
        "plan_ms": {k: median_ms(v) for k, v in wall.items()},
        # CPU time of this process: the same figures, less what other processes took from it.
        "plan_cpu_ms": {k: median_ms(v) for k, v in cpu.items()},
        "snapshot": {
            "scene": str(bench.scene),
            "robots": len(robots),
            "frontier_nodes": len(frontiers.nodes),
            "history_robots": len(history.cells("w")),
            "history_goals": len(history.cells("g")),
            "torch_threads": torch.get_num_threads(),
        },
    }


def _coscan_plan(coscan, ctx):
    coscan.reset(len(ctx.robot_cells))
    return coscan.plan(ctx)


def bench_plan_cli(cfg: DictConfig, as_json: bool) -> dict:
    """``ncm bench plan [--json]``: the figures as a table (or one JSON line)."""
    from ncm_cli.experiments.bench import _emit

    result = bench_plan(cfg)
    snap = result["snapshot"]
    _emit(
        result,
        as_json,
        f"ncm bench plan: ms per decision, {snap['robots']} robots, {snap['frontier_nodes']} frontier nodes, "
        f"{snap['history_robots']}+{snap['history_goals']} history nodes ({snap['scene']})",
    )
    return result
