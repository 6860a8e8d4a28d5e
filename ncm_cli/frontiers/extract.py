"""Frontier cells (open cells next to unknown space) and the pooled frontier nodes.

Cleaning follows the authors' code: close the explored mask (3x3 dilate, then erode) so that
single unknown specks between rays do not count, take the boundary of the closed mask (its cells
4-adjacent to unknown), keep those that are open in the map, and drop the ones within
``obstacle_clearance_cells`` (Euclidean) of an obstacle: a robot cannot stand there anyway, and
wall-hugging specks are mostly sensing noise. Space outside the map counts as known (nothing
lies there to explore), so the map border is never a frontier.

Nodes: frontier cells are pooled on a grid of ``node_m`` cells aligned with the map origin;
every non-empty pool cell is one node, represented by its member frontier cell nearest to the
members' centroid (a real frontier cell, so the planners can check it and the robots can go
there), with ``node_sizes`` the member count.

``is_frontier`` answers the same question for a few cells (goal checks every step) on small
patches, with exactly the same cleaning, instead of recomputing the whole map.
"""

from __future__ import annotations

import numpy as np

from ncm_cli.geodesic import close_3x3_valid, disk
from ncm_cli.types import FrontierSet, OccupancyMap

_CLOSE = 3  # the closing reaches 2 cells, the boundary test one more


def _offsets(radius: int) -> list[tuple[int, int]]:
    d = disk(radius)
    yy, xx = np.nonzero(d)
    return list(zip((yy - radius).tolist(), (xx - radius).tolist()))


def _frontier_core(explored: np.ndarray, occupied: np.ndarray, pad: int, clearance: int) -> np.ndarray:
    """Frontier mask of the centre of padded arrays (last two axes), shrunk by ``pad`` per side.

    Works on one map (H, W) or a batch of patches (K, h, w).
    """
    e = explored

    def sl(a, dr, dc, p):  # the (dr, dc)-shifted view of the centre region shrunk by p
        h, w = a.shape[-2:]
        return a[..., p + dr : h - p + dr, p + dc : w - p + dc]

    closed = close_3x3_valid(e)  # shrunk by 2
    # Boundary: closed cells 4-adjacent to a not-closed cell.
    c = closed
    inner = c[..., :-2, 1:-1] & c[..., 2:, 1:-1] & c[..., 1:-1, :-2] & c[..., 1:-1, 2:]
    boundary = c[..., 1:-1, 1:-1] & ~inner  # shrunk by 3
    extra = pad - _CLOSE
    if extra > 0:
        boundary = boundary[..., extra:-extra, extra:-extra]
    out = boundary & sl(e, 0, 0, pad) & ~sl(occupied, 0, 0, pad)
    if clearance > 0:
        near = np.zeros_like(out)
        for dr, dc in _offsets(clearance):
            near |= sl(occupied, dr, dc, pad)
        out &= ~near
    return out


def _pad_settings(cfg_frontiers) -> tuple[int, int]:
    clearance = int(cfg_frontiers.obstacle_clearance_cells)
    return max(_CLOSE, clearance), clearance


def frontier_mask(occ: OccupancyMap, cfg_frontiers) -> np.ndarray:
    """(H, W) bool frontier cells."""
    explored, occupied = occ.explored, occ.occupied
    h, w = explored.shape
    out = np.zeros((h, w), dtype=bool)
    rows = np.flatnonzero(explored.any(axis=1))
    if len(rows) == 0:
        return out
    cols = np.flatnonzero(explored.any(axis=0))
    pad, clearance = _pad_settings(cfg_frontiers)
    # Only the explored bounding box can hold frontiers, and only cells within ``pad`` of a cell
    # decide it. Crop the box plus more than that: the padding then only touches cells that do
    # not matter, unless the crop reaches the map border, where outside counts as known.
    m = pad + 1
    r0, r1 = max(0, rows[0] - m), min(h, rows[-1] + 1 + m)
    c0, c1 = max(0, cols[0] - m), min(w, cols[-1] + 1 + m)
    e = explored[r0:r1, c0:c1]
    o = occupied[r0:r1, c0:c1]
    pads = ((pad, pad), (pad, pad))
    # The map border counts as known free-of-interest space: pad it with "explored".
    e_vals = ((r0 == 0, r1 == h), (c0 == 0, c1 == w))
    ep = np.pad(e, pads, constant_values=False)
    if any(any(v) for v in e_vals):
        if e_vals[0][0]:
            ep[:pad, :] = True
        if e_vals[0][1]:
            ep[-pad:, :] = True
        if e_vals[1][0]:
            ep[:, :pad] = True
        if e_vals[1][1]:
            ep[:, -pad:] = True
    op = np.pad(o, pads, constant_values=False)
    out[r0:r1, c0:c1] = _frontier_core(ep, op, pad, clearance)
    return out


