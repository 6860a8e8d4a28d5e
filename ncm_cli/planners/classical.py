"""Pieces shared by the classical planners (Greedy, VorSEG, mTSP, CoScan).

Conventions: a cost matrix is (robots, nodes) geodesic metres with ``inf`` for unreachable
pairs; an index vector holds one node index per robot, ``-1`` for "no goal". Nothing here
ever picks an ``inf`` entry.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from omegaconf import DictConfig

from ncm_cli.errors import NcmError
from ncm_cli.geodesic import GeodesicOracle
from ncm_cli.planners.base import GlobalPlanner, PlanningContext, ReplanEvents
from ncm_cli.planners.goal_hold import HoldSettings, keep_bonus
from ncm_cli.types import Assignment

# OR-Tools wants integer arc costs: solver costs are centimetres.
SOLVER_UNITS_PER_M = 100.0


class ClassicalPlanner(GlobalPlanner):
    """A planner that turns a ``PlanningContext`` into goals, keeps the previous order of goals
    on near-ties (``hold_goals``, ``goal_hold.py``) and, if configured (``replan_on_events``),
    asks for an early replan on the CoScan events."""

    def __init__(self, cfg: DictConfig):
        super().__init__(cfg)
        self.replan_on_events = bool(cfg.get("replan_on_events", False))
        self.hold = HoldSettings.from_cfg(cfg)
        self._has_goal: np.ndarray | None = None

    def reset(self, n_robots: int) -> None:
        super().reset(n_robots)
        self._has_goal = None

    def plan(self, ctx: PlanningContext) -> Assignment:
        n = len(ctx.robot_cells)
        if ctx.frontiers.empty or n == 0:
            assignment = Assignment.none(n)
        else:
            idx = self.assign(ctx)
            assignment = goals_from_indices(ctx.frontiers.nodes, idx)
        self._has_goal = assignment.has_goal()
        return assignment

    def assign(self, ctx: PlanningContext) -> np.ndarray:
        """(N,) node index per robot, -1 for none; called only with at least one node."""
        raise NotImplementedError

    def node_costs(self, ctx: PlanningContext) -> np.ndarray:
        """The (N, M) robot-to-node metres that ``assign`` optimises over, each robot's previous
        goal made cheaper by the near-tie margin (``hold_goals``; ``goal_hold.keep_bonus``)."""
        cost = robot_node_costs(ctx)
        return cost if self.hold is None else keep_bonus(ctx, cost, self.hold)

    def needs_replan(self, events: ReplanEvents) -> bool:
        # The authors' CoScan trigger: a robot reached (or gave up on) its goal, a goal is no
        # longer a frontier, or only one robot still has a goal. Robots that got no goal at the
        # last plan are ignored, or a robot with nothing to do would trigger a replan every step.
        if not self.replan_on_events or self._has_goal is None:
            return False
        had = self._has_goal
        if len(events.goal_reached) != len(had):
            return True  # the team changed under us: the old plan means nothing
        if np.any(np.asarray(events.goal_reached, bool) & had):
            return True
        if np.any(np.asarray(events.goal_not_frontier, bool) & had):
            return True
        return int(events.goals_left) == 1 and int(had.sum()) > 1


def goals_from_indices(nodes: np.ndarray, idx: np.ndarray) -> Assignment:
    idx = np.asarray(idx, dtype=np.int64)
    goals = np.full((len(idx), 2), -1, dtype=np.int64)
    ok = idx >= 0
    goals[ok] = np.asarray(nodes, dtype=np.int64)[idx[ok]]
    return Assignment(goals)


def robot_node_costs(ctx: PlanningContext) -> np.ndarray:
    """(N, M) geodesic metres from each robot to each frontier node (one cached field per robot)."""
    return ctx.geodesic.matrix(ctx.robot_cells, ctx.frontiers.nodes)


def greedy_assign(
    cost: np.ndarray,
    robots: np.ndarray | None = None,
    taken: np.ndarray | None = None,
) -> np.ndarray:
    """Globally closest (robot, node) pair first, then remove both and repeat.

    ``robots`` (N,) bool limits who is assigned (others get -1); ``taken`` (M,) bool marks nodes
    already chosen elsewhere. Robots left over once every node they can reach is taken share
    their nearest reachable node (taken or not), so that nobody idles while frontiers remain.
    """
    cost = np.asarray(cost, dtype=np.float64)
    n, m = cost.shape
    out = np.full(n, -1, dtype=np.int64)
    active = np.isfinite(cost).any(axis=1) if m else np.zeros(n, dtype=bool)
    if robots is not None:
        active &= np.asarray(robots, bool)
    if not active.any():
        return out
    free = np.ones(m, dtype=bool) if taken is None else ~np.asarray(taken, bool)
    work = cost.copy()
    work[~active] = np.inf
    work[:, ~free] = np.inf
    for _ in range(int(active.sum())):
        flat = int(np.argmin(work))
        i, j = divmod(flat, m)
        if not np.isfinite(work[i, j]):
            break
        out[i] = j
        work[i, :] = np.inf
        work[:, j] = np.inf
    for i in np.flatnonzero(active & (out < 0)):
        out[i] = int(np.argmin(cost[i]))  # finite: the robot is active
    return out


def fill_unassigned(cost: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Robots with -1 that can reach something get the nearest node nobody else chose
    (greedy among themselves), or share their nearest one if every reachable node is taken."""
    idx = np.asarray(idx, dtype=np.int64).copy()
    need = idx < 0
    if not need.any():
        return idx
    taken = np.zeros(cost.shape[1], dtype=bool)
    taken[idx[idx >= 0]] = True
    extra = greedy_assign(cost, robots=need, taken=taken)
    idx[need] = extra[need]
    return idx


