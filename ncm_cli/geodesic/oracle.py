"""Geodesic distances on the fused map with the Fast Marching Method (``marching.py``, the
same values as scikit-fmm, which stays the fallback without numba).

FMM fields dominate planning time, so the oracle
- inflates obstacles once per map snapshot (unknown space counts as traversable, as in the
  paper: robots plan optimistically through what they have not seen yet),
- crops the grid to the explored bounding box plus a margin (frontiers and robots lie inside it),
- optionally coarsens it (`geodesic.downsample`): global planners need distances between
  40 cm frontier nodes, not centimetre accuracy, and FMM cost grows with the cell count,
- caches one field per source cell for the life of the snapshot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import skfmm
from scipy import ndimage

from ncm_cli.geodesic import marching
from ncm_cli.types import OccupancyMap


def disk(radius_cells: int) -> np.ndarray:
    r = int(radius_cells)
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return (yy**2 + xx**2) <= r * r + 1e-9


def fmm_distance(traversable: np.ndarray, sources: np.ndarray, dx: float = 1.0, max_m: float | None = None) -> np.ndarray:
    """Distance from the ``sources`` mask through ``traversable`` cells; ``inf`` where unreachable.

    Sources are always treated as traversable: a robot may stand inside the inflated margin
    of an obstacle and still needs a field. ``max_m``: march only out to about that distance
    (scikit-fmm's narrow band); every value below it is the same as without, the rest may be
    ``inf``. For users that clip distances there anyway, at a fraction of the cost.
    """
    if not sources.any():
        return np.full(traversable.shape, np.inf)
    free = traversable | sources
    # One cell of slack: the band's edge is where the march stops, not a value it guarantees.
    narrow = 0.0 if max_m is None else max_m + dx
    if marching.available():
        dist = marching.march(free, sources, dx=dx, order=2, narrow=narrow)
        return np.full(traversable.shape, np.inf) if dist is None else dist
    phi = np.ones(traversable.shape, dtype=np.float64)
    phi[sources] = 0.0
    masked = np.ma.MaskedArray(phi, mask=~free)
    try:
        dist = skfmm.distance(masked, dx=dx, narrow=narrow)
    except ValueError:  # no zero contour reachable inside the mask
        return np.full(traversable.shape, np.inf)
    out = np.asarray(np.ma.filled(dist, np.inf), dtype=np.float64)
    out[~free] = np.inf
    out[sources] = 0.0
    return out


def coarsen_any(mask: np.ndarray, factor: int) -> np.ndarray:
    """Blocks of ``factor`` x ``factor`` cells -> one cell, set if any of its cells is."""
    hh, ww = mask.shape
    pad = np.zeros((int(np.ceil(hh / factor)) * factor, int(np.ceil(ww / factor)) * factor), dtype=bool)
    pad[:hh, :ww] = mask
    # ORs of the factor^2 strided views: the reshape's .any(axis=(1, 3)), several times faster.
    out = pad[::factor, ::factor].copy()
    for i in range(factor):
        for j in range(factor):
            if i or j:
                out |= pad[i::factor, j::factor]
    return out


def close_3x3_valid(mask: np.ndarray) -> np.ndarray:
    """3x3 closing (dilate, then erode) of the last two axes by array shifts, which are much
    faster than scipy on these grids. Only the valid part comes back: 2 cells less per side."""
    rows = mask[..., :, :-2] | mask[..., :, 1:-1] | mask[..., :, 2:]
    dilated = rows[..., :-2, :] | rows[..., 1:-1, :] | rows[..., 2:, :]
    rows = dilated[..., :, :-2] & dilated[..., :, 1:-1] & dilated[..., :, 2:]
    return rows[..., :-2, :] & rows[..., 1:-1, :] & rows[..., 2:, :]


def _close_3x3(mask: np.ndarray) -> np.ndarray:
    """3x3 closing with everything beyond the border counted as set (scipy's
    binary_closing(border_value=1))."""
    return close_3x3_valid(np.pad(mask, 2, constant_values=True))


def _dilate(mask: np.ndarray, structure: np.ndarray) -> np.ndarray:
    """Binary dilation by a symmetric odd-sized structure, nothing set beyond the border."""
    r = structure.shape[0] // 2
    p = np.pad(mask, r, constant_values=False)
    h, w = mask.shape
    out = np.zeros_like(mask)
    for dr, dc in zip(*np.nonzero(structure)):
        out |= p[dr : dr + h, dc : dc + w]
    return out


@dataclass(frozen=True)
class GeodesicSettings:
    inflate_m: float  # obstacles grown by this much: the robot body must fit
    margin_m: float  # crop margin around the explored area
    downsample: int  # coarse cells per side; 1 = map resolution

    @staticmethod
    def from_cfg(cfg) -> "GeodesicSettings":
        return GeodesicSettings(float(cfg.inflate_m), float(cfg.margin_m), int(cfg.downsample))


class GeodesicOracle:
    """Distances in metres between map cells on one map snapshot."""

    def __init__(self, occupancy_map: OccupancyMap, settings: GeodesicSettings):
        geometry = occupancy_map.geometry
        self.geometry = geometry
        self.settings = settings
        res = geometry.resolution
        f = max(1, settings.downsample)
        self._factor = f

        explored = occupancy_map.explored
        rows = np.flatnonzero(explored.any(axis=1))
        cols = np.flatnonzero(explored.any(axis=0))
        margin = int(np.ceil(settings.margin_m / res)) + f
        h, w = explored.shape
        if len(rows) == 0:
            r0, r1, c0, c1 = 0, h, 0, w
        else:
            r0, r1 = max(0, rows[0] - margin), min(h, rows[-1] + 1 + margin)
            c0, c1 = max(0, cols[0] - margin), min(w, cols[-1] + 1 + margin)
        # Align the crop to the coarse grid so that fine -> coarse is a plain integer division.
        r0, c0 = (r0 // f) * f, (c0 // f) * f
        r1 = min(h, r0 + int(np.ceil((r1 - r0) / f)) * f)
        c1 = min(w, c0 + int(np.ceil((c1 - c0) / f)) * f)
        self._offset = np.array([r0, c0])
        self._crop_shape = (r1 - r0, c1 - c0)

        occupied = occupancy_map.occupied[r0:r1, c0:c1]
        inflate = int(round(settings.inflate_m / res))
        # Shifted ORs: the same cells as ndimage.binary_dilation, 3-5x faster on these crops.
        blocked = _dilate(occupied, disk(inflate)) if inflate > 0 else occupied
        traversable = ~blocked
        if f > 1:
            # A coarse cell is passable if any of its fine cells is: keeps doorways open; the
            # local planner works on the full-resolution map and deals with the exact geometry.
            traversable = coarsen_any(traversable, f)
        self.traversable = traversable
        self._explored = explored[r0:r1, c0:c1]
        self._dx = res * f
        self._fields: dict[tuple[int, int], np.ndarray] = {}
        self.fields_computed = 0

    def _coarse(self, cells: np.ndarray) -> np.ndarray:
        coarse = (np.asarray(cells, dtype=np.int64).reshape(-1, 2) - self._offset) // self._factor
        return coarse

    def _inside(self, coarse: np.ndarray) -> np.ndarray:
        h, w = self.traversable.shape
        return (coarse[:, 0] >= 0) & (coarse[:, 0] < h) & (coarse[:, 1] >= 0) & (coarse[:, 1] < w)

    def field_from(self, cell, max_m: float | None = None) -> np.ndarray:
        """The (coarse, cropped) distance field in metres from one map cell (``max_m``: exact
        below that distance only, see ``fmm_distance``)."""
        coarse = self._coarse(cell)
        if not self._inside(coarse)[0]:
            return np.full(self.traversable.shape, np.inf)
        key = (int(coarse[0, 0]), int(coarse[0, 1]))
        cache_key = key if max_m is None else (*key, float(max_m))
        field = self._fields.get(cache_key)
        if field is None:
            sources = np.zeros(self.traversable.shape, dtype=bool)
            sources[key] = True
            field = fmm_distance(self.traversable, sources, dx=self._dx, max_m=max_m)
            self._fields[cache_key] = field
            self.fields_computed += 1
        return field

    def lookup(self, field: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """Read a field returned by ``field_from`` at map cells (``inf`` outside the crop)."""
        coarse = self._coarse(cells)
        out = np.full(len(coarse), np.inf)
        ok = self._inside(coarse)
        out[ok] = field[coarse[ok, 0], coarse[ok, 1]]
        return out

    def distances(self, source_cell, target_cells: np.ndarray) -> np.ndarray:
        """Geodesic metres from one cell to each target cell; ``inf`` if unreachable."""
        return self.lookup(self.field_from(source_cell), target_cells)

    def reachable_through_known(self, sources: np.ndarray, targets: np.ndarray, reach_m: float) -> np.ndarray:
        """(len(targets),) bool: a cell within ``reach_m`` of the target can be reached from some
        source without entering unknown space.

        The fields above plan optimistically through unknown space, so they call a frontier
        reachable when the only way to it runs through space nobody has seen: a frontier glimpsed
        through a slot narrower than the robot, with a route "around" along the unseen outside of
        the building. A real route into unknown space leaves the known part at a frontier that
        this test accepts, so while one exists the episode goes on; once no frontier passes the
        test, the map is complete, and robots are not sent round the building to prove it.
        Specks of unknown between rays do not block (the explored mask is closed first, as for
        frontiers).
        """
        sources = np.asarray(sources, dtype=np.int64).reshape(-1, 2)
        targets = np.asarray(targets, dtype=np.int64).reshape(-1, 2)
        if len(targets) == 0:
            return np.zeros(0, dtype=bool)
        f = self._factor
        closed = _close_3x3(self._explored)
        known = coarsen_any(closed, f) if f > 1 else closed
        passable = self.traversable & known
        src = self._coarse(sources)
        src = src[self._inside(src)]
        passable[src[:, 0], src[:, 1]] = True  # a robot inside an inflated margin still moves
        labels, _ = ndimage.label(passable)  # 4-connected, like the FMM stencil
        seeds = np.unique(labels[src[:, 0], src[:, 1]])
        reached = np.isin(labels, seeds[seeds > 0])
        radius = int(np.ceil(reach_m / self._dx - 1e-9))
        if radius > 0:
            reached = _dilate(reached, disk(radius))
        coarse = self._coarse(targets)
        out = np.zeros(len(targets), dtype=bool)
        ok = self._inside(coarse)
        out[ok] = reached[coarse[ok, 0], coarse[ok, 1]]
        return out

    def matrix(self, sources: np.ndarray, targets: np.ndarray, max_m: float | None = None) -> np.ndarray:
        """(len(sources), len(targets)) geodesic metres (``max_m``: see ``field_from``)."""
        sources = np.asarray(sources).reshape(-1, 2)
        targets = np.asarray(targets).reshape(-1, 2)
        out = np.empty((len(sources), len(targets)))
        for i, s in enumerate(sources):
            out[i] = self.lookup(self.field_from(s, max_m), targets)
        return out
