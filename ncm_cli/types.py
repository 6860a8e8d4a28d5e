"""The small typed records that the stages of the loop hand to each other.

Grid convention, shared by every module: a 2D array is indexed ``[row, col]`` where
``row`` grows with world ``y`` and ``col`` with world ``x``. Cell ``(r, c)`` covers world
``[ox + c*res, ox + (c+1)*res) x [oy + r*res, oy + (r+1)*res)`` for a grid with origin
``(ox, oy)`` and resolution ``res``. Images read from disk (row 0 at the top) are flipped
on load so that this holds. Headings ``theta`` are radians, counter-clockwise from +x.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path

import numpy as np

# Scene occupancy codes.
FREE = 0
WALL = 1
OUTSIDE = 2  # unknown in the source map, or outside the building: solid for the robots


class Action(IntEnum):
    FORWARD = 0
    LEFT = 1
    RIGHT = 2
    STAY = 3  # a robot with no goal left waits; not one of the paper's three moves


@dataclass(frozen=True)
class GridGeometry:
    """Where a grid lies in the world."""

    shape: tuple[int, int]
    resolution: float
    origin: tuple[float, float]

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64)
        out = np.empty(xy.shape[:-1] + (2,), dtype=np.int64)  # np.stack costs more than the arithmetic here
        out[..., 0] = np.floor((xy[..., 1] - self.origin[1]) / self.resolution)
        out[..., 1] = np.floor((xy[..., 0] - self.origin[0]) / self.resolution)
        return out

    def cell_to_world(self, cells: np.ndarray) -> np.ndarray:
        cells = np.asarray(cells, dtype=np.float64)
        out = np.empty(cells.shape[:-1] + (2,), dtype=np.float64)
        out[..., 0] = self.origin[0] + (cells[..., 1] + 0.5) * self.resolution
        out[..., 1] = self.origin[1] + (cells[..., 0] + 0.5) * self.resolution
        return out

    def inside(self, cells: np.ndarray) -> np.ndarray:
        cells = np.asarray(cells)
        return (
            (cells[..., 0] >= 0)
            & (cells[..., 0] < self.shape[0])
            & (cells[..., 1] >= 0)
            & (cells[..., 1] < self.shape[1])
        )

    @property
    def extent(self) -> tuple[float, float]:
        """Width and height in metres."""
        return self.shape[1] * self.resolution, self.shape[0] * self.resolution


@dataclass(frozen=True)
class Scene:
    """Ground truth of one building floor."""

    name: str
    occupancy: np.ndarray  # (H, W) uint8: FREE / WALL / OUTSIDE
    heights: np.ndarray  # (H, W) float32 obstacle top in metres; 0 on free cells
    geometry: GridGeometry
    wall_height: float
    source: str  # "procedural:<bin>:<seed>", a file path, ...
    mesh_path: Path | None = None  # 3D collision/render geometry when the scene came from a mesh

    @property
    def free(self) -> np.ndarray:
        return self.occupancy == FREE

    @property
    def free_area_m2(self) -> float:
        return float(self.free.sum()) * self.geometry.resolution**2


@dataclass(frozen=True)
class CameraSpec:
    width: int = 128
    height: int = 128
    hfov_deg: float = 90.0
    near: float = 0.1
    far: float = 5.0
    mount_height: float = 0.4  # optical centre above the floor, metres

    @property
    def focal_px(self) -> float:
        return (self.width / 2.0) / np.tan(np.deg2rad(self.hfov_deg) / 2.0)


@dataclass(frozen=True)
class MotionSpec:
    forward_m: float = 0.065
    turn_deg: float = 12.5
    forward_noise_m: float = 0.005  # std of the executed forward distance
    turn_noise_deg: float = 0.5  # std of the executed rotation (and heading drift on forward)


@dataclass(frozen=True)
class RobotSpec:
    radius: float = 0.18
    height: float = 0.45
    camera: CameraSpec = field(default_factory=CameraSpec)
    motion: MotionSpec = field(default_factory=MotionSpec)


@dataclass(frozen=True)
class Observation:
    """What every robot senses after one synchronized step."""

    step: int
    poses: np.ndarray  # (N, 3) float64: x, y, theta (world, metres / radians)
    depth: np.ndarray | None  # (N, H, W) float32 z-depth in metres; 0 = no valid return
    bumped: np.ndarray  # (N,) bool: the last action was cut short by a collision


@dataclass
class OccupancyMap:
    """The fused map that all robots share."""

    geometry: GridGeometry
    explored: np.ndarray  # (H, W) bool
    occupied: np.ndarray  # (H, W) bool

    @property
    def open(self) -> np.ndarray:
        return self.explored & ~self.occupied

    def open_cells(self, within: np.ndarray | None = None, out: np.ndarray | None = None) -> int:
        """How many cells are open (explored, not occupied), counting only those set in ``within``
        when given (the coverage count on the ground truth). In place (``out``: a reusable bool
        work array) instead of ``open`` and a byte sum, which cost map-sized temporaries every step."""
        if within is None:
            out = np.greater(self.explored, self.occupied, out=out)  # for booleans a > b is a & ~b
        else:
            out = np.logical_and(self.explored, within, out=out)
            np.greater(out, self.occupied, out=out)
        return int(np.count_nonzero(out))


@dataclass(frozen=True)
class FrontierSet:
    cells: np.ndarray  # (K, 2) int64 frontier cells (row, col)
    nodes: np.ndarray  # (M, 2) int64 one representative frontier cell per pooled node
    node_sizes: np.ndarray  # (M,) int64 frontier cells pooled into each node

    @property
    def empty(self) -> bool:
        return len(self.nodes) == 0


@dataclass(frozen=True)
class Assignment:
    """One goal cell per robot; (-1, -1) means the robot has no goal."""

    goals: np.ndarray  # (N, 2) int64 cells (row, col)

    @staticmethod
    def none(n_robots: int) -> "Assignment":
        return Assignment(np.full((n_robots, 2), -1, dtype=np.int64))

    def has_goal(self) -> np.ndarray:
        return self.goals[:, 0] >= 0
