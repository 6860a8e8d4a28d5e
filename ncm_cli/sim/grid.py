"""Grid backend: kinematic robots on the scene grid, depth by 2.5D ray casting.

A forward move sweeps the robot disk along its heading and stops where it would first touch a
solid cell or another robot (exact disk-versus-square and disk-versus-disk sweeps); the move is
then cut short and the robot reports a bump. Robots move one after another in index order
within a step, each against the others' current positions, so they never overlap. Turns are
in place and cannot collide (the base is round).
"""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from ncm_cli.errors import NcmError
from ncm_cli.sim.base import MotionModel, Simulator, check_start_poses, padded_heights, wrap_angle
from ncm_cli.sim.raycast import HeightFieldCamera
from ncm_cli.types import Observation, RobotSpec, Scene

_STOP_SHORT_M = 1e-6  # a blocked move ends this far before the contact point
_TOUCH_M = 1e-9  # closer than this to contact counts as touching


class GridSimulator(Simulator):
    def __init__(self, robot: RobotSpec, cfg: DictConfig):
        self.robot = robot
        self.cfg = cfg
        self.render_depth = bool(cfg.render_depth)
        self._scene_key = None
        self.poses = np.zeros((0, 3))
        self.motion: MotionModel | None = None
        self.step_count = 0
        self.load_s = 0.0

    def reset(self, scene: Scene, start_poses: np.ndarray, seed: int) -> Observation:
        import time

        poses = check_start_poses(start_poses)
        key = (id(scene), scene.name, scene.source, scene.occupancy.shape)
        t0 = time.perf_counter()
        if key != self._scene_key:
            self._world = CollisionWorld(scene)
            heights, origin = padded_heights(scene)
            self._camera = HeightFieldCamera(
                heights, origin, scene.geometry.resolution, self.robot.camera, self.robot.radius, self.robot.height
            )
            self._scene_key = key
            self._scene = scene  # keeps id(scene) from being reused while cached
        self.load_s = time.perf_counter() - t0
        check_clearance(scene, poses, self.robot.radius, self._world)
        return self._start_episode(poses, seed)

    def step(self, actions: np.ndarray) -> Observation:
        dist, dtheta = self._commanded_motion(actions)
        poses = self.poses.copy()
        bumped = np.zeros(len(poses), dtype=bool)
        radius = self.robot.radius
        for i in np.nonzero(dist > 0)[0]:
            u = np.array([np.cos(poses[i, 2]), np.sin(poses[i, 2])])
            others = np.delete(poses[:, :2], i, axis=0)
            free = self._world.sweep(poses[i, :2], u, dist[i], radius, others, 2.0 * radius)
            if free < dist[i]:
                bumped[i] = True
                free = max(0.0, free - _STOP_SHORT_M)
            poses[i, :2] += free * u
        poses[:, 2] = wrap_angle(poses[:, 2] + dtheta)
        self.poses = poses
        self.step_count += 1
        return self._observe(bumped)

    def close(self) -> None:
        self.motion = None

    def _observe(self, bumped: np.ndarray) -> Observation:
        depth = None
        if self.render_depth:
            depth = self._camera.render(self.poses[:, :2], self.poses[:, 2], others=self.poses[:, :2])
        return Observation(step=self.step_count, poses=self.poses.copy(), depth=depth, bumped=bumped)


