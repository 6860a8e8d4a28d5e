"""The simulator interface both backends implement, and what they share.

Conventions every backend follows (the mapping stage relies on them):

- ``Observation.poses`` are true robot poses ``x, y, theta``; the depth camera sits on the robot
  axis at ``(x, y, camera.mount_height)``, looks along ``theta`` and is level (no pitch, no roll).
  The robot's own body is never seen (it lies behind the near plane / is culled from inside).
- ``depth[n, i, j]`` is z-depth in metres of a pinhole camera with focal length
  ``camera.focal_px`` (square pixels) and principal point at the image centre; row ``i = 0`` is
  the top of the image, column ``j = 0`` the left (the +theta side); pixel centres lie at
  ``i + 0.5, j + 0.5``. A pixel is 0 where nothing lies within ``[near, far]``.
- One action per robot per step; all robots act during the same step. FORWARD drives
  ``forward_m + N(0, forward_noise_m)`` along the heading the robot had when the step began
  and adds a heading drift ``N(0, turn_noise_deg)``; LEFT / RIGHT turn ``+-turn_deg +
  N(0, turn_noise_deg)`` in place (LEFT = counter-clockwise); STAY does nothing. The noise comes
  from ``np.random.default_rng(seed)`` of ``reset`` and is drawn for every robot every step,
  whatever the action, so one robot's choice never shifts another robot's noise.
- The world ends at the scene grid: its border behaves like an OUTSIDE cell (solid, wall height).
- A non-FREE cell is a solid column from the floor up to its height; a solid cell whose height
  is not positive counts as a full wall (``scene.wall_height``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ncm_cli.errors import NcmError
from ncm_cli.types import FREE, Action, Observation, RobotSpec, Scene


class Simulator(ABC):
    """Steps N robots through a scene and renders what they see."""

    robot: RobotSpec

    @abstractmethod
    def reset(self, scene: Scene, start_poses: np.ndarray, seed: int) -> Observation:
        """Place the robots at ``start_poses`` (N, 3) in ``scene``; seed the action noise."""

    @abstractmethod
    def step(self, actions: np.ndarray) -> Observation:
        """Execute one ``Action`` per robot and observe."""

    @abstractmethod
    def close(self) -> None:
        """Release the backend's resources; the simulator may not be used afterwards."""

    @abstractmethod
    def _observe(self, bumped: np.ndarray) -> Observation:
        """Depth images (when enabled) and poses of the current state."""

    def _start_episode(self, poses: np.ndarray, seed: int) -> Observation:
        """The end of every reset(): a fresh noise stream, the step counter, the first observation."""
        self.poses = poses
        self.motion = MotionModel(self.robot, seed)
        self.step_count = 0
        return self._observe(np.zeros(len(poses), dtype=bool))

    def _commanded_motion(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The start of every step(): checked actions -> noisy (distance, rotation) per robot."""
        if getattr(self, "motion", None) is None:
            raise NcmError("call reset() before step()")
        return self.motion.sample(check_actions(actions, len(self.poses)))

    def __enter__(self) -> "Simulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------
# Shared pieces


class MotionModel:
    """The noisy action model, identical in both backends."""

    def __init__(self, robot: RobotSpec, seed: int):
        self.motion = robot.motion
        self.rng = np.random.default_rng(seed)

    def sample(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Commanded forward distance (m, >= 0) and rotation (rad) per robot."""
        m = self.motion
        noise = self.rng.standard_normal((len(actions), 2))
        forward = actions == Action.FORWARD
        left = actions == Action.LEFT
        right = actions == Action.RIGHT
        dist = np.where(forward, np.maximum(0.0, m.forward_m + m.forward_noise_m * noise[:, 0]), 0.0)
        turn = np.deg2rad(m.turn_deg) * (left.astype(np.float64) - right.astype(np.float64))
        moving = forward | left | right
        dtheta = np.where(moving, turn + np.deg2rad(m.turn_noise_deg) * noise[:, 1], 0.0)
        return dist, dtheta


def wrap_angle(theta: np.ndarray) -> np.ndarray:
    return (np.asarray(theta) + np.pi) % (2.0 * np.pi) - np.pi


def check_actions(actions: np.ndarray, n_robots: int) -> np.ndarray:
    actions = np.asarray(actions)
    if actions.shape != (n_robots,):
        raise NcmError(f"expected {n_robots} actions, one per robot, got shape {actions.shape}")
    valid = {int(a) for a in Action}
    if not set(np.unique(actions).astype(int).tolist()) <= valid:
        raise NcmError(f"actions must be one of {sorted(valid)} (FORWARD, LEFT, RIGHT, STAY), got {actions}")
    return actions.astype(np.int64)


def check_start_poses(start_poses: np.ndarray) -> np.ndarray:
    poses = np.asarray(start_poses, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 3 or len(poses) == 0:
        raise NcmError(f"start poses must be an (N, 3) array of x, y, theta, got shape {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise NcmError("start poses contain NaN or infinite values")
    out = poses.copy()
    out[:, 2] = wrap_angle(out[:, 2])
    return out


def solid_heights(scene: Scene) -> np.ndarray:
    """(H, W) float32 top of the solid column of every cell, 0 on free cells."""
    solid = scene.occupancy != FREE
    h = np.where(solid, scene.heights.astype(np.float32), np.float32(0.0))
    h = np.where(solid & ~(h > 0), np.float32(scene.wall_height), h)
    return h.astype(np.float32)


def padded_heights(scene: Scene) -> tuple[np.ndarray, tuple[float, float]]:
    """``solid_heights`` with a one-cell frame of wall height, and the padded grid's origin."""
    h = np.pad(solid_heights(scene), 1, mode="constant", constant_values=np.float32(scene.wall_height))
    res = scene.geometry.resolution
    ox, oy = scene.geometry.origin
    return h, (ox - res, oy - res)