def pool_nodes(
    nodes: np.ndarray,
    sizes: np.ndarray,
    cap: int,
    keep: np.ndarray | None = None,
) -> np.ndarray:
    """At most ``cap`` representative node indices that still cover every frontier region.

    Nodes are pooled on a square grid, with the smallest cell (searched by doubling, then
    bisection) that leaves at most ``cap`` groups; each group is represented by its largest
    node, and every ``keep`` node (e.g. each robot's nearest frontier) represents its group
    (more than one may share a group). Returns sorted indices into ``nodes``; all of them when
    there are no more than ``cap``.
    """
    m = len(nodes)
    keep = np.unique(np.asarray([] if keep is None else keep, dtype=np.int64).reshape(-1))
    keep = keep[keep >= 0]
    if m <= cap:
        return np.arange(m)
    pts = np.asarray(nodes, dtype=np.float64)
    sizes = np.asarray(sizes, dtype=np.float64)
    span = float(np.ptp(pts, axis=0).max()) + 1.0
    budget = max(1, cap - len(keep))  # groups that hold a keep node may add one node each

    pts = pts - pts.min(axis=0)

    def grouping(cell: float) -> tuple[np.ndarray, int]:
        keys = np.floor(pts / cell).astype(np.int64)
        flat = keys[:, 0] * (int(keys[:, 1].max()) + 1) + keys[:, 1]  # 1-D unique is much faster
        _, group = np.unique(flat, return_inverse=True)
        group = group.reshape(-1)
        return group, int(group.max()) + 1

    # Frontiers are curves at least as long as their bounding box, so a cell of span / cap
    # leaves about cap groups or more: start there. lo: too many groups (or a bound), hi: ok.
    hi = max(1.0, span / cap)
    lo = hi / 2.0
    while grouping(hi)[1] > budget and hi <= 2 * span:
        lo, hi = hi, hi * 2.0
    for _ in range(8):  # cell sizes only need to be right to a fraction of a cell
        mid = 0.5 * (lo + hi)
        if grouping(mid)[1] > budget:
            lo = mid
        else:
            hi = mid
    group, n_groups = grouping(hi)

    # Largest node per group (ties: lowest index), unless the group holds keep nodes.
    order = np.lexsort((np.arange(m), -sizes, group))
    first = np.ones(m, dtype=bool)
    first[1:] = group[order[1:]] != group[order[:-1]]
    rep = np.empty(n_groups, dtype=np.int64)
    rep[group[order[first]]] = order[first]
    kept = np.zeros(n_groups, dtype=bool)
    kept[group[keep]] = True
    chosen = np.concatenate([rep[~kept], keep])
    if len(chosen) > cap:  # more keep nodes than the pooling could absorb: drop small groups
        score = np.where(np.isin(chosen, keep), np.inf, sizes[chosen])
        chosen = chosen[np.argsort(-score, kind="stable")[: max(cap, len(keep))]]
    return np.sort(chosen)


def coarser_oracle(ctx: PlanningContext, downsample: int) -> GeodesicOracle:
    """The planning oracle, or a coarser one on the same snapshot when ``downsample`` asks
    for bigger cells (0 or anything not above the planning grid's factor: the planning oracle).

    Coarse cells are passable if any fine cell is, so walls thinner than the coarse cell may
    leak; use it only for estimates (clustering, tour order), never for reachability.
    """
    base = ctx.geodesic
    if downsample <= base.settings.downsample:
        return base
    return GeodesicOracle(ctx.map, replace(base.settings, downsample=int(downsample)))


def solver_enum(enum_holder, name: str, key: str):
    try:
        return getattr(enum_holder, str(name))
    except AttributeError:
        valid = ", ".join(k for k in enum_holder.Value.keys() if k != "UNSET")
        raise NcmError(f"planner.{key}={name!r} is not an OR-Tools choice; valid: {valid}") from None


