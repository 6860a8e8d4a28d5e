"""``ncm bench plan``'s ANS rows: one whole ``plan()`` of ANS-Cen and of ANS-DeCen on the
benchmark's snapshot (``ncm_cli.ncm.bench``), beside NeuralCoMapping's and CoScan's. The command
hands ``ans_timers`` to ``ncm_cli.ncm.bench.bench_plan`` as its ``extra`` rows, so that the
NeuralCoMapping package needs nothing of this one.

A decision is: the input planes of the map (ANS-DeCen: one set per robot, from its own map), the
network's forward pass, and the goal projection (one reachability per map). The snapshot has one
fused map; ANS-DeCen's robots get a copy each, so that it pays for N maps as in an episode. The
network is the bundled (or ``planner.checkpoint``) model's where one fits the snapshot's team,
otherwise an untrained one of the configured architecture: the cost is the same.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import torch
from omegaconf import DictConfig

from ncm_cli.ans.io import load_net
from ncm_cli.ans.model import ANSNet
from ncm_cli.ans.planner import ANSCenPlanner, ANSDeCenPlanner, new_arch
from ncm_cli.errors import NcmError
from ncm_cli.planners.base import PlanningContext
from ncm_cli.types import OccupancyMap

PLANNERS = {"ans_cen": ANSCenPlanner, "ans_decen": ANSDeCenPlanner}


def bench_net(pcfg: DictConfig, kind: str, robots: int, cell_m: float) -> ANSNet:
    mode = "cen" if kind == "ans_cen" else "decen"
    try:
        net, _ = load_net(kind, pcfg.get("checkpoint"))
        if net.arch.robots == (robots if mode == "cen" else 1) and abs(net.arch.cell_m - cell_m) < 1e-9:
            return net
    except NcmError:
        pass
    torch.manual_seed(0)
    return ANSNet(new_arch(pcfg, mode, robots, cell_m)).eval()


def ans_planners(cfg: DictConfig, robots: int) -> dict:
    """kind -> a planner on ``bench_net``'s network, built from ``conf/planner/<kind>.yaml``."""
    from ncm_cli.config import compose

    out = {}
    for kind, cls in PLANNERS.items():
        pcfg = compose([f"planner={kind}"]).planner
        out[kind] = cls(pcfg, net=bench_net(pcfg, kind, robots, float(cfg.mapping.cell_m)))
    return out


def ans_timers(cfg: DictConfig, robots: int) -> Callable[[PlanningContext], dict]:
    """``ncm_cli.ncm.bench.ExtraRows`` of both ANS planners (``ans_planners``): on a snapshot's
    context, one context with a map per robot (``ans_context``) shared by both, each planner
    warmed up on it, then "ans_cen" / "ans_decen" -> one whole ``plan()`` on it."""
    planners = ans_planners(cfg, robots)

    def on(ctx: PlanningContext) -> dict:
        ans_ctx = ans_context(ctx)
        warm_up(planners, ans_ctx)
        return {kind: (lambda p=p: ans_plan(p, ans_ctx)) for kind, p in planners.items()}

    return on


def ans_context(ctx: PlanningContext) -> PlanningContext:
    """``ctx`` with one copy of its map per robot (ANS-DeCen's own maps)."""
    occ = ctx.map
    maps = tuple(OccupancyMap(occ.geometry, occ.explored.copy(), occ.occupied.copy()) for _ in range(len(ctx.robot_cells)))
    return replace(ctx, robot_maps=maps)


def ans_plan(planner, ctx: PlanningContext) -> None:
    planner.reset(len(ctx.robot_cells))
    planner.plan(ctx)


def warm_up(planners: dict, ctx: PlanningContext) -> None:
    for planner in planners.values():
        for _ in range(2):  # torch kernels, allocator
            ans_plan(planner, ans_context(ctx))
