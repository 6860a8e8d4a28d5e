"""Extrude a height grid into few large faces (for PyBullet collision and rendering).

Solid cells of equal height are merged greedily into rectangles (runs along each row, stacked
over consecutive rows while the run stays the same), which become the top faces; the vertical
faces between cells of different heights are merged along runs of the same edge. Only exposed
surface is produced (no faces inside a solid region), so a large map becomes a few thousand
quads. Faces are grouped into square tiles so that a renderer can skip the tiles out of view.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_MM = 1000.0  # heights are grouped at millimetre precision


@dataclass(frozen=True)
class FaceSet:
    """Quads with outward, counter-clockwise winding, grouped into tiles."""

    quads: np.ndarray  # (Q, 4, 3) float64 corners
    tile: np.ndarray  # (Q,) int64 tile id
    tile_shape: tuple[int, int]  # tiles per (row, col)

    def tiles(self):
        """Yield ``(tile_id, vertices (4q, 3), indices (6q,), lo (2,), hi (2,))`` per non-empty tile."""
        order = np.argsort(self.tile, kind="stable")
        ids, starts = np.unique(self.tile[order], return_index=True)
        ends = np.append(starts[1:], len(order))
        for tid, a, b in zip(ids, starts, ends):
            quads = self.quads[order[a:b]]
            yield int(tid), *triangulate(quads), quads[..., :2].reshape(-1, 2).min(0), quads[..., :2].reshape(-1, 2).max(0)


def triangulate(quads: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q = len(quads)
    vertices = quads.reshape(-1, 3)
    base = (np.arange(q) * 4)[:, None]
    indices = (base + np.array([0, 1, 2, 0, 2, 3])[None, :]).ravel()
    return vertices, indices


def _runs(keys: np.ndarray, merge: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Maximal runs of equal non-zero keys along axis 1: (row, first col, last col, key);
    single cells when not ``merge``."""
    if not merge:
        rs, c0 = np.nonzero(keys)
        return rs, c0, c0.copy(), keys[rs, c0]
    prev = np.zeros_like(keys)
    prev[:, 1:] = keys[:, :-1]
    nxt = np.zeros_like(keys)
    nxt[:, :-1] = keys[:, 1:]
    nonzero = keys != 0
    rs, c0 = np.nonzero(nonzero & (keys != prev))
    _, c1 = np.nonzero(nonzero & (keys != nxt))
    return rs, c0, c1, keys[rs, c0]


def merge_rectangles(keys: np.ndarray, merge: bool = True) -> np.ndarray:
    """Cover the non-zero cells of ``keys`` by rectangles of one key each: (R, 5) int64 rows of
    ``row0, row1, col0, col1, key`` (inclusive bounds). Runs along rows, then stacks of equal runs;
    one rectangle per cell when not ``merge``."""
    rs, c0, c1, k = _runs(keys, merge)
    if len(rs) == 0:
        return np.zeros((0, 5), dtype=np.int64)
    if not merge:
        return np.stack([rs, rs, c0, c1, k], axis=1).astype(np.int64)
    order = np.lexsort((rs, c1, c0, k))
    rs, c0, c1, k = rs[order], c0[order], c1[order], k[order]
    new = np.ones(len(rs), dtype=bool)
    new[1:] = (k[1:] != k[:-1]) | (c0[1:] != c0[:-1]) | (c1[1:] != c1[:-1]) | (rs[1:] != rs[:-1] + 1)
    first = np.nonzero(new)[0]
    last = np.append(first[1:], len(rs)) - 1
    return np.stack([rs[first], rs[last], c0[first], c1[first], k[first]], axis=1).astype(np.int64)