def solve_open_routes(
    start_costs: np.ndarray,
    node_costs: np.ndarray,
    *,
    span_cost_coefficient: int,
    time_limit_ms: int,
    solution_limit: int,
    first_solution: str,
    metaheuristic: str,
) -> list[list[int]] | None:
    """Open multi-vehicle routes (free return to a dummy depot) through every node.

    ``start_costs`` (V, K) metres from each vehicle's start to each node (``inf``: that vehicle
    may not visit it; every node must be finite for some vehicle), ``node_costs`` (K, K) metres
    between nodes. Objective: total length + ``span_cost_coefficient`` * longest route (0 = sum).
    The search stops at a local optimum, after ``solution_limit`` improving solutions (0: no
    limit) or at ``time_limit_ms``, whichever comes first; the first two are deterministic, so
    keep the time limit as a safety net above what the solution limit needs.
    Returns each vehicle's node order (indices into the K nodes), or None if no solution came
    within the time limit.
    """
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    v, k = start_costs.shape
    # Indices: 0 the depot, 1..v the vehicle starts, v+1.. the nodes.
    size = 1 + v + k
    finite_costs = np.concatenate([start_costs[np.isfinite(start_costs)], node_costs[np.isfinite(node_costs)]])
    longest = float(finite_costs.max()) if finite_costs.size else 0.0
    # Arcs that must never be used cost more than any route made of allowed arcs.
    forbidden = int(np.ceil((longest * (k + 1) + 1.0) * SOLVER_UNITS_PER_M)) + 1
    mat = np.full((size, size), forbidden, dtype=np.int64)
    mat[:, 0] = 0  # open tours: returning to the dummy depot is free
    np.fill_diagonal(mat, 0)

    def to_units(d: np.ndarray) -> np.ndarray:
        return np.where(np.isfinite(d), np.round(d * SOLVER_UNITS_PER_M), forbidden).astype(np.int64)

    mat[1 : 1 + v, 1 + v :] = to_units(start_costs)
    mat[1 + v :, 1 + v :] = to_units(node_costs)
    np.fill_diagonal(mat, 0)

    manager = pywrapcp.RoutingIndexManager(size, v, list(range(1, 1 + v)), [0] * v)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(mat.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    if span_cost_coefficient > 0 and v > 1:
        routing.AddDimension(transit, 0, int(forbidden) * (k + 1), True, "length")
        routing.GetDimensionOrDie("length").SetGlobalSpanCostCoefficient(int(span_cost_coefficient))
    # A vehicle may only visit what its robot can reach (robots in separate components).
    # (SetAllowedVehiclesForIndex's Python binding rejects lists in OR-Tools 9.15.)
    barred = ~np.isfinite(start_costs)
    for j in np.flatnonzero(barred.any(axis=0)):
        routing.VehicleVar(manager.NodeToIndex(1 + v + int(j))).RemoveValues(
            [int(a) for a in np.flatnonzero(barred[:, j])]
        )

    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = solver_enum(
        routing_enums_pb2.FirstSolutionStrategy, first_solution, "first_solution"
    )
    params.local_search_metaheuristic = solver_enum(
        routing_enums_pb2.LocalSearchMetaheuristic, metaheuristic, "metaheuristic"
    )
    params.time_limit.FromMilliseconds(int(time_limit_ms))
    if solution_limit > 0:
        params.solution_limit = int(solution_limit)
    solution = routing.SolveWithParameters(params)
    if solution is None:
        return None
    routes: list[list[int]] = []
    for vehicle in range(v):
        order = []
        index = solution.Value(routing.NextVar(routing.Start(vehicle)))
        while not routing.IsEnd(index):
            order.append(manager.IndexToNode(index) - 1 - v)
            index = solution.Value(routing.NextVar(index))
        routes.append(order)
    return routes


def validate_choice(cfg: DictConfig, key: str, choices: tuple[str, ...]) -> str:
    value = str(cfg.get(key))
    if value not in choices:
        raise NcmError(f"planner.{key}={value!r} is not valid; choose one of: {', '.join(choices)}")
    return value


def check_solver_names(cfg: DictConfig, prefix: str = "") -> None:
    """Fail at construction, not at the first plan, on a misspelt OR-Tools strategy."""
    from ortools.constraint_solver import routing_enums_pb2

    solver_enum(routing_enums_pb2.FirstSolutionStrategy, cfg.get(prefix + "first_solution"), prefix + "first_solution")
    solver_enum(routing_enums_pb2.LocalSearchMetaheuristic, cfg.get(prefix + "metaheuristic"), prefix + "metaheuristic")
