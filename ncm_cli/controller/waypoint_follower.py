"""Waypoint -> discrete action, with a scripted escape when a robot is stuck.

Per robot: theta = bearing of the waypoint relative to the heading (CCW positive). FORWARD when
|theta| < ``angle_threshold_deg``, otherwise turn toward it (LEFT for theta > 0). Near theta = 180
degrees the sign flips with every bit of noise, so a robot that is already turning keeps its
direction while the waypoint is more than ``turn_hold_deg`` off. STAY without a waypoint.

Stuck: ``bumps_to_recover`` collisions within the last ``bump_window_steps`` steps, or less than
``no_progress_m`` of net motion over ``no_progress_steps`` steps in which the robot had a waypoint
and mostly tried to go forward (a waypoint jumping by more than ``waypoint_jump_m`` -- a new
goal -- restarts that count). Recovery: turn ``recovery_turn_deg`` away (first toward the side
the waypoint lies on, which slides along the wall in front; the other side on the next
consecutive attempt), then ``recovery_forward_steps`` forward moves (cut short by a bump). There
is no reverse action, so turning away and driving off is how a robot backs off.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ncm_cli.types import Action, MotionSpec


class Controller:
    def __init__(self, cfg_controller, motion: MotionSpec):
        cfg = cfg_controller
        self.threshold = np.deg2rad(float(cfg.angle_threshold_deg))
        self.hold = np.deg2rad(float(cfg.turn_hold_deg))
        self.bump_window = max(1, int(cfg.bump_window_steps))
        self.bumps_to_recover = max(1, int(cfg.bumps_to_recover))
        self.no_progress_steps = max(2, int(cfg.no_progress_steps))
        self.no_progress_m = float(cfg.no_progress_m)
        self.turn_steps = max(1, int(round(float(cfg.recovery_turn_deg) / float(motion.turn_deg))))
        self.forward_steps = max(0, int(cfg.recovery_forward_steps))
        self.jump_m = float(cfg.waypoint_jump_m)
        self.reset(0)

    def reset(self, n_robots: int) -> None:
        n = int(n_robots)
        self.n = n
        self._bumps = [deque(maxlen=self.bump_window) for _ in range(n)]
        self._trail = [deque(maxlen=self.no_progress_steps) for _ in range(n)]  # (x, y, forward?)
        self._queue: list[list[Action]] = [[] for _ in range(n)]
        self._last = np.full(n, int(Action.STAY), dtype=np.int64)
        self._side = np.ones(n, dtype=np.int64)  # +1 = turn left first
        self._attempts = np.zeros(n, dtype=np.int64)  # consecutive recoveries without progress
        self.recoveries = np.zeros(n, dtype=np.int64)
        self._waypoint = np.full((n, 2), np.nan)

    def relative_angle(self, pose, waypoint) -> float:
        bearing = np.arctan2(waypoint[1] - pose[1], waypoint[0] - pose[0])
        return float(np.angle(np.exp(1j * (bearing - pose[2]))))

    def act(self, poses: np.ndarray, waypoints_world: np.ndarray, bumped: np.ndarray, look_at=None) -> np.ndarray:
        """(N,) int64 ``Action`` values; ``waypoints_world`` rows of NaN mean no waypoint (STAY);
        ``look_at`` (N,) bool marks waypoints to turn toward without driving there."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        waypoints = np.asarray(waypoints_world, dtype=np.float64).reshape(-1, 2)
        bumped = np.asarray(bumped, dtype=bool).reshape(-1)
        if len(poses) != self.n:
            raise ValueError(f"controller was reset for {self.n} robots, got {len(poses)} poses")
        look = np.zeros(self.n, bool) if look_at is None else np.asarray(look_at, dtype=bool).reshape(-1)
        out = np.empty(self.n, dtype=np.int64)
        for i in range(self.n):
            out[i] = self._act_one(i, poses[i], waypoints[i], bool(bumped[i]), bool(look[i]))
        self._last = out.copy()
        return out

    def _act_one(self, i: int, pose, waypoint, bumped: bool, look: bool) -> Action:
        tried_forward = self._last[i] == Action.FORWARD
        self._bumps[i].append(bumped and tried_forward)
        if not np.all(np.isfinite(waypoint)):
            self._waypoint[i] = np.nan
            self._queue[i].clear()
            self._trail[i].clear()
            self._attempts[i] = 0
            return Action.STAY
        queue = self._queue[i]
        if queue:
            if bumped and tried_forward:  # the escape ran into something: stop driving
                while queue and queue[0] == Action.FORWARD:
                    queue.pop(0)
            if queue:
                action = queue.pop(0)
                self._trail[i].append((pose[0], pose[1], action == Action.FORWARD))
                return action
        prev = self._waypoint[i]
        if np.all(np.isfinite(prev)) and np.hypot(*(waypoint - prev)) > self.jump_m:
            self._trail[i].clear()  # a new goal: progress is measured afresh
        self._waypoint[i] = waypoint
        theta = self.relative_angle(pose, waypoint)
        if self._stuck(i, pose):
            return self._start_recovery(i, pose, theta)
        action = self._steer(i, pose, waypoint, theta, look)
        self._trail[i].append((pose[0], pose[1], action == Action.FORWARD))
        return action

    def _steer(self, i: int, pose, waypoint, theta: float, look: bool = False) -> Action:
        dist = np.hypot(waypoint[0] - pose[0], waypoint[1] - pose[1])
        if dist < 1e-6:
            return Action.STAY
        if abs(theta) < self.threshold:
            return Action.STAY if look else Action.FORWARD
        last = self._last[i]
        if abs(theta) > self.hold and last in (Action.LEFT, Action.RIGHT):
            return Action(last)
        return Action.LEFT if theta > 0 else Action.RIGHT

    def _stuck(self, i: int, pose) -> bool:
        if sum(self._bumps[i]) >= self.bumps_to_recover:
            return True
        trail = self._trail[i]
        if len(trail) < trail.maxlen:
            return False
        forward = sum(1 for t in trail if t[2])
        moved = np.hypot(pose[0] - trail[0][0], pose[1] - trail[0][1])
        if moved >= self.no_progress_m:
            self._attempts[i] = 0
        return forward * 2 >= len(trail) and moved < self.no_progress_m

    def _start_recovery(self, i: int, pose, theta: float) -> Action:
        side = 1 if theta >= 0 else -1
        if self._attempts[i] % 2 == 1:
            side = -self._side[i]  # the previous side did not help: try the other one
        self._side[i] = side
        self._attempts[i] += 1
        self.recoveries[i] += 1
        turn = Action.LEFT if side > 0 else Action.RIGHT
        self._queue[i] = [turn] * self.turn_steps + [Action.FORWARD] * self.forward_steps
        self._bumps[i].clear()
        self._trail[i].clear()
        action = self._queue[i].pop(0)
        self._trail[i].append((pose[0], pose[1], False))
        return action
