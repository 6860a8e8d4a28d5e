"""A regressed goal -> a cell the robot can reach.

ANS regresses a point anywhere in the robot's 24 m window: in a wall, inside an obstacle's
margin, in unknown space, off the map. The release plans to it as it is, and a robot whose goal
cannot be reached stalls until the next cycle. Here the goal is moved before the robot sets off
(``planner.goal_projection``), to the cell nearest the regressed point (straight-line distance)
among the cells the robot can reach:

- ``reachable`` (default): cells at least ``goal_clearance_m`` (the local planner's margin) from
  every occupied cell, on the map, and connected to the robot's cell through such cells
  (4-connected, like the FMM stencil), unknown space counting as passable, as the local planner
  and the geodesic oracle plan (the paper's optimistic convention). A goal in a wall or an
  obstacle's margin moves to the free side, a goal off the map onto it, a goal in a room the robot
  has seen but cannot enter (through a window, a closed door) into its own part of the map; a
  goal in open unknown space stays: the robot drives there and looks;
- ``known``: the same, but only explored cells count: every goal lands on seen ground;
- ``frontier``: the nearest ``known`` cell that touches unknown space (``known`` when there is none);
- ``none``: the point as it is, clipped to the map (the release's behaviour, for comparison).

docs/ans.md gives the measurements that chose the default. A robot that can reach no cell at all
(boxed in on its map) gets no goal. A robot standing inside a margin (pushed there) is connected
to the clear cells within one margin of its own cell.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ncm_cli.errors import NcmError
from ncm_cli.geodesic import disk
from ncm_cli.types import OccupancyMap

PROJECTIONS = ("reachable", "known", "frontier", "none")
_FOUR = ndimage.generate_binary_structure(2, 1)


def check_projection(name: str) -> str:
    if name not in PROJECTIONS:
        raise NcmError(f"planner.goal_projection={name!r} is not valid; choose one of: {', '.join(PROJECTIONS)}")
    return name


class Reachability:
    """The cells each robot can drive to on one map, computed once per map snapshot.

    ``known``: explored cells only (the robot has seen the way); otherwise unknown cells count as
    passable too, as for the local planner and the geodesic oracle."""

    def __init__(self, occ: OccupancyMap, inflate_cells: float, known: bool = True):
        explored = occ.explored
        rows = np.flatnonzero(explored.any(axis=1))
        cols = np.flatnonzero(explored.any(axis=0))
        h, w = explored.shape
        if known and len(rows) == 0:
            self.offset = np.zeros(2, dtype=np.int64)
            self.labels = np.zeros((0, 0), dtype=np.int32)
            self.explored = np.zeros((0, 0), dtype=bool)
            return
        if known:  # nothing beyond the explored box can be reached: work on that box only
            pad = int(np.ceil(inflate_cells)) + 2
            r0, r1 = max(0, rows[0] - pad), min(h, rows[-1] + 1 + pad)
            c0, c1 = max(0, cols[0] - pad), min(w, cols[-1] + 1 + pad)
        else:
            r0, r1, c0, c1 = 0, h, 0, w
        self.offset = np.array([r0, c0], dtype=np.int64)
        self.explored = explored[r0:r1, c0:c1]
        occupied = occ.occupied[r0:r1, c0:c1]
        open_ = ~occupied & (self.explored if known else True)
        self.clear = open_ & ~near_obstacles(occupied, inflate_cells)
        self.open = open_
        self.inflate = float(inflate_cells)
        self._seed = disk(int(np.ceil(inflate_cells)) + 1)
        self.labels, _ = ndimage.label(self.clear, structure=_FOUR)

    def component(self, robot_cell: np.ndarray) -> np.ndarray | None:
        """(h, w) bool mask (in the crop) of the cells robot can reach, or None if none."""
        if self.labels.size == 0:
            return None
        local = np.asarray(robot_cell, dtype=np.int64) - self.offset
        h, w = self.labels.shape
        r = self._seed.shape[0] // 2
        rr, cc = np.nonzero(self._seed)
        rr, cc = rr - r + local[0], cc - r + local[1]
        ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        rr, cc = rr[ok], cc[ok]
        near = self.open[rr, cc]
        seeds = np.unique(self.labels[rr[near], cc[near]])
        seeds = seeds[seeds > 0]
        if len(seeds) == 0:
            return None
        return self.labels == seeds[0] if len(seeds) == 1 else np.isin(self.labels, seeds)

    def frontier(self, comp: np.ndarray) -> np.ndarray:
        """Cells of ``comp`` next to unknown space (4-neighbours; beyond the crop is unknown)."""
        unknown = np.pad(~self.explored, 1, constant_values=True)
        near_unknown = unknown[:-2, 1:-1] | unknown[2:, 1:-1] | unknown[1:-1, :-2] | unknown[1:-1, 2:]
        return comp & near_unknown & self.explored


def near_obstacles(occupied: np.ndarray, radius: float) -> np.ndarray:
    """Cells whose centre lies within ``radius`` cells of an occupied cell's centre (the occupied
    ones included): the complement of a Euclidean clearance > radius, by stamping the disk's
    offsets on the (sparse) occupied cells instead of a distance transform of the whole map."""
    out = occupied.copy()
    r = int(np.floor(radius))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    offsets = np.stack([yy.ravel(), xx.ravel()], axis=1)
    offsets = offsets[(offsets**2).sum(axis=1) <= radius * radius]
    cells = np.argwhere(occupied)
    if len(cells) == 0:
        return out
    h, w = occupied.shape
    for dr, dc in offsets:
        rr, cc = cells[:, 0] + dr, cells[:, 1] + dc
        ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        out[rr[ok], cc[ok]] = True
    return out


def nearest_cell(mask: np.ndarray, offset: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The cell of ``mask`` (a crop whose top-left map cell is ``offset``) nearest ``target``
    (map cells). Growing square windows around the target: a window's best cell is the answer
    once it is no farther than the window's half-side, since every cell outside is farther."""
    target = np.asarray(target, dtype=np.int64) - offset
    h, w = mask.shape
    inside = 0 <= target[0] < h and 0 <= target[1] < w
    if inside and mask[target[0], target[1]]:
        return target + offset
    for half in (16, 64, 256, None):
        if half is None:
            r0, r1, c0, c1 = 0, h, 0, w
        else:
            r0, r1 = max(0, target[0] - half), min(h, target[0] + half + 1)
            c0, c1 = max(0, target[1] - half), min(w, target[1] + half + 1)
            if r0 >= r1 or c0 >= c1:
                continue
        cells = np.argwhere(mask[r0:r1, c0:c1]) + np.array([r0, c0])
        if len(cells) == 0:
            continue
        d2 = ((cells - target[None]) ** 2).sum(axis=1)
        best = int(np.argmin(d2))
        if half is None or d2[best] <= half * half:
            return cells[best] + offset
    raise ValueError("nearest_cell needs a non-empty mask")