def extrude(
    heights: np.ndarray,
    origin: tuple[float, float],
    resolution: float,
    tile_m: float,
    tops_below: float = np.inf,
    merge: bool = True,
    face_max_m: float = np.inf,
) -> FaceSet:
    """Exposed faces of the solid columns ``heights`` (0 = free) on the grid at ``origin``.

    Top faces are made only for columns lower than ``tops_below``: a level camera below a top
    never sees it (it faces away), so a renderer can leave those out. Faces are cut where they
    cross a multiple of ``face_max_m``: a software rasteriser scans each triangle's screen
    bounding box, which for a long wall seen at a grazing angle is far larger than the wall.
    """
    h_mm = np.round(np.asarray(heights, dtype=np.float64) * _MM).astype(np.int64)
    h_mm[h_mm < 0] = 0
    rows, cols = h_mm.shape
    res = float(resolution)
    ox, oy = origin
    tile_cells = max(1, int(round(tile_m / res)))
    tr = (rows + tile_cells - 1) // tile_cells
    tc = (cols + tile_cells - 1) // tile_cells
    # Faces are merged within pieces (squares of at most face_max_m, and within one tile);
    # each piece then belongs to the tile holding its first cell.
    piece_cells = tile_cells if not np.isfinite(face_max_m) else max(1, min(tile_cells, int(round(face_max_m / res))))
    pr = (rows + piece_cells - 1) // piece_cells
    pc = (cols + piece_cells - 1) // piece_cells
    tile_of = (np.arange(rows) // piece_cells)[:, None] * pc + (np.arange(cols) // piece_cells)[None, :]
    n_tiles = pr * pc
    quads: list[np.ndarray] = []
    tiles: list[np.ndarray] = []

    # Top faces: one per rectangle of equal height within a tile.
    solid = (h_mm > 0) & (h_mm < tops_below * _MM)
    top_keys = np.where(solid, h_mm * n_tiles + tile_of + 1, 0)
    rect = merge_rectangles(top_keys, merge)
    if len(rect):
        r0, r1, c0, c1, key = rect.T
        z = ((key - 1) // n_tiles) / _MM
        x0, x1 = ox + c0 * res, ox + (c1 + 1) * res
        y0, y1 = oy + r0 * res, oy + (r1 + 1) * res
        q = np.stack(
            [np.stack([x0, y0, z], -1), np.stack([x1, y0, z], -1), np.stack([x1, y1, z], -1), np.stack([x0, y1, z], -1)],
            axis=1,
        )
        quads.append(q)
        tiles.append((key - 1) % n_tiles)

    # Vertical faces between horizontal neighbours (edges x = const), merged along y.
    quads_x, tiles_x = _side_faces(h_mm[:, :-1], h_mm[:, 1:], tile_of[:, :-1], n_tiles, merge)
    if len(quads_x):
        lower, upper, facing_pos, edge_col, r0, r1 = quads_x
        x = ox + (edge_col + 1) * res
        y0, y1 = oy + r0 * res, oy + (r1 + 1) * res
        za, zb = lower / _MM, upper / _MM
        pos = np.stack([np.stack([x, y0, za], -1), np.stack([x, y1, za], -1), np.stack([x, y1, zb], -1), np.stack([x, y0, zb], -1)], 1)
        neg = np.stack([np.stack([x, y1, za], -1), np.stack([x, y0, za], -1), np.stack([x, y0, zb], -1), np.stack([x, y1, zb], -1)], 1)
        quads.append(np.where(facing_pos[:, None, None], pos, neg))
        tiles.append(tiles_x)

    # Vertical faces between vertical neighbours (edges y = const), merged along x.
    quads_y, tiles_y = _side_faces(h_mm[:-1, :].T, h_mm[1:, :].T, tile_of[:-1, :].T, n_tiles, merge)
    if len(quads_y):
        lower, upper, facing_pos, edge_row, c0, c1 = quads_y
        y = oy + (edge_row + 1) * res
        x0, x1 = ox + c0 * res, ox + (c1 + 1) * res
        za, zb = lower / _MM, upper / _MM
        pos = np.stack([np.stack([x1, y, za], -1), np.stack([x0, y, za], -1), np.stack([x0, y, zb], -1), np.stack([x1, y, zb], -1)], 1)
        neg = np.stack([np.stack([x0, y, za], -1), np.stack([x1, y, za], -1), np.stack([x1, y, zb], -1), np.stack([x0, y, zb], -1)], 1)
        quads.append(np.where(facing_pos[:, None, None], pos, neg))
        tiles.append(tiles_y)

    if not quads:
        return FaceSet(np.zeros((0, 4, 3)), np.zeros(0, dtype=np.int64), (tr, tc))
    piece = np.concatenate(tiles).astype(np.int64)
    tile = ((piece // pc) * piece_cells // tile_cells) * tc + ((piece % pc) * piece_cells) // tile_cells
    return FaceSet(np.concatenate(quads).astype(np.float64), tile, (tr, tc))


def _side_faces(ha: np.ndarray, hb: np.ndarray, tile_a: np.ndarray, n_tiles: int, merge: bool = True):
    """Faces on the edges between cells ``a`` (index i) and ``b`` (index i+1) along axis 1,
    merged along axis 0. Returns (lower, upper, facing_pos, edge_index, first, last), tile."""
    differs = ha != hb
    lower = np.minimum(ha, hb)
    upper = np.maximum(ha, hb)
    facing_pos = ha > hb  # the face belongs to a and looks towards b (+ direction)
    span = int(upper.max()) + 1 if differs.any() else 1
    key = np.where(differs, ((lower * span + upper) * 2 + facing_pos) * n_tiles + tile_a + 1, 0)
    # Runs along axis 0: transpose so the helper runs along its axis 1.
    edge, first, last, k = _runs(np.ascontiguousarray(key.T), merge)
    if len(edge) == 0:
        return (), np.zeros(0, dtype=np.int64)
    k = k - 1
    tile = k % n_tiles
    k //= n_tiles
    fpos = (k % 2).astype(bool)
    k //= 2
    up = k % span
    lo = k // span
    return (lo, up, fpos, edge, first, last), tile
