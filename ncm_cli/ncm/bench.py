"""``ncm bench plan``: global planning milliseconds per decision on two synthetic snapshots.

The snapshot (``planner.bench`` in conf/planner/ncm.yaml): a procedural scene explored around
random free points until it has at least ``frontiers`` frontier nodes (then exactly that many are
kept), ``robots`` robots near the first point, and ``history_cycles`` past cycles of history robots
and goals. ``large_map`` (``planner.bench.large_map``, null scene: left out): a map of office_g's
size late in an episode, explored outwards from the robots to ``explored_frac`` of its open area,
with a history of ``history_cycles`` cycles, thousands of nodes as in the real episode, where
the history's cost shows. Figures are medians over ``repeats`` runs (medians resist other
processes on the CPU):

- ``ncm_network``: graph tensors -> mGNN -> Sinkhorn -> assignment, distances already computed;
- ``ncm_total``: a fresh geodesic oracle (no cached fields) + the whole ``plan()``;
- ``coscan``: the same fresh oracle + CoScan's ``plan()``, for comparison;
- ``ans_cen`` / ``ans_decen``: the paper's learned baselines' whole ``plan()`` (input planes, the
  CNN, the goal projection; ANS-DeCen on one copy of the map per robot), which needs no geodesic
  field. This module knows no ANS: ``ncm bench plan`` hands ``bench_plan`` those rows as ``extra``
  (``ncm_cli.ans.bench.ans_timers``), timed in turn with the others.

``plan_ms`` is wall time, ``plan_cpu_ms`` this process's CPU time (what the wall time would be
on cores nobody else uses).

The network is the configured model's (planner.checkpoint, default the bundled one) with the
configured graph inputs: ``planner.history_max_nodes=64`` times the same weights on the bounded
graph, which the planner itself would refuse for a model trained without that cap (a benchmark
times cost, not decisions). Without a model file the network runs with untrained weights: the
cost is the same.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from ncm_cli.errors import NcmError
from ncm_cli.frontiers import extract_frontiers
from ncm_cli.geodesic import GeodesicOracle, GeodesicSettings
from ncm_cli.ncm.graph import History, build_graph
from ncm_cli.ncm.io import check_arch, load_actor_state, read_payload, resolve_model_path
from ncm_cli.ncm.model import Actor, Arch
from ncm_cli.ncm.planner import NeuralCoMappingPlanner, new_model_arch
from ncm_cli.planners.base import PlanningContext
from ncm_cli.types import Assignment, FrontierSet, OccupancyMap

# Planners timed beside NeuralCoMapping's and CoScan's (``bench_plan``'s ``extra``; the command
# gives ``ncm_cli.ans.bench.ans_timers``). Called once with the config and the team size, before any
# timing, it returns a function that, on each snapshot's context, prepares and warms up its planners
# and returns kind -> one whole decision on that context.
ExtraRows = Callable[[DictConfig, int], Callable[[PlanningContext], dict[str, Callable[[], object]]]]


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
    robots, history = robots_and_history(occ, centres[0], n_robots, cycles, cfg, rng)
    return occ, frontiers, robots, history


def grown_snapshot(cfg: DictConfig, spec: str, n_robots: int, n_frontiers: int, explored_frac: float,
                   cycles: int, seed: int, radius_m: float):
    """Like ``bench_snapshot``, but the explored area grows outwards from the robots' start (each
    disc centred within two radii of an earlier one, off the explored area where possible) until it
    holds ``explored_frac`` of the open area, as a team's map does late in an episode. At most
    ``n_frontiers`` frontier nodes are kept, with their own cells (CoScan clusters cells)."""
    from ncm_cli.episode import map_geometry, resample_mask
    from ncm_cli.scene import load_scene

    if not 0.0 < explored_frac <= 1.0:
        raise NcmError(f"planner.bench.large_map.explored_frac must be in (0, 1], got {explored_frac}")
    rng = np.random.default_rng(seed)
    scene = load_scene(spec, cfg)
    geometry = map_geometry(scene, float(cfg.mapping.cell_m))
    solid = resample_mask(~scene.free, scene.geometry, geometry)
    free = ~solid
    n_free = int(free.sum())
    r = int(np.ceil(radius_m / geometry.resolution))
    yy, xx = np.mgrid[-2 * r : 2 * r + 1, -2 * r : 2 * r + 1]
    disc, reach = yy**2 + xx**2 <= r * r, yy**2 + xx**2 <= 4 * r * r
    explored = np.zeros(geometry.shape, dtype=bool)
    near = np.zeros(geometry.shape, dtype=bool)  # within two radii of a centre: where the next may go
    h, w = geometry.shape

    def stamp(mask, c, shape):
        r0, c0 = c[0] - 2 * r, c[1] - 2 * r
        a0, b0 = max(0, r0), max(0, c0)
        a1, b1 = min(h, r0 + shape.shape[0]), min(w, c0 + shape.shape[1])
        mask[a0:a1, b0:b1] |= shape[a0 - r0 : a1 - r0, b0 - c0 : b1 - c0]

    free_cells = np.argwhere(free)
    centre = first = free_cells[rng.integers(len(free_cells))]
    while True:
        stamp(explored, centre, disc)
        stamp(near, centre, reach)
        if (explored & free).sum() >= explored_frac * n_free:
            break
        options = np.argwhere(near & free & ~explored)
        if len(options) == 0:  # the reachable part is all seen: jump anywhere unseen
            options = np.argwhere(free & ~explored)
            if len(options) == 0:
                break
        centre = options[rng.integers(len(options))]
    occ = OccupancyMap(geometry, explored.copy(), explored & solid)
    frontiers = extract_frontiers(occ, cfg.frontiers)
    if len(frontiers.nodes) == 0:
        raise NcmError(f"bench scene {spec} explored to {explored_frac} has no frontier left; lower explored_frac")
    if len(frontiers.nodes) > n_frontiers:
        keep = np.sort(rng.choice(len(frontiers.nodes), n_frontiers, replace=False))
        k = max(1, int(round(float(cfg.frontiers.node_m) / geometry.resolution)))
        kept_blocks = {tuple(b) for b in (frontiers.nodes[keep] // k).tolist()}
        own = np.array([tuple(b) in kept_blocks for b in (frontiers.cells // k).tolist()], dtype=bool)
        frontiers = FrontierSet(frontiers.cells[own], frontiers.nodes[keep], frontiers.node_sizes[keep])
    robots, history = robots_and_history(occ, first, n_robots, cycles, cfg, rng)
    return occ, frontiers, robots, history


def robots_and_history(occ, start_cell, n_robots: int, cycles: int, cfg: DictConfig, rng: np.random.Generator):
    """Robots among the open cells nearest ``start_cell``, and a history of ``cycles`` past
    plans with robot cells and goals anywhere on the open area."""
    open_cells = np.argwhere(occ.open)
    near = open_cells[np.argsort(((open_cells - start_cell) ** 2).sum(axis=1))[: max(50, 10 * n_robots)]]
    robots = near[rng.choice(len(near), n_robots, replace=False)]
    history = History(float(cfg.planner.history_cell_m))
    res = occ.geometry.resolution
    for _ in range(cycles):
        history.add_robots(open_cells[rng.integers(len(open_cells), size=n_robots)], res)
        history.add_goals(open_cells[rng.integers(len(open_cells), size=n_robots)], res)
    return robots.astype(np.int64), history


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


def bench_actor(pcfg: DictConfig, arch: Arch | None = None) -> Actor:
    """The configured model's weights in an actor with the configured graph inputs (``arch``:
    those of that one instead). Graph inputs change no weight, so the weights fit any of them.
    Where there is no model file, or it holds another architecture, an untrained actor of the
    configured one: the cost is the same."""
    wanted = arch or Arch.from_cfg(pcfg)
    iters, dustbin = int(pcfg.sinkhorn_iters), float(pcfg.dustbin_init)
    untrained = arch or new_model_arch(pcfg)
    if wanted.affinity == "geodesic":
        return Actor(untrained, iters, dustbin)
    try:
        path = resolve_model_path(pcfg.checkpoint)
        payload = read_payload(path)
        saved = Arch.from_dict(payload["arch"])
        graph_inputs = {
            "dist_clip": max(wanted.dist_clip, saved.dist_clip),
            "history_max_nodes": saved.history_max_nodes if wanted.history_max_nodes is None else wanted.history_max_nodes,
        }
        runs = replace(wanted, **graph_inputs)
        check_arch(replace(saved, **graph_inputs).to_dict(), runs, path)  # the rest must be the file's
        actor = Actor(runs, iters, dustbin)
        load_actor_state(actor, payload["actor"], path)
    except (NcmError, KeyError, TypeError, ValueError):
        return Actor(untrained, iters, dustbin)
    return actor.eval()


def bench_planner(pcfg: DictConfig, arch: Arch | None = None) -> NeuralCoMappingPlanner:
    """A planner on ``bench_actor``'s network, with its graph inputs."""
    actor = bench_actor(pcfg, arch)
    pcfg = copy.deepcopy(pcfg)
    pcfg.history_max_nodes = actor.arch.history_max_nodes
    pcfg.dist_clip = actor.arch.dist_clip
    return NeuralCoMappingPlanner(pcfg, actor=actor)


