"""``ncm bench learn``: what the PPO update costs per decision, the bulk of a training update.

The decisions are ``decisions`` synthetic snapshots (``train.bench`` in conf/train/default.yaml,
built like ``ncm bench plan``'s, seeds ``seed``, ``seed + 1``, ...) of a late planning cycle in a
large building: many frontier nodes and a long history, so the frontier x history-goal graph is
as large as it gets in training. Each repeat evaluates all of them in the PPO update's chunks
(``train.chunk_elements``) and back-propagates the policy loss, exactly as one mini-batch of
``ppo_update`` does for the actor. The figure is the median over ``repeats`` of the time per
decision; the critic (a small CNN) is left out.

The graphs are those a training run of this config learns on: the configured model's weights
(untrained where there is none) with a new model's graph inputs (``history_max_nodes``: the
configured value, or ``new_model_history_max_nodes`` while that is null), so the bounded
history shows here; ``planner.history_max_nodes=0`` times the unbounded graph.
"""

from __future__ import annotations

import time

import numpy as np
import torch
from omegaconf import DictConfig

from ncm_cli.errors import NcmError
from ncm_cli.geodesic import GeodesicSettings
from ncm_cli.ncm.bench import bench_planner, bench_snapshot, median_ms, snapshot_context
from ncm_cli.ncm.graph import build_graph, collate
from ncm_cli.ncm.planner import new_model_arch
from ncm_cli.train.batching import chunks, graph_cost, padded_actions


def bench_learn(cfg: DictConfig) -> dict:
    """{"learn_ms": {"actor_fwd_bwd_per_decision"}, "learn_cpu_ms": {...}, "snapshot": {...}}."""
    bench, pcfg = cfg.train.bench, cfg.planner
    n = int(bench.decisions)
    if n < 1:
        raise NcmError(f"train.bench.decisions={n} must be at least 1")
    planner = bench_planner(pcfg, new_model_arch(pcfg))
    settings = GeodesicSettings.from_cfg(cfg.geodesic)
    graphs, actions = [], []
    rng = np.random.default_rng(int(cfg.seed))
    for k in range(n):
        seed = int(cfg.seed) + k
        occ, frontiers, robots, history = bench_snapshot(
            cfg, str(pcfg.bench.scene), int(pcfg.bench.robots), int(bench.frontiers), int(bench.history_cycles),
            seed, float(pcfg.bench.explore_radius_m),
        )
        graph, _ = build_graph(snapshot_context(occ, frontiers, robots, settings, seed), history, planner.settings)
        graphs.append(graph)
        actions.append(planner.decide(graph, rng)[0])
    actor = planner.actor
    costs = np.array([graph_cost(g, actor.arch.heads, actor.arch.edge_hidden) for g in graphs], dtype=np.int64)
    groups = chunks(np.arange(n), costs, int(cfg.train.chunk_elements))

    def one_pass() -> None:
        for idx in groups:
            batch = collate([graphs[i] for i in idx])
            log_prob, entropy = actor.evaluate(batch, padded_actions([actions[i] for i in idx]))
            (-(log_prob.sum() + entropy.sum()) / n).backward()
        actor.zero_grad(set_to_none=True)

    actor.train()
    try:
        one_pass()  # warm-up: kernels, allocator
        wall, cpu = [], []
        for _ in range(max(1, int(bench.repeats))):
            t0, c0 = time.perf_counter(), time.process_time()
            one_pass()
            wall.append((time.perf_counter() - t0) / n)
            cpu.append((time.process_time() - c0) / n)
    finally:
        actor.eval()
    sizes = np.array([g.sizes() for g in graphs])
    return {
        "learn_ms": {"actor_fwd_bwd_per_decision": median_ms(wall)},
        "learn_cpu_ms": {"actor_fwd_bwd_per_decision": median_ms(cpu)},
        "snapshot": {
            "scene": str(pcfg.bench.scene),
            "decisions": n,
            "chunks": len(groups),
            "robots": int(sizes[:, 0].max()),
            "frontier_nodes": int(sizes[:, 1].max()),
            "history_robots_max": int(sizes[:, 2].max()),  # in the graphs, after the cap
            "history_goals_max": int(sizes[:, 3].max()),
            "history_max_nodes": planner.settings.history_max_nodes,
            "torch_threads": torch.get_num_threads(),
        },
    }


def bench_learn_cli(cfg: DictConfig, as_json: bool) -> dict:
    """``ncm bench learn [--json]``: the figures as a table (or one JSON line)."""
    from ncm_cli.experiments.bench import _emit

    result = bench_learn(cfg)
    snap = result["snapshot"]
    _emit(
        result,
        as_json,
        f"ncm bench learn: PPO actor forward + backward ms per decision, {snap['decisions']} decisions of "
        f"{snap['robots']} robots, {snap['frontier_nodes']} frontier nodes, up to "
        f"{snap['history_robots_max']}+{snap['history_goals_max']} history nodes ({snap['scene']})",
    )
    return result
