"""Controller decisions for given relative angles, and the stuck recovery."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from ncm_cli.controller import Controller
from ncm_cli.types import Action, MotionSpec

REPO = Path(__file__).resolve().parents[1]
CFG = OmegaConf.load(REPO / "conf" / "controller" / "default.yaml")
MOTION = MotionSpec()


def waypoint_at(pose, angle_deg, dist=1.0):
    a = pose[2] + np.deg2rad(angle_deg)
    return np.array([pose[0] + dist * np.cos(a), pose[1] + dist * np.sin(a)])


@pytest.mark.parametrize(
    "angle, expected",
    [(0.0, Action.FORWARD), (10.0, Action.FORWARD), (-12.0, Action.FORWARD), (13.0, Action.LEFT),
     (-13.0, Action.RIGHT), (90.0, Action.LEFT), (-170.0, Action.RIGHT), (179.0, Action.LEFT)],
)  # fmt: skip
@pytest.mark.parametrize("heading", [0.0, 2.5, -3.0])
def test_decision_for_relative_angle(angle, expected, heading):
    ctrl = Controller(CFG, MOTION)
    ctrl.reset(1)
    pose = np.array([1.0, -2.0, heading])
    act = ctrl.act(pose[None], waypoint_at(pose, angle)[None], np.zeros(1, bool))
    assert act.shape == (1,) and act[0] == expected


def test_several_robots_and_stay_without_waypoint():
    ctrl = Controller(CFG, MOTION)
    ctrl.reset(3)
    poses = np.array([[0, 0, 0.0], [1, 1, np.pi / 2], [2, 2, 0.0]])
    wps = np.array([[1.0, 0.0], [np.nan, np.nan], [2.0, 1.0]])  # ahead / none / right-behind
    acts = ctrl.act(poses, wps, np.zeros(3, bool))
    assert acts.tolist() == [Action.FORWARD, Action.STAY, Action.RIGHT]
    with pytest.raises(ValueError):
        ctrl.act(poses[:2], wps[:2], np.zeros(2, bool))


def test_turning_robot_keeps_direction_near_180_degrees():
    ctrl = Controller(CFG, MOTION)
    ctrl.reset(1)
    pose = np.array([0.0, 0.0, 0.0])
    assert ctrl.act(pose[None], waypoint_at(pose, 175.0)[None], [False])[0] == Action.LEFT
    pose[2] += np.deg2rad(MOTION.turn_deg)
    # The waypoint now lies at -172.5 deg: a plain sign test would turn back right.
    assert ctrl.act(pose[None], waypoint_at(pose, -172.5)[None], [False])[0] == Action.LEFT
    # Once it is within turn_hold_deg, the shorter way wins again.
    assert ctrl.act(pose[None], waypoint_at(pose, -60.0)[None], [False])[0] == Action.RIGHT


def run_until_recovery(ctrl, pose, wp):
    acts, before = [], int(ctrl.recoveries[0])
    for _ in range(CFG.bumps_to_recover + 2):
        bumped = bool(acts) and acts[-1] == Action.FORWARD  # a wall right ahead: every move bumps
        acts.append(ctrl.act(pose[None], wp[None], np.array([bumped]))[0])
        if ctrl.recoveries[0] > before:
            break
    return acts


def test_repeated_bumps_trigger_turn_away_then_drive():
    ctrl = Controller(CFG, MOTION)
    ctrl.reset(1)
    pose = np.array([0.0, 0.0, 0.0])
    wp = waypoint_at(pose, 5.0)  # slightly to the left, straight into the wall
    acts = run_until_recovery(ctrl, pose, wp)
    assert acts[: CFG.bumps_to_recover] == [Action.FORWARD] * CFG.bumps_to_recover
    assert ctrl.recoveries[0] == 1
    turn_steps = round(CFG.recovery_turn_deg / MOTION.turn_deg)
    rest = turn_steps + CFG.recovery_forward_steps - 1
    script = [acts[-1]] + [ctrl.act(pose[None], wp[None], [False])[0] for _ in range(rest)]
    assert script == [Action.LEFT] * turn_steps + [Action.FORWARD] * CFG.recovery_forward_steps
    # Then back to steering toward the waypoint (the pose never changed here: ahead-left).
    assert ctrl.act(pose[None], wp[None], [False])[0] == Action.FORWARD


def test_second_recovery_tries_the_other_side_and_bump_cuts_the_drive():
    ctrl = Controller(CFG, MOTION)
    ctrl.reset(1)
    pose = np.array([0.0, 0.0, 0.0])
    wp = waypoint_at(pose, -5.0)  # to the right: first escape turns right
    run_until_recovery(ctrl, pose, wp)
    turn_steps = round(CFG.recovery_turn_deg / MOTION.turn_deg)
    turns = [ctrl.act(pose[None], wp[None], [False])[0] for _ in range(turn_steps - 1)]
    assert set(turns) == {Action.RIGHT}
    assert ctrl.act(pose[None], wp[None], [False])[0] == Action.FORWARD
    # The escape drive bumps: the remaining forward moves are dropped.
    nxt = ctrl.act(pose[None], wp[None], [True])[0]
    assert nxt == Action.FORWARD and ctrl._queue[0] == []  # plain steering again (wp ahead)
    acts = run_until_recovery(ctrl, pose, wp)
    assert ctrl.recoveries[0] == 2 and acts[-1] == Action.LEFT  # the other side this time


def test_no_progress_triggers_recovery_but_turning_in_place_does_not():
    ctrl = Controller(CFG, MOTION)
    ctrl.reset(1)
    pose = np.array([0.0, 0.0, 0.0])
    wp = waypoint_at(pose, 0.0)
    # Forward commands that do not move the robot (wheels slipping), without bump reports.
    for _ in range(CFG.no_progress_steps):
        assert ctrl.act(pose[None], wp[None], [False])[0] == Action.FORWARD
    assert ctrl.recoveries[0] == 0
    ctrl.act(pose[None], wp[None], [False])
    assert ctrl.recoveries[0] == 1
    # Turning on the spot toward a waypoint behind is not "stuck".
    ctrl.reset(1)
    behind = waypoint_at(pose, 180.0)
    for _ in range(CFG.no_progress_steps * 2):
        ctrl.act(pose[None], behind[None], [False])
    assert ctrl.recoveries[0] == 0
    # Nor is a robot whose goal keeps changing (the waypoint jumps): the count restarts.
    ctrl.reset(1)
    for k in range(CFG.no_progress_steps * 2):
        ctrl.act(pose[None], waypoint_at(pose, 0.0, dist=1.0 + (k % 25 == 0))[None], [False])
    assert ctrl.recoveries[0] == 0


def test_look_at_turns_toward_a_point_but_never_drives():
    ctrl = Controller(CFG, MOTION)
    ctrl.reset(2)
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    behind = np.array([[-0.2, 0.05], [-0.2, 0.05]])  # a reached goal right behind both robots
    acts = []
    for _ in range(20):
        a = ctrl.act(poses, behind, np.zeros(2, bool), look_at=np.array([True, False]))
        acts.append(a)
        for i in range(2):  # apply the turns exactly
            poses[i, 2] += {Action.LEFT: 1, Action.RIGHT: -1}.get(Action(a[i]), 0) * np.deg2rad(MOTION.turn_deg)
    first = [int(a[0]) for a in acts]
    assert Action.FORWARD not in first and first[-1] == Action.STAY
    assert abs(np.angle(np.exp(1j * (poses[0, 2] - np.arctan2(0.05, -0.2))))) < np.deg2rad(CFG.angle_threshold_deg)
    assert Action.FORWARD in [int(a[1]) for a in acts]  # without the flag the robot drives there
