"""The mGNN's input graph, built from one planning snapshot, and its padded batches.

Four node sets: robots (r), frontier nodes (f), history robots (w: robot cells at the start of
each past planning cycle) and history goals (g: goals chosen in past cycles). A node's input is
its (x, y) position scaled by the longer side of the map to [-1, 1] plus its type (added by the
model). Edge inputs are geodesic metres / ``dist_scale_m`` clipped at ``dist_clip``, for the
three cross graphs robot-frontier, robot-history-robot and frontier-history-goal. A
robot-frontier pair the robot cannot reach is masked (it never gets probability); unreachable
history pairs keep the clip value, since they only inform.

The history sets grow with every planning cycle (thousands of nodes late on a 2,900 m2 map), and
the network's cost with them: attention within each set is quadratic in its size, and the
frontier x history-goal edges are the largest cross graph. ``history_max_nodes`` bounds each set
in the graph: past the cap the history is de-duplicated again on coarser cells
(``History.cells``), so the graph still marks every region the team has been in, at a
resolution that shrinks with the explored area, instead of forgetting the oldest places (a
recency window) or some places at random.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import fields as dataclass_fields

import numpy as np
import torch
from omegaconf import DictConfig

from ncm_cli.errors import NcmError
from ncm_cli.geodesic import GeodesicOracle
from ncm_cli.planners.base import PlanningContext
from ncm_cli.planners.classical import coarser_oracle, pool_nodes
from ncm_cli.types import GridGeometry

SETS = ("r", "f", "w", "g")  # robot, frontier, history robot, history goal: the model's type ids 0..3


def history_cap(cfg: DictConfig) -> int | None:
    """``planner.history_max_nodes``: None for null (the model's own value), 0 where a config
    stored before the key existed (run configs of training resumes) lacks it: those ran unbounded."""
    value = cfg.get("history_max_nodes", 0)
    if value is None:
        return None
    if int(value) < 0:
        raise NcmError(f"planner.history_max_nodes must be >= 0 (0: no cap) or null, got {value}")
    return int(value)


@dataclass(frozen=True)
class GraphSettings:
    history: bool
    history_cell_m: float
    dist_scale_m: float
    dist_clip: float
    history_downsample: int
    history_fields_max: int
    history_max_nodes: int | None  # None: not resolved yet (the planner takes its model's value)
    local_radius_m: float | None = None  # robot-frontier choices limited to this geodesic range (None: off)

    @staticmethod
    def from_cfg(cfg: DictConfig) -> "GraphSettings":
        out = GraphSettings(
            history=bool(cfg.history),
            history_cell_m=float(cfg.history_cell_m),
            dist_scale_m=float(cfg.dist_scale_m),
            dist_clip=float(cfg.dist_clip),
            history_downsample=int(cfg.history_downsample),
            history_fields_max=int(cfg.history_fields_max),
            history_max_nodes=history_cap(cfg),
            local_radius_m=None if cfg.get("local_radius_m") is None else float(cfg.local_radius_m),
        )
        if out.local_radius_m is not None and not out.local_radius_m > 0:
            raise NcmError(f"planner.local_radius_m must be > 0 (null: off), got {out.local_radius_m}")
        if out.dist_scale_m <= 0 or out.dist_clip <= 0 or out.history_cell_m <= 0:
            raise NcmError("planner.dist_scale_m, planner.dist_clip and planner.history_cell_m must be > 0")
        return out


COARSEN_STEP = 2.0**0.25  # cell side ratio between coarsening levels: a capped set keeps about 70-100 % of the cap


class History:
    """Past robot cells and goals, one per ``history_cell_m`` cell (the first one seen), kept
    for the whole episode; ``cells(kind, max_nodes)`` bounds what a graph gets of them."""

    def __init__(self, cell_m: float):
        self.cell_m = float(cell_m)
        self.reset()

    def reset(self) -> None:
        self._cells = {"w": np.zeros((16, 2), dtype=np.int64), "g": np.zeros((16, 2), dtype=np.int64)}
        self._count = {"w": 0, "g": 0}
        self._keys: dict[str, set[tuple[int, int]]] = {"w": set(), "g": set()}
        self._cell_size = 1  # history cell side in map cells (set by the first add)
        # Per set, the coarsening level the last bounded read needed: a set only grows, so the
        # level it needs for a cap never goes down, and the search resumes there.
        self._level: dict[tuple[str, int], int] = {}

    def _add(self, kind: str, cells: np.ndarray, resolution: float) -> None:
        k = max(1, int(round(self.cell_m / resolution)))
        self._cell_size = k
        for cell in np.asarray(cells, dtype=np.int64).reshape(-1, 2):
            if cell[0] < 0:
                continue
            key = (int(cell[0] // k), int(cell[1] // k))
            if key not in self._keys[kind]:
                self._keys[kind].add(key)
                n = self._count[kind]
                if n == len(self._cells[kind]):  # amortised growth: no per-plan restacking of a long list
                    self._cells[kind] = np.concatenate([self._cells[kind], np.zeros_like(self._cells[kind])])
                self._cells[kind][n] = cell
                self._count[kind] = n + 1

    def add_robots(self, cells: np.ndarray, resolution: float) -> None:
        self._add("w", cells, resolution)

    def add_goals(self, cells: np.ndarray, resolution: float) -> None:
        self._add("g", cells, resolution)

    def copy(self) -> "History":
        out = History(self.cell_m)
        out._cells = {k: v.copy() for k, v in self._cells.items()}
        out._count = dict(self._count)
        out._keys = {k: set(v) for k, v in self._keys.items()}
        out._cell_size = self._cell_size
        out._level = dict(self._level)
        return out

    def cells(self, kind: str, max_nodes: int = 0) -> np.ndarray:
        """The stored cells of one set in the order first seen; with ``max_nodes`` > 0 and more
        cells than that, those cells de-duplicated again (first one seen per cell) on the finest
        cells of side ``history_cell_m`` x ``COARSEN_STEP``^level that leave at most ``max_nodes``.

        Every region with history keeps a node, and between two plans the graph changes only
        where a new coarse cell was entered (or at a level change), not everywhere."""
        stored = self._cells[kind][: self._count[kind]]
        if max_nodes <= 0 or len(stored) <= max_nodes:
            return stored.copy()
        level = self._level.get((kind, max_nodes), 1)
        while True:
            side = self._cell_size * COARSEN_STEP**level
            keys = np.floor(stored / side).astype(np.int64)  # map cells are >= 0: keys too
            flat = keys[:, 0] * (int(keys[:, 1].max()) + 1) + keys[:, 1]
            _, first = np.unique(flat, return_index=True)
            if len(first) <= max_nodes:
                self._level[(kind, max_nodes)] = level
                return stored[np.sort(first)]
            level += 1


@dataclass
class GraphInput:
    """One snapshot's graph (numpy, float32): positions per set and the cross-graph distances."""

    xy_r: np.ndarray  # (Nr, 2)
    xy_f: np.ndarray  # (Nf, 2)
    xy_w: np.ndarray  # (Nw, 2)
    xy_g: np.ndarray  # (Ng, 2)
    d_rf: np.ndarray  # (Nr, Nf) normalised, clipped
    reach_rf: np.ndarray  # (Nr, Nf) bool: robot i can reach frontier j
    d_rw: np.ndarray  # (Nr, Nw)
    d_fg: np.ndarray  # (Nf, Ng)

    def sizes(self) -> tuple[int, int, int, int]:
        return len(self.xy_r), len(self.xy_f), len(self.xy_w), len(self.xy_g)


def normalised_xy(geometry: GridGeometry, cells: np.ndarray) -> np.ndarray:
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(cells) == 0:
        return np.zeros((0, 2), dtype=np.float32)
    span = max(geometry.extent)
    xy = (geometry.cell_to_world(cells) - np.asarray(geometry.origin)) / span
    return (2.0 * xy - 1.0).astype(np.float32)


def normalise_distance(d: np.ndarray, settings: GraphSettings) -> np.ndarray:
    d = np.asarray(d, dtype=np.float64) / settings.dist_scale_m
    return np.minimum(np.where(np.isfinite(d), d, settings.dist_clip), settings.dist_clip).astype(np.float32)


def frontier_goal_metres(
    oracle: GeodesicOracle, frontier_cells: np.ndarray, goal_cells: np.ndarray, max_fields: int = 0,
    max_m: float | None = None,
) -> np.ndarray:
    """(Nf, Ng) geodesic metres, marching from whichever set has fewer cells.

    With ``max_fields`` > 0 and more sources than that, the sources are pooled into at most
    ``max_fields`` groups (``pool_nodes``); a member's distance is its representative's plus the
    straight line between them (within about twice that line of the true distance when the two
    see each other). ``max_m``: distances from there on may come out ``inf`` (the fields march
    only that far); those below are unchanged.
    """
    if len(goal_cells) == 0 or len(frontier_cells) == 0:
        return np.zeros((len(frontier_cells), len(goal_cells)))
    from_goals = len(goal_cells) <= len(frontier_cells)
    sources, targets = (goal_cells, frontier_cells) if from_goals else (frontier_cells, goal_cells)
    if 0 < max_fields < len(sources):
        reps = pool_nodes(sources, np.ones(len(sources)), max_fields)
        gap = np.linalg.norm(sources[:, None, :].astype(np.float64) - sources[reps][None, :, :], axis=2)
        member_of = np.argmin(gap, axis=1)
        d = oracle.matrix(sources[reps], targets, max_m)[member_of]
        d = d + gap[np.arange(len(sources)), member_of][:, None] * oracle.geometry.resolution
    else:
        d = oracle.matrix(sources, targets, max_m)
    return d.T if from_goals else d


def local_choices(d_rf: np.ndarray, radius_m: float | None) -> np.ndarray:
    """(Nr, Nf) the pairs a robot may choose: every reachable node, or with ``radius_m`` only those
    within that many geodesic metres, for robots that have any (the authors' code masks frontiers
    beyond about 10 m; a robot with nothing that near keeps all of its own instead of none)."""
    reach = np.isfinite(d_rf)
    if radius_m is None:
        return reach
    near = reach & (d_rf <= radius_m)
    return np.where(near.any(axis=1, keepdims=True), near, reach)


def build_graph(ctx: PlanningContext, history: History, settings: GraphSettings) -> tuple[GraphInput, np.ndarray]:
    """The graph of one snapshot and the (Nr, Nf) robot-frontier geodesic metres."""
    geometry = ctx.map.geometry
    robots = np.asarray(ctx.robot_cells, dtype=np.int64).reshape(-1, 2)
    nodes = np.asarray(ctx.frontiers.nodes, dtype=np.int64).reshape(-1, 2)
    oracle = ctx.geodesic
    fields = [oracle.field_from(c) for c in robots]  # cached per snapshot: the loop marched them already
    d_rf = np.stack([oracle.lookup(f, nodes) for f in fields]) if len(robots) else np.zeros((0, len(nodes)))
    if settings.history_max_nodes is None:
        raise ValueError("GraphSettings.history_max_nodes is unresolved: take the model's value first")
    if settings.history:
        cap = settings.history_max_nodes
        hist_w, hist_g = history.cells("w", cap), history.cells("g", cap)
    else:
        hist_w = hist_g = np.zeros((0, 2), dtype=np.int64)
    d_rw = np.stack([oracle.lookup(f, hist_w) for f in fields]) if len(robots) else np.zeros((0, len(hist_w)))
    d_rw = d_rw.reshape(len(robots), len(hist_w))
    d_fg = np.zeros((len(nodes), 0))
    if len(hist_g):
        # Edge inputs stop at dist_clip: fields marched only that far give the same graph, in a
        # fraction of the time on a large map (8 fields were half of a plan on office_g).
        d_fg = frontier_goal_metres(
            coarser_oracle(ctx, settings.history_downsample), nodes, hist_g, settings.history_fields_max,
            max_m=settings.dist_scale_m * settings.dist_clip,
        )
    graph = GraphInput(
        xy_r=normalised_xy(geometry, robots),
        xy_f=normalised_xy(geometry, nodes),
        xy_w=normalised_xy(geometry, hist_w),
        xy_g=normalised_xy(geometry, hist_g),
        d_rf=normalise_distance(d_rf.reshape(len(robots), len(nodes)), settings),
        reach_rf=local_choices(d_rf.reshape(len(robots), len(nodes)), settings.local_radius_m),
        d_rw=normalise_distance(d_rw, settings),
        d_fg=normalise_distance(d_fg, settings),
    )
    return graph, d_rf


@dataclass
class GraphBatch:
    """Graphs padded to common set sizes; ``mask_*`` marks real nodes, ``m_*`` real pairs."""

    xy: dict[str, torch.Tensor]  # set -> (B, n, 2)
    mask: dict[str, torch.Tensor]  # set -> (B, n) bool
    d_rf: torch.Tensor  # (B, Nr, Nf)
    m_rf: torch.Tensor  # (B, Nr, Nf) bool: both real and reachable
    d_rw: torch.Tensor
    m_rw: torch.Tensor
    d_fg: torch.Tensor
    m_fg: torch.Tensor

    @property
    def size(self) -> int:
        return self.d_rf.shape[0]

    def to(self, device: torch.device | str) -> "GraphBatch":
        """The batch on ``device`` (the PPO learner's, ``train.device``); itself when already there."""
        if self.d_rf.device == torch.device(device):
            return self
        move = {}
        for f in dataclass_fields(self):
            value = getattr(self, f.name)
            move[f.name] = {k: v.to(device) for k, v in value.items()} if isinstance(value, dict) else value.to(device)
        return GraphBatch(**move)


def _pad2(arrays: list[np.ndarray], rows: int, cols: int, dtype) -> np.ndarray:
    out = np.zeros((len(arrays), rows, cols), dtype=dtype)
    for b, a in enumerate(arrays):
        out[b, : a.shape[0], : a.shape[1]] = a
    return out


def collate(graphs: list[GraphInput]) -> GraphBatch:
    """Pad a list of graphs into one batch (a single graph: no padding at all)."""
    sizes = np.array([g.sizes() for g in graphs], dtype=np.int64).reshape(len(graphs), 4)
    n = sizes.max(axis=0) if len(graphs) else np.zeros(4, dtype=np.int64)
    xy, mask = {}, {}
    for s, name in enumerate(SETS):
        arrays = [getattr(g, f"xy_{name}") for g in graphs]
        xy[name] = torch.from_numpy(_pad2(arrays, int(n[s]), 2, np.float32))
        mask[name] = torch.from_numpy(np.arange(n[s])[None, :] < sizes[:, s : s + 1])
    nr, nf, nw, ng = (int(v) for v in n)
    reach = torch.from_numpy(_pad2([g.reach_rf for g in graphs], nr, nf, bool))
    return GraphBatch(
        xy=xy,
        mask=mask,
        d_rf=torch.from_numpy(_pad2([g.d_rf for g in graphs], nr, nf, np.float32)),
        m_rf=reach & mask["r"][:, :, None] & mask["f"][:, None, :],
        d_rw=torch.from_numpy(_pad2([g.d_rw for g in graphs], nr, nw, np.float32)),
        m_rw=mask["r"][:, :, None] & mask["w"][:, None, :],
        d_fg=torch.from_numpy(_pad2([g.d_fg for g in graphs], nf, ng, np.float32)),
        m_fg=mask["f"][:, :, None] & mask["g"][:, None, :],
    )
