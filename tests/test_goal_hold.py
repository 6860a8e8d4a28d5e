"""The near-tie guard against goal swapping (ncm_cli/planners/goal_hold.py) and the stall metrics."""

from __future__ import annotations

import numpy as np
import pytest

from ncm_cli.config import compose
from ncm_cli.episode import check_episode_config
from ncm_cli.episode.metrics import longest_stall
from ncm_cli.errors import NcmError
from ncm_cli.planners import make_planner
from ncm_cli.planners.goal_hold import HoldSettings, hold_on_near_tie, keep_bonus
from ncm_cli.types import Assignment

from test_planners import context, corridor_walls, frontiers_from_nodes, snapshot

SETTINGS = HoldSettings(margin_m=1.0, margin_pct=5.0, match_m=1.0)


def test_an_exact_tie_keeps_the_previous_order():
    cost = np.array([[19.0, 29.0], [18.0, 28.0]])  # both robots on the way to both goals
    keeps = np.eye(2, dtype=bool)  # robot i had slot i
    assert hold_on_near_tie(cost, np.array([1, 0]), keeps, SETTINGS).tolist() == [0, 1]
    # Without a margin the tie still holds: equal totals are no gain.
    assert hold_on_near_tie(cost, np.array([1, 0]), keeps, HoldSettings(0.0, 0.0, 1.0)).tolist() == [0, 1]


def test_a_clearly_shorter_new_order_wins():
    cost = np.array([[2.0, 30.0], [30.0, 2.0]])
    keeps = np.array([[False, True], [True, False]])  # they had the far goals
    assert hold_on_near_tie(cost, np.array([0, 1]), keeps, SETTINGS).tolist() == [0, 1]


def test_a_clearly_shorter_held_order_is_no_tie_either():
    # The planner chose the longer total by its own objective (greedy pairs, tours): it stands.
    cost = np.array([[2.0, 30.0], [30.0, 2.0]])
    keeps = np.eye(2, dtype=bool)
    assert hold_on_near_tie(cost, np.array([1, 0]), keeps, SETTINGS).tolist() == [1, 0]


def test_the_margin_decides_a_near_tie():
    cost = np.array([[10.0, 20.0], [10.5, 19.0]])  # held order 10 + 19 = 29, new 20 + 10.5 = 30.5: held is shorter
    keeps = np.eye(2, dtype=bool)
    assert hold_on_near_tie(cost, np.array([1, 0]), keeps, SETTINGS).tolist() == [0, 1]
    cost = np.array([[10.0, 20.0], [8.0, 24.0]])  # held 34, new 28: 6 m shorter, beyond 1 m + 5 % of 28
    assert hold_on_near_tie(cost, np.array([1, 0]), keeps, SETTINGS).tolist() == [1, 0]
    assert hold_on_near_tie(cost, np.array([1, 0]), keeps, HoldSettings(10.0, 0.0, 1.0)).tolist() == [0, 1]


def test_rows_without_a_previous_target_take_what_is_left():
    # Three robots, three slots; only robot 0 had a target (slot 2), which the new plan gave robot 2.
    cost = np.array([[5.0, 6.0, 5.0], [1.0, 9.0, 9.0], [9.0, 9.0, 5.0]])
    chosen = np.array([1, 0, 2])
    keeps = np.zeros((3, 3), dtype=bool)
    keeps[0, 2] = True
    held = hold_on_near_tie(cost, chosen, keeps, SETTINGS)
    # new: 6 + 1 + 5 = 12; held: robot 0 keeps slot 2 (5), robot 1 keeps its own slot 0 (1),
    # robot 2 takes the slot left (9): 15, beyond 12 + 1 + 0.6, so the new order stands.
    assert held.tolist() == [1, 0, 2]
    cost[2, 1] = 6.0  # now the held order costs 5 + 1 + 6 = 12: a tie, the previous target is kept
    assert hold_on_near_tie(cost, chosen, keeps, SETTINGS).tolist() == [2, 0, 1]


def test_no_previous_target_or_one_robot_changes_nothing():
    cost = np.array([[1.0, 2.0], [2.0, 1.0]])
    assert hold_on_near_tie(cost, np.array([1, 0]), np.zeros((2, 2), bool), SETTINGS).tolist() == [1, 0]
    assert hold_on_near_tie(cost[:1], np.array([1]), np.ones((1, 2), bool), SETTINGS).tolist() == [1]
    assert hold_on_near_tie(cost, np.array([-1, 0]), np.eye(2, dtype=bool), SETTINGS).tolist() == [-1, 0]


@pytest.mark.parametrize("name", ["greedy", "voronoi", "mtsp", "coscan"])
def test_every_classical_planner_keeps_its_robots_goals_on_a_corridor_tie(name):
    """Two robots 0.4 m apart in a corridor, two frontiers ahead of both: either order costs the
    same total, and the front robot is nearer to both by less than the 0.5 m margin. Given the
    other order as the previous plan, the margin keeps it; without it the planner may flip it
    (greedy always does here: its globally closest pair is the front robot's). VorSEG has the
    margin off by default (conf/planner/voronoi.yaml); here it is switched on."""
    cfg = compose([f"planner={name}"] + (["planner.hold_goals=true"] if name == "voronoi" else []))
    walls = corridor_walls(h=20, w=200)
    occ = snapshot(walls, np.ones_like(walls))
    goals = np.array([[10, 120], [10, 180]])
    frontiers = frontiers_from_nodes(goals)
    robots = np.array([[10, 10], [10, 14]])
    planner = make_planner(cfg.planner)
    planner.reset(2)
    fresh = planner.plan(context(occ, frontiers, robots, cfg))
    flipped = Assignment(fresh.goals[::-1].copy())
    ctx = context(occ, frontiers, robots, cfg)
    ctx = type(ctx)(**{**ctx.__dict__, "previous": flipped})
    planner.reset(2)
    assert planner.plan(ctx).goals.tolist() == flipped.goals.tolist()
    if name == "greedy":
        cfg.planner.hold_goals = False
        unguarded = make_planner(cfg.planner)
        unguarded.reset(2)
        assert unguarded.plan(ctx).goals.tolist() == fresh.goals.tolist() != flipped.goals.tolist()