def extract_frontiers(occ: OccupancyMap, cfg_frontiers) -> FrontierSet:
    mask = frontier_mask(occ, cfg_frontiers)
    cells = np.argwhere(mask).astype(np.int64)
    if len(cells) == 0:
        empty = np.zeros((0, 2), dtype=np.int64)
        return FrontierSet(cells=empty, nodes=empty.copy(), node_sizes=np.zeros(0, dtype=np.int64))
    k = max(1, int(round(float(cfg_frontiers.node_m) / occ.geometry.resolution)))
    pooled = cells // k
    w_pool = int(np.ceil(occ.geometry.shape[1] / k))
    key = pooled[:, 0] * w_pool + pooled[:, 1]
    uniq, group, sizes = np.unique(key, return_inverse=True, return_counts=True)
    centroid = np.stack(
        [np.bincount(group, weights=cells[:, 0]), np.bincount(group, weights=cells[:, 1])], axis=1
    ) / sizes[:, None]
    d2 = ((cells - centroid[group]) ** 2).sum(axis=1)
    # Per group, the member with the smallest distance (ties: the first in row-major order).
    order = np.lexsort((np.arange(len(cells)), d2, group))
    first = np.ones(len(order), dtype=bool)
    first[1:] = group[order][1:] != group[order][:-1]
    reps = cells[order[first]]
    return FrontierSet(cells=cells, nodes=reps, node_sizes=sizes.astype(np.int64))


def is_frontier(occ: OccupancyMap, cells: np.ndarray, cfg_frontiers=None, radius_cells: int = 0) -> np.ndarray:
    """(K,) bool: whether each cell is a frontier (or, with ``radius_cells``, has one that close).

    Identical to membership in ``extract_frontiers(occ, cfg).cells``; ``cfg_frontiers`` defaults
    to the packaged ``conf/frontiers/default.yaml``.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if cfg_frontiers is None:
        cfg_frontiers = _default_cfg()
    out = np.zeros(len(cells), dtype=bool)
    if len(cells) == 0:
        return out
    h, w = occ.explored.shape
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < h) & (cells[:, 1] >= 0) & (cells[:, 1] < w)
    if not inside.any():
        return out
    pad, clearance = _pad_settings(cfg_frontiers)
    rad = max(0, int(radius_cells))
    p = pad + rad
    ar = np.arange(-p, p + 1)
    q = cells[inside]
    rr = q[:, 0][:, None, None] + ar[None, :, None]
    cc = q[:, 1][:, None, None] + ar[None, None, :]
    in_map = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
    rr, cc = np.clip(rr, 0, h - 1), np.clip(cc, 0, w - 1)
    ep = occ.explored[rr, cc] | ~in_map  # outside the map: known
    op = occ.occupied[rr, cc] & in_map
    patches = _frontier_core(ep, op, pad, clearance)  # (K, 2*rad+1, 2*rad+1)
    if rad > 0:
        patches &= disk(rad)[None] & in_map[:, pad:-pad, pad:-pad]  # no frontier outside the map
    out[inside] = patches.reshape(len(q), -1).any(axis=1)
    return out


_DEFAULT = None


def _default_cfg():
    global _DEFAULT
    if _DEFAULT is None:
        from omegaconf import OmegaConf

        from ncm_cli.config import config_dir

        _DEFAULT = OmegaConf.load(config_dir() / "frontiers" / "default.yaml")
    return _DEFAULT