def time_case(cfg: DictConfig, planner: NeuralCoMappingPlanner, coscan, snapshot, repeats: int, seed: int,
              extra: Callable[[PlanningContext], dict[str, Callable[[], object]]] | None = None) -> dict:
    """{"plan_ms", "plan_cpu_ms", "snapshot"} of the figures on one snapshot, run in turn
    (``extra``: what an ``ExtraRows`` returned, whose rows are timed beside them)."""
    occ, frontiers, robots, history = snapshot
    settings = GeodesicSettings.from_cfg(cfg.geodesic)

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
    if extra is not None:
        rows = extra(snapshot_context(occ, frontiers, robots, settings, seed))
        runs.update({kind: (lambda r, fn=fn: fn()) for kind, fn in rows.items()})
    wall: dict[str, list[float]] = {k: [] for k in runs}
    cpu: dict[str, list[float]] = {k: [] for k in runs}
    for r in range(max(1, repeats)):
        for key, fn in runs.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fn(r)
            wall[key].append(time.perf_counter() - t0)
            cpu[key].append(time.process_time() - c0)
    nr, nf, nw, ng = graph.sizes()
    return {
        "plan_ms": {k: median_ms(v) for k, v in wall.items()},
        # CPU time of this process: the same figures, less what other processes took from it.
        "plan_cpu_ms": {k: median_ms(v) for k, v in cpu.items()},
        "snapshot": {
            "robots": nr,
            "frontier_nodes": nf,
            "frontier_cells": len(frontiers.cells),
            "explored_m2": round(float(occ.explored.sum()) * occ.geometry.resolution**2, 1),
            "history_robots": len(history.cells("w")),  # stored, before the cap
            "history_goals": len(history.cells("g")),
            "graph_history_robots": nw,  # in the graph, after it
            "graph_history_goals": ng,
            "history_max_nodes": planner.settings.history_max_nodes,
        },
    }