def uses_known_space(method: str) -> bool:
    """Whether ``method``'s reachability counts only explored cells (``Reachability(known=...)``)."""
    return method in ("known", "frontier")


def keep_away(mask: np.ndarray, offset: np.ndarray, cells: np.ndarray | None, radius: float) -> np.ndarray:
    """``mask`` without the disks of ``radius`` cells around ``cells`` (map cells; goals the robot
    gave up on), unless that leaves nothing: then ``mask`` as it is."""
    if cells is None or len(cells) == 0 or radius <= 0:
        return mask
    h, w = mask.shape
    yy, xx = np.ogrid[:h, :w]
    out = mask.copy()
    for cell in np.asarray(cells, dtype=np.int64).reshape(-1, 2) - offset:
        out &= (yy - cell[0]) ** 2 + (xx - cell[1]) ** 2 > radius * radius
    return out if out.any() else mask


def project_goal(goal: np.ndarray, robot_cell: np.ndarray, reach: Reachability, method: str,
                 shape: tuple[int, int], keep_out: np.ndarray | None = None, keep_out_cells: float = 0.0) -> np.ndarray:
    """The cell robot ``robot_cell`` is sent to for the regressed ``goal``; (-1, -1) when it can
    reach nothing. ``reach`` must have been built with ``known=uses_known_space(method)``.
    ``keep_out``: cells whose ``keep_out_cells`` surroundings are not goals (while others are)."""
    goal = np.asarray(goal, dtype=np.int64)
    if method == "none":
        return np.clip(goal, 0, np.array(shape) - 1)
    comp = reach.component(robot_cell)
    if comp is None:
        return np.array([-1, -1], dtype=np.int64)
    comp = keep_away(comp, reach.offset, keep_out, keep_out_cells)
    if method == "frontier":
        edge = reach.frontier(comp)
        if edge.any():
            return nearest_cell(edge, reach.offset, goal)
    return nearest_cell(comp, reach.offset, goal)


def nearest_frontier(goal: np.ndarray, robot_cell: np.ndarray, reach: Reachability, min_cells: float,
                     keep_out: np.ndarray | None = None, keep_out_cells: float = 0.0) -> np.ndarray | None:
    """The frontier cell of the robot's component (``reach`` built with ``known=True``) nearest
    ``goal`` among those at least ``min_cells`` from the robot (and away from ``keep_out``, as in
    ``project_goal``); None when there is none."""
    comp = reach.component(robot_cell)
    if comp is None:
        return None
    edge = reach.frontier(comp)
    h, w = edge.shape
    local = np.asarray(robot_cell, dtype=np.int64) - reach.offset
    yy, xx = np.ogrid[:h, :w]
    edge &= (yy - local[0]) ** 2 + (xx - local[1]) ** 2 >= min_cells * min_cells
    edge = keep_away(edge, reach.offset, keep_out, keep_out_cells)
    if not edge.any():
        return None
    return nearest_cell(edge, reach.offset, goal)
