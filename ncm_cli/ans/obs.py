"""Map -> the ANS global policy's input planes, and its action -> goal cells.

Every plane is binary (uint8 0/1) and G x G, G = ``ANSArch.size`` (240 for a 24 m window on a
10 cm map). For one robot (ANS-DeCen; the ANS release's 8 channels):

0-3. robot-centred local crop of: obstacle (occupied), explored, current location, past
     locations; the window is G x G cells centred on the robot, zero outside the map;
4-7. the same four planes of the whole map, padded to a square of k*G cells (k = the smallest
     integer that holds it) and max-pooled by k to G x G, so any map size fits and a one-cell
     mark survives the pooling.

ANS-Cen (one row for a team of N): for each robot its 4 local planes (obstacle, explored from the
fused map, its own location and trajectory), then the whole-map obstacle and explored planes, then
every robot's location plane and every robot's trajectory plane, pooled: 4N + 2 + 2N channels.

Locations are squares of (2 ``mark_radius`` + 1)^2 cells (the release's 3 x 3). The policy only
runs at planning cycles, so the trajectory joins each robot's cells at successive plans with
straight segments (a robot covers at most 25 x 6.5 cm = 1.6 m between two plans, along an FMM
path that is close to straight at that scale).

Orientation: bin = floor((heading in degrees + 180) / (360 / bins)) mod bins (the release's 5 degree bins).
"""

from __future__ import annotations

import numpy as np

from ncm_cli.types import GridGeometry


def square_offsets(radius: int) -> np.ndarray:
    r = int(radius)
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return np.stack([yy.ravel(), xx.ravel()], axis=1)


def stamp(mask: np.ndarray, cells: np.ndarray, radius: int) -> None:
    """Set the (2r+1)^2 square around every cell of ``cells`` (N, 2) that lies in ``mask``."""
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    pts = (cells[:, None, :] + square_offsets(radius)[None]).reshape(-1, 2)
    h, w = mask.shape
    ok = (pts[:, 0] >= 0) & (pts[:, 0] < h) & (pts[:, 1] >= 0) & (pts[:, 1] < w)
    mask[pts[ok, 0], pts[ok, 1]] = True


def segment_cells(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cells on the straight segment from cell ``a`` to cell ``b``, both included."""
    a, b = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
    n = int(np.abs(b - a).max()) + 1
    t = np.linspace(0.0, 1.0, n)[:, None]
    return np.round(a[None] + t * (b - a)[None]).astype(np.int64)


class Trajectories:
    """Each robot's past locations on the map grid, from its cells at successive plans."""

    def __init__(self, geometry: GridGeometry, n_robots: int, radius: int):
        self.radius = int(radius)
        self.masks = np.zeros((int(n_robots), *geometry.shape), dtype=bool)
        self.last: np.ndarray | None = None

    def add(self, cells: np.ndarray) -> None:
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
        for i, cell in enumerate(cells):
            path = cell[None] if self.last is None else segment_cells(self.last[i], cell)
            stamp(self.masks[i], path, self.radius)
        self.last = cells.copy()


def local_crop(plane: np.ndarray, centre: np.ndarray, size: int) -> np.ndarray:
    """The ``size`` x ``size`` window of ``plane`` whose top-left cell is ``centre - size // 2``."""
    out = np.zeros((size, size), dtype=plane.dtype)
    h, w = plane.shape
    r0, c0 = int(centre[0]) - size // 2, int(centre[1]) - size // 2
    a0, b0 = max(0, r0), max(0, c0)
    a1, b1 = min(h, r0 + size), min(w, c0 + size)
    if a1 > a0 and b1 > b0:
        out[a0 - r0 : a1 - r0, b0 - c0 : b1 - c0] = plane[a0:a1, b0:b1]
    return out


def window_origin(centre: np.ndarray, size: int) -> np.ndarray:
    return np.asarray(centre, dtype=np.int64) - size // 2


def pool_whole(planes: np.ndarray, size: int) -> np.ndarray:
    """(C, H, W) bool -> (C, size, size): padded (bottom / right) to k*size square, max-pooled by k."""
    c, h, w = planes.shape
    k = max(1, -(-max(h, w) // size))
    pad = np.zeros((c, k * size, k * size), dtype=bool)
    pad[:, :h, :w] = planes
    # k strided ORs per axis: several times faster than a reduction over the middle axes.
    rows = pad[:, 0::k, :].copy()
    for i in range(1, k):
        rows |= pad[:, i::k, :]
    out = rows[:, :, 0::k].copy()
    for j in range(1, k):
        out |= rows[:, :, j::k]
    return out


def orientation_bins(thetas: np.ndarray, bins: int) -> np.ndarray:
    deg = np.degrees(np.asarray(thetas, dtype=np.float64))
    return (np.floor(np.mod(deg + 180.0, 360.0) / (360.0 / bins)).astype(np.int64)) % bins


def robot_planes(explored: np.ndarray, occupied: np.ndarray, cell: np.ndarray, trajectory: np.ndarray,
                 size: int, radius: int) -> np.ndarray:
    """(8, G, G) uint8: one robot's local and pooled planes from one map (ANS-DeCen)."""
    here = np.zeros(explored.shape, dtype=bool)
    stamp(here, cell[None], radius)
    whole = np.stack([occupied, explored, here, trajectory])
    local = np.stack([local_crop(p, cell, size) for p in whole])
    return np.concatenate([local, pool_whole(whole, size)]).astype(np.uint8)


def team_planes(explored: np.ndarray, occupied: np.ndarray, cells: np.ndarray, trajectories: np.ndarray,
                size: int, radius: int) -> np.ndarray:
    """(4N + 2 + 2N, G, G) uint8: the team's planes from the fused map (ANS-Cen)."""
    n = len(cells)
    here = np.zeros((n, *explored.shape), dtype=bool)
    for i in range(n):
        stamp(here[i], cells[i][None], radius)
    local = [local_crop(p, cells[i], size) for i in range(n) for p in (occupied, explored, here[i], trajectories[i])]
    whole = pool_whole(np.concatenate([np.stack([occupied, explored]), here, trajectories]), size)
    return np.concatenate([np.stack(local), whole]).astype(np.uint8)


def goal_cells(action: np.ndarray, centres: np.ndarray, size: int) -> np.ndarray:
    """(N, 2) goal cells: sigmoid of each robot's (row, col) pair of the raw action, scaled to
    the robot's local window (the release: int(sigmoid * G), at most G - 1)."""
    a = np.asarray(action, dtype=np.float64).reshape(-1, 2)
    frac = 1.0 / (1.0 + np.exp(-a))
    offset = np.minimum(np.floor(frac * size).astype(np.int64), size - 1)
    return window_origin(np.asarray(centres).reshape(-1, 2), size) + offset
