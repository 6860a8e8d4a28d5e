"""Hysteresis against goal swapping: on a tie or a near-tie, the previous assignment wins.

A planner that assigns robots to targets by a total cost (Hungarian, greedy, tours) meets exact
ties often in corridor buildings: two robots in one corridor, two frontiers beyond them, and
either order costs the same total, because both robots' distances differ by the same offset.
Replanned from scratch, each plan may pick the other order, and the robots turn round plan
after plan; on a large real map (ipa office_f) CoScan spent 4,000 steps so. The guard keeps
the order the robots already drive in when its total differs from the new order's by at most a
margin (``planner.hold_margin_m`` + ``planner.hold_margin_pct`` of the new total): a near-tie.
An order the planner rejected by more than that, either way, is its own choice and stands.

One margin, applied where each planner decides who goes where:
- ``keep_bonus``: the robot-to-frontier costs that every classical planner optimises over
  (``ClassicalPlanner.node_costs``) make a robot's previous goal (not reached, still a frontier,
  within ``planner.hold_match_m``) cheaper for it by the margin, so the planner's own objective
  (greedy pairs, Voronoi regions, tours, Hungarian) keeps it on a near-tie. (A guard that
  compared totals of robot-to-goal distance after the plan was tried first: it overrode Greedy's
  and VorSEG's own choices, 2-9 % more steps on training seeds.)
- ``hold_on_near_tie``: the same margin on the totals of a Hungarian assignment, for CoScan's
  cluster-to-robot step, whose targets are cluster centres rather than goals and where its
  swaps start (``planners/coscan.py``).
NeuralCoMapping keeps its own ``hold_goal_order`` (exact reorders; ``planner.hold_goals: false``),
so the bundled model plays as it was trained and scored.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from omegaconf import DictConfig
from scipy.optimize import linear_sum_assignment

from ncm_cli.errors import NcmError
from ncm_cli.planners.base import PlanningContext


@dataclass(frozen=True)
class HoldSettings:
    margin_m: float  # the previous order wins unless the new one is shorter by more than this ...
    margin_pct: float  # ... plus this percentage of the new order's total
    match_m: float  # a new goal this close to a robot's previous goal is the same frontier

    @staticmethod
    def from_cfg(cfg: DictConfig) -> "HoldSettings | None":
        """The planner config's guard, or None when ``hold_goals`` is off (configs stored before
        the key existed: off, as those runs planned)."""
        if not bool(cfg.get("hold_goals", False)):
            return None
        settings = HoldSettings(float(cfg.hold_margin_m), float(cfg.hold_margin_pct), float(cfg.hold_match_m))
        for key in ("margin_m", "margin_pct", "match_m"):
            value = getattr(settings, key)
            if not np.isfinite(value) or value < 0:
                raise NcmError(f"planner.hold_{key}={value} must be a number >= 0")
        return settings

    def tolerance(self, new_total: float) -> float:
        return self.margin_m + self.margin_pct / 100.0 * new_total


def hold_on_near_tie(cost: np.ndarray, chosen: np.ndarray, keeps: np.ndarray, settings: HoldSettings) -> np.ndarray:
    """The slot of every row: ``chosen``, or the order that keeps the previous targets when the
    two totals differ by at most ``settings.tolerance`` (a near-tie).

    ``cost`` (N, S): metres from row i to slot s; ``chosen`` (N,): the new plan's slot of each
    row (-1: none; the rows with one use each slot once); ``keeps`` (N, S) bool: slot s is what
    row i had before. The held order gives as many rows as possible what they had, and the other
    rows the remaining slots (their own new one where it is free, else by least total cost)."""
    chosen = np.asarray(chosen, dtype=np.int64)
    acting = np.flatnonzero(chosen >= 0)
    if len(acting) < 2:
        return chosen
    slots = chosen[acting]
    sub_cost = np.asarray(cost, dtype=np.float64)[np.ix_(acting, slots)]
    sub_keep = np.asarray(keeps, bool)[np.ix_(acting, slots)] & np.isfinite(sub_cost)
    if not sub_keep.any():
        return chosen
    # Most kept targets first, then the cheapest such matching.
    finite = sub_cost[np.isfinite(sub_cost)]
    big = (float(finite.max()) + 1.0) * (len(acting) + 1) if finite.size else 1.0
    rows, cols = linear_sum_assignment(np.where(sub_keep, np.nan_to_num(sub_cost, posinf=big), big * len(acting)))
    held = np.full(len(acting), -1, dtype=np.int64)
    for r, c in zip(rows, cols):
        if sub_keep[r, c]:
            held[r] = c
    own = np.arange(len(acting))  # row r of ``acting`` chose column r (slot ``slots[r]``)
    keeps_own = (held < 0) & ~np.isin(own, held)  # a row whose own new slot nobody kept takes it
    held[keeps_own] = own[keeps_own]
    free_cols = np.setdiff1d(own, held[held >= 0])
    rest = np.flatnonzero(held < 0)
    if len(rest):
        block = np.nan_to_num(sub_cost[np.ix_(rest, free_cols)], posinf=big)
        rr, cc = linear_sum_assignment(block)
        held[rest[rr]] = free_cols[cc]
    if np.array_equal(held, own):
        return chosen
    held_cost = sub_cost[np.arange(len(acting)), held]
    new_total = float(np.trace(sub_cost))
    if not np.isfinite(held_cost).all() or not np.isfinite(new_total):
        return chosen
    # A near-tie either way: a held order much shorter than the new one is no tie either, and the
    # planner chose the longer order by its own objective (greedy pairs, tours, balanced clusters).
    if abs(float(held_cost.sum()) - new_total) > settings.tolerance(new_total):
        return chosen
    out = chosen.copy()
    out[acting] = slots[held]
    return out


def keep_bonus(ctx: PlanningContext, cost: np.ndarray, settings: HoldSettings) -> np.ndarray:
    """``cost`` (robots, frontier nodes) with each robot's previous goal made cheaper by the
    margin: a node within ``match_m`` of the goal a robot still drives to (not reached, still a
    frontier) costs ``hold_margin_m`` + ``hold_margin_pct`` % less for that robot (never below 0).
    Every planner that optimises over these costs (greedy pairs, Voronoi regions, tours,
    Hungarian) then keeps the previous goal unless another is better by more than the margin."""
    previous = ctx.previous.goals
    if len(previous) != len(cost) or not len(ctx.frontiers.nodes):
        return cost
    live = (previous[:, 0] >= 0) & ~np.asarray(ctx.goal_reached, bool)
    if not live.any():
        return cost
    nodes = ctx.frontiers.nodes
    gap_m = np.abs(previous[:, None, :] - nodes[None, :, :]).max(axis=2) * ctx.map.geometry.resolution
    keeps = live[:, None] & (gap_m <= settings.match_m) & np.isfinite(cost)
    if not keeps.any():
        return cost
    out = cost.copy()
    out[keeps] = np.maximum(0.0, cost[keeps] - settings.margin_m - settings.margin_pct / 100.0 * cost[keeps])
    return out
