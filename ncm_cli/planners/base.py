"""The one interface every global planner implements.

The episode loop builds a ``PlanningContext`` at each planning cycle (and whenever a planner
asks for an event-driven replan) and receives an ``Assignment``; it never knows which planner
it is running.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from omegaconf import DictConfig

from ncm_cli.geodesic import GeodesicOracle
from ncm_cli.types import Assignment, FrontierSet, OccupancyMap


@dataclass(frozen=True)
class PlanningContext:
    step: int
    map: OccupancyMap
    frontiers: FrontierSet
    robot_cells: np.ndarray  # (N, 2) int64 map cells of the robots
    robot_poses: np.ndarray  # (N, 3) x, y, theta
    geodesic: GeodesicOracle  # fields on this map snapshot, cached
    previous: Assignment  # the goals in force until now (may be Assignment.none)
    goal_reached: np.ndarray  # (N,) bool: robot i reached (or gave up on) its goal since the last plan
    rng: np.random.Generator  # the planner's own stream, seeded per episode
    # Each robot's own map (from its own depth images only), only for planners whose class sets
    # ``per_robot_maps = True`` (ANS-DeCen); None otherwise, and the loop keeps no such maps.
    robot_maps: tuple[OccupancyMap, ...] | None = None
    # The ground-truth open cells (map geometry), only for planners whose class sets
    # ``privileged = True`` (teachers for imitation, e.g. CoScan-Oracle); None for every other.
    truth: np.ndarray | None = None


class GlobalPlanner(ABC):
    """Assign frontier goals to robots."""

    name: str = "planner"
    # True: the episode loop also keeps one map per robot, hands them in ``ctx.robot_maps`` and
    # drives each robot's local planner on its own map (a decentralised team shares no map).
    per_robot_maps: bool = False
    # True: the loop also hands the ground truth in ``ctx.truth``. Such a planner cannot be
    # deployed (no robot knows the building beforehand); it serves as a teacher or a reference.
    privileged: bool = False

    def __init__(self, cfg: DictConfig):
        self.cfg = cfg  # the composed `planner` config group

    def reset(self, n_robots: int) -> None:
        """Start of an episode: forget any per-episode state."""
        self.n_robots = n_robots

    @abstractmethod
    def plan(self, ctx: PlanningContext) -> Assignment:
        """Goals for every robot. Robots may get (-1, -1) when there is nothing left for them."""

    def needs_replan(self, events: "ReplanEvents") -> bool:
        """Between planning cycles: whether an event warrants planning now (default: never)."""
        return False


@dataclass(frozen=True)
class ReplanEvents:
    """Cheap facts the loop checks every step, so a planner can ask for an early replan."""

    step: int
    goal_reached: np.ndarray  # (N,) bool
    goal_not_frontier: np.ndarray  # (N,) bool: the goal cell is no longer a frontier
    goals_left: int  # robots that still have a goal
