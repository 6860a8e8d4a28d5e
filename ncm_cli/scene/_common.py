"""Small grid helpers shared by the scene loaders."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import ndimage

from ncm_cli.types import FREE, OUTSIDE, WALL

EIGHT = np.ones((3, 3), dtype=bool)  # 8-connectivity, the ground-truth convention
FOUR = ndimage.generate_binary_structure(2, 1)


def section(cfg: Any, name: str) -> Any:
    """``cfg.<name>`` of a full composed config, or ``cfg`` itself when it already is that section."""
    if cfg is not None and name in cfg:
        return cfg[name]
    return cfg


def main_component(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected component of ``mask`` (all False when ``mask`` is empty)."""
    labels, n = ndimage.label(mask, structure=EIGHT)
    if n == 0:
        return np.zeros_like(mask, dtype=bool)
    counts = np.bincount(labels.ravel())
    counts[0] = 0
    return labels == int(np.argmax(counts))


def clear_border(occupancy: np.ndarray) -> None:
    """Free cells on the outermost ring become OUTSIDE, so free space never touches the grid edge
    (robots, rays and distance fields then never need to ask what lies beyond the grid)."""
    for edge in (occupancy[0, :], occupancy[-1, :], occupancy[:, 0], occupancy[:, -1]):
        edge[edge == FREE] = OUTSIDE


def heights_from_occupancy(occupancy: np.ndarray, wall_height: float) -> np.ndarray:
    heights = np.zeros(occupancy.shape, dtype=np.float32)
    heights[(occupancy == WALL) | (occupancy == OUTSIDE)] = wall_height
    return heights


def disk(radius_cells: float) -> np.ndarray:
    r = int(np.ceil(radius_cells))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return (xx * xx + yy * yy) <= radius_cells * radius_cells + 1e-9


def seal_diagonal_gaps(occupancy: np.ndarray, fill: int) -> int:
    """Make solid cells 4-connected where they only touch at a corner.

    Drawn maps draw slanted walls as one-pixel staircases; two solid cells meeting only at a
    corner leave a zero-width gap that a ray caster, a disk collision test or a flood fill
    passes through, although no real wall has one. Each such 2x2 block gets one free cell
    filled. Returns the number of cells filled.
    """
    solid = occupancy != FREE
    filled = 0
    for _ in range(4):  # filling can expose a new corner contact next to the old one
        a, b = solid[:-1, :-1], solid[:-1, 1:]
        c, d = solid[1:, :-1], solid[1:, 1:]
        main = a & d & ~b & ~c  # solids on the main diagonal: fill the top-right cell
        anti = b & c & ~a & ~d  # solids on the anti-diagonal: fill the top-left cell
        rows, cols = np.nonzero(main)
        arows, acols = np.nonzero(anti)
        if len(rows) == 0 and len(arows) == 0:
            break
        occupancy[rows, cols + 1] = fill
        occupancy[arows, acols] = fill
        solid[rows, cols + 1] = True
        solid[arows, acols] = True
        filled += len(rows) + len(arows)
    return filled