def test_the_keep_bonus_lowers_only_a_live_previous_goal():
    cfg = compose(["planner=greedy"])
    walls = corridor_walls(h=20, w=200)
    occ = snapshot(walls, np.ones_like(walls))
    frontiers = frontiers_from_nodes([[10, 120], [10, 180], [10, 185]])
    ctx = context(occ, frontiers, np.array([[10, 10], [10, 20]]), cfg)
    cost = ctx.geodesic.matrix(ctx.robot_cells, frontiers.nodes)
    previous = Assignment(np.array([[10, 120], [10, 184]]))  # robot 1's goal moved one cell: within hold_match_m
    reached = np.array([True, False])
    ctx = type(ctx)(**{**ctx.__dict__, "previous": previous, "goal_reached": reached})
    out = keep_bonus(ctx, cost, SETTINGS)
    assert out[0].tolist() == cost[0].tolist()  # robot 0 reached its goal: nothing to keep
    # Robot 1: both nodes within 1 m of its goal are cheaper by 1 m + 5 %, the far one is not.
    assert out[1, 0] == cost[1, 0]
    np.testing.assert_allclose(out[1, 1:], cost[1, 1:] * 0.95 - 1.0)


def test_the_margin_is_on_for_the_classical_planners_but_vorseg():
    for name, on in (("greedy", True), ("mtsp", True), ("coscan", True), ("coscan_oracle", True), ("voronoi", False), ("ncm", False)):
        assert (HoldSettings.from_cfg(compose([f"planner={name}"]).planner) is not None) == on, name


def test_hold_settings_refuse_negative_margins():
    with pytest.raises(NcmError, match="planner.hold_margin_m=-1 is not valid"):  # the schema, when composed
        compose(["planner=coscan", "planner.hold_margin_m=-1"])
    cfg = compose(["planner=coscan"])
    cfg.planner.hold_margin_m = -1  # a config built in code, past the schema: the planner's own check
    with pytest.raises(NcmError, match="hold_margin_m"):
        make_planner(cfg.planner)
    assert HoldSettings.from_cfg(compose(["planner=ncm"]).planner) is None  # ncm holds its own way


def test_longest_stall_is_the_longest_stretch_gaining_less_than_the_threshold():
    curve = np.concatenate([np.linspace(0.0, 0.9, 10), np.full(50, 0.9), np.linspace(0.9, 0.99, 5), np.full(20, 0.9905)])
    # Coverage is 0.9 from step 10 (the ramp's last value) to step 61 (the next ramp's first):
    # 51 steps without a gain.
    assert longest_stall(curve, 0.001) == 51
    # A stall at the end counts: the last 20 steps plus the step into them gain nothing.
    assert longest_stall(np.concatenate([np.linspace(0, 1, 10), np.ones(100)]), 0.001) == 100
    # Coverage lost to noise and seen again is no gain.
    noisy = np.array([0.5, 0.6, 0.59, 0.6, 0.6, 0.7])
    assert longest_stall(noisy, 0.001) == 3
    assert longest_stall(np.array([0.4, 0.6, 0.6, 0.6]), 0.001, steps=np.array([10, 20, 200, 300])) == 280
    assert longest_stall(np.array([0.5]), 0.001) == 0


@pytest.mark.parametrize("override, key", [
    ("planner.plan_every=-1", "plan_every"),
    ("episode.stall_gain_pt=0", "stall_gain_pt"),
    ("episode.goal_switch_m=-2", "goal_switch_m"),
])
def test_bad_replanning_and_metric_keys_are_one_line_errors(override, key):
    with pytest.raises(NcmError, match=key):
        check_episode_config(compose([override]))


def test_coscan_on_events_with_the_margin_ends_the_stall_that_the_timer_made():
    """A procedural scene (no ipa map) where the timer-driven CoScan of before swaps goals: its
    robots changed an unreached goal 0.137 times per plan and went 1,040 steps without 0.1 point of
    coverage. CoScan as configured now plans on its events and holds near-ties (0.062, 261 steps
    on this host). Two mp3d-large episodes, about 40 s."""
    from ncm_cli.episode import run_episode

    scene = "procedural:mp3d-large:1000"
    fixed = run_episode(compose(["planner=coscan", "sim=grid"]), scene, 0)
    timer = run_episode(compose(["planner=coscan", "sim=grid", "planner.plan_every=25", "planner.hold_goals=false"]), scene, 0)
    assert timer.longest_stall_steps > 900 and timer.goal_switches > 0.1  # the scene shows the problem
    assert fixed.done_reason == "complete"
    assert fixed.longest_stall_steps < 600
    assert fixed.goal_switches < timer.goal_switches / 1.5
    assert fixed.steps < timer.steps
