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