class CollisionWorld:
    """The solid cells of a scene (with the grid's border as a frame) for disk sweeps."""

    def __init__(self, scene: Scene):
        heights, origin = padded_heights(scene)
        self.solid = heights > 0
        self.origin = np.asarray(origin, dtype=np.float64)
        self.res = float(scene.geometry.resolution)

    def _cells_near(self, lo_xy: np.ndarray, hi_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Boxes (lo, hi) of the solid cells overlapping the world rectangle [lo_xy, hi_xy]."""
        rows, cols = self.solid.shape
        c0, r0 = np.floor((lo_xy - self.origin) / self.res).astype(int)
        c1, r1 = np.floor((hi_xy - self.origin) / self.res).astype(int)
        c0, c1 = max(c0, 0), min(c1, cols - 1)
        r0, r1 = max(r0, 0), min(r1, rows - 1)
        if c1 < c0 or r1 < r0:
            return np.zeros((0, 2)), np.zeros((0, 2))
        rr, cc = np.nonzero(self.solid[r0 : r1 + 1, c0 : c1 + 1])
        lo = self.origin + np.stack([cc + c0, rr + r0], axis=1) * self.res
        return lo, lo + self.res

    def clearance(self, p: np.ndarray, reach: float) -> float:
        """Distance from point ``p`` to the nearest solid cell (``inf`` beyond ``reach``)."""
        lo, hi = self._cells_near(p - reach, p + reach)
        if len(lo) == 0:
            return np.inf
        gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        return float(np.sqrt((gap**2).sum(1)).min())

    def sweep(
        self, p: np.ndarray, u: np.ndarray, dist: float, radius: float, centres: np.ndarray, centre_radius: float
    ) -> float:
        """How far a disk of ``radius`` at ``p`` moves along unit ``u`` (at most ``dist``) before it
        touches a solid cell or a disk of ``centre_radius`` around one of ``centres``; ``dist``
        when nothing is in the way."""
        end = p + dist * u
        margin = radius + self.res
        lo, hi = self._cells_near(np.minimum(p, end) - margin, np.maximum(p, end) + margin)
        t = min(_sweep_boxes(p, u, radius, lo, hi), _sweep_circles(p, u, centres, centre_radius))
        return float(min(t, dist))


def _sweep_boxes(p: np.ndarray, u: np.ndarray, radius: float, lo: np.ndarray, hi: np.ndarray) -> float:
    """First contact time of a disk moving from ``p`` along ``u`` with boxes, or ``inf``.

    The disk touches a box when its centre enters the box grown by the radius: the union of two
    grown slabs and four corner circles."""
    if len(lo) == 0:
        return np.inf
    closest = np.clip(p, lo, hi)
    away = p - closest
    gap = np.sqrt((away**2).sum(1))
    touching = gap < radius + _TOUCH_M
    # Already in contact: blocked unless the move increases the distance (convex, so it keeps
    # increasing afterwards).
    if np.any(touching & ((away @ u < 0.0) | (gap == 0.0))):
        return 0.0
    lo_f, hi_f = lo[~touching], hi[~touching]
    if len(lo_f) == 0:
        return np.inf
    r = radius
    grow_x = np.array([r, 0.0])
    grow_y = np.array([0.0, r])
    t = np.minimum(_slab_entry(p, u, lo_f - grow_x, hi_f + grow_x), _slab_entry(p, u, lo_f - grow_y, hi_f + grow_y))
    corners = np.concatenate(
        [lo_f, hi_f, np.stack([lo_f[:, 0], hi_f[:, 1]], 1), np.stack([hi_f[:, 0], lo_f[:, 1]], 1)]
    )
    t_c = _circle_entry(p, u, corners, r)
    return float(min(t.min(), t_c.min()))


def _slab_entry(p: np.ndarray, u: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Entry time (>= 0) of the ray ``p + t u`` into each box, ``inf`` where it misses."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / u
        t1 = (lo - p) * inv
        t2 = (hi - p) * inv
    t_near = np.minimum(t1, t2)
    t_far = np.maximum(t1, t2)
    # A ray parallel to an axis enters that slab never or always.
    for k in range(2):
        if u[k] == 0.0:
            inside = (lo[:, k] <= p[k]) & (p[k] <= hi[:, k])
            t_near[:, k] = np.where(inside, -np.inf, np.inf)
            t_far[:, k] = np.where(inside, np.inf, -np.inf)
    enter = t_near.max(1)
    leave = t_far.min(1)
    return np.where((enter <= leave) & (enter >= 0.0), enter, np.inf)


def _circle_entry(p: np.ndarray, u: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    if len(centres) == 0:
        return np.full(1, np.inf)
    rel = p - centres
    b = rel @ u
    c = (rel**2).sum(1) - radius * radius
    disc = b * b - c
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc >= 0.0) & (t >= 0.0), t, np.inf)


def _sweep_circles(p: np.ndarray, u: np.ndarray, centres: np.ndarray, radius: float) -> float:
    if len(centres) == 0:
        return np.inf
    rel = p - centres
    gap = np.sqrt((rel**2).sum(1))
    touching = gap < radius + _TOUCH_M
    if np.any(touching & (rel @ u < 0.0)):
        return 0.0
    return float(_circle_entry(p, u, centres[~touching], radius).min())


def check_clearance(scene: Scene, poses: np.ndarray, radius: float, world: CollisionWorld | None = None) -> None:
    """NcmError unless every robot disk is clear of the solid cells and of the other robots."""
    world = world or CollisionWorld(scene)
    tol = 1e-3  # start poses computed on the grid may graze a wall by rounding
    for i, (x, y, _) in enumerate(poses):
        gap = world.clearance(np.array([x, y]), 2.0 * radius)
        if gap < radius - tol:
            raise NcmError(
                f"start pose {i} at ({x:.2f}, {y:.2f}) is {gap:.2f} m from a wall or the map edge; "
                f"the robot needs {radius:.2f} m"
            )
    if len(poses) > 1:
        d = np.hypot(*(poses[:, None, :2] - poses[None, :, :2]).transpose(2, 0, 1))
        d[np.diag_indices(len(poses))] = np.inf
        i, j = np.unravel_index(np.argmin(d), d.shape)
        if d[i, j] < 2.0 * radius - tol:
            raise NcmError(f"start poses {min(i, j)} and {max(i, j)} overlap ({d[i, j]:.2f} m apart)")