def bench_plan(cfg: DictConfig, extra: ExtraRows | None = None) -> dict:
    """{"plan_ms": {"ncm_network", "ncm_total", "coscan", + ``extra``'s kinds}, "plan_cpu_ms": {...},
    "snapshot": {...}, "large_map": the same records on the large snapshot (when ``large_map.scene`` is set)}.
    ``ncm bench plan`` passes ``extra=ncm_cli.ans.bench.ans_timers`` ("ans_cen", "ans_decen")."""
    from ncm_cli.config import compose
    from ncm_cli.planners import make_planner

    if cfg.planner.get("name") != "ncm":
        cfg = OmegaConf.merge(cfg, {"planner": compose(["planner=ncm"]).planner})
    pcfg = cfg.planner
    bench = pcfg.bench
    seed = int(cfg.seed)
    large = bench.get("large_map")
    large = large if large is not None and large.get("scene") is not None else None
    repeats = int(bench.repeats), int(large.repeats) if large is not None else 0  # bad values fail before any work
    planner = bench_planner(pcfg)
    coscan = make_planner(compose(["planner=coscan"]).planner)
    snapshot = bench_snapshot(
        cfg, str(bench.scene), int(bench.robots), int(bench.frontiers), int(bench.history_cycles), seed,
        float(bench.explore_radius_m),
    )
    rows = extra(cfg, int(bench.robots)) if extra is not None else None
    out = time_case(cfg, planner, coscan, snapshot, repeats[0], seed, rows)
    out["snapshot"] = {"scene": str(bench.scene), **out["snapshot"], "torch_threads": torch.get_num_threads()}
    if large is not None:
        snapshot = grown_snapshot(
            cfg, str(large.scene), int(bench.robots), int(large.frontiers), float(large.explored_frac),
            int(large.history_cycles), seed, float(bench.explore_radius_m),
        )
        out["large_map"] = time_case(cfg, planner, coscan, snapshot, repeats[1], seed, rows)
        out["large_map"]["snapshot"] = {"scene": str(large.scene), **out["large_map"]["snapshot"]}
    return out


def _coscan_plan(coscan, ctx):
    coscan.reset(len(ctx.robot_cells))
    return coscan.plan(ctx)


def bench_plan_cli(cfg: DictConfig, as_json: bool, extra: ExtraRows | None = None) -> dict:
    """``ncm bench plan [--json]``: the figures as a table (or one JSON line); ``extra`` as in ``bench_plan``."""
    from ncm_cli.experiments.bench import _emit

    result = bench_plan(cfg, extra)
    snap = result["snapshot"]
    shown = dict(result)
    if not as_json and "large_map" in shown:  # the table has one level of groups
        shown.update({f"large_map.{k}": v for k, v in shown.pop("large_map").items()})
    _emit(
        shown,
        as_json,
        f"ncm bench plan: ms per decision, {snap['robots']} robots, {snap['frontier_nodes']} frontier nodes, "
        f"{snap['history_robots']}+{snap['history_goals']} history nodes ({snap['scene']})"
        + (f"; large_map: {result['large_map']['snapshot']['scene']}" if "large_map" in result else ""),
    )
    return result
