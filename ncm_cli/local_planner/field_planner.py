"""Local planner: an FMM field from the goal over the fused map -> the robot's next waypoint.

- Traversable: every cell farther than the robot radius (+ ``local_inflate_extra_m``) from an
  occupied cell; unknown space counts as traversable (the robots plan optimistically through
  what nobody has seen yet, as in the paper). The cells around the goal that are not obstacles
  stay traversable so that a goal next to a wall can still be approached.
- Obstacle resistance (``obstacle_resistance``): the cost of moving through a cell is divided by
  ``eps + min(tau, D_o) * lambda_o`` (D_o: distance to the nearest obstacle, cells), i.e. the
  field is the FMM *travel time* with that speed. Dividing the finished distance field point by
  point instead would put a local minimum in front of every doorway (the door's cells cost
  twice as much as the room's), where a robot following the descent would stall; as a speed the
  cost bends the paths away from walls and the field keeps a single minimum at the goal.
  Without resistance the plain distance (``ncm_cli.geodesic.fmm_distance``) is used.
- Waypoint: follow the steepest descent (8-neighbours, no cutting between two blocked cells) for
  ``local_lookahead_m`` and take the farthest point of that chain the robot can see in a straight
  line (so a waypoint never lies across a corner's inflated margin).
- Speed: the field is computed on a window bounding robot and goal plus ``local_window_margin_m``
  (the margin doubles, up to the whole map, when the robot is cut off inside the window or its
  path runs along the window's edge) and cached per robot. It is recomputed only when the goal
  changes, the robot leaves the window, or newly occupied cells appear within the inflated
  margin + ``local_replan_near_m`` (+ 1 cell, as the path is checked every other cell) of the
  robot's remaining path; an unreachable goal is retried every
  ``local_unreachable_retry_steps`` calls if the map changed. ``replans`` counts why fields
  were rebuilt, ``fields_computed`` the FMM runs. A field whose robot is cut off from the goal
  (an 8-connected labelling is much cheaper than the march) is not marched at all, and when
  the cut-off region does not reach the window's edge the window growth jumps to the whole
  map at once (``fields_skipped``): in a large team's start cluster nine fields in ten are such.
- Tight doors: when the goal is unreachable with the full margin, the planner tries again with
  robot radius + ``local_inflate_tight_extra_m`` (the global planner's coarse grid keeps narrow
  gaps open, so its goals may lie behind a door only just wider than the robot). Re-plans for
  the same goal keep the margin it needed.
- Other robots: the fused map does not hold robot bodies (``mapping.robot_bodies``), so robots
  within ``local_avoid_range_m`` are stamped into the field's obstacles (disks of radius +
  ``local_avoid_margin_m``, inflated like walls). Their cells come from ``others`` or, by default,
  from the cells the planner was last called with for them (robots without a goal stand still,
  robots with one are at most a step stale). The field is rebuilt when such a robot arrives,
  leaves or moves ``local_avoid_update_m``. When another robot stands on the goal, the field
  leads to the ring of cells around it and the goal counts as reached there (it cannot get any
  closer). A path plugged by robots (one standing in a door) makes the goal ``"unreachable"``
  until they move (retried like any unreachable goal): driving into a robot that may never
  leave only ends in endless bumping.

Statuses: ``"ok"`` (follow the waypoint), ``"reached"`` (within ``local_goal_radius_m``),
``"unreachable"`` (no traversable path on the whole map, or robots plug it), and for teams of
at least ``local_blocked_wait_min_robots`` ``"blocked"``: robots plug a path the map has.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as dc_field

import numpy as np
import skfmm
from scipy import ndimage

from ncm_cli.geodesic import disk, fmm_distance, marching
from ncm_cli.types import GridGeometry, OccupancyMap, RobotSpec

try:
    import numba
except ImportError:  # pragma: no cover - exercised where numba is absent
    numba = None

OK = "ok"
REACHED = "reached"
UNREACHABLE = "unreachable"
BLOCKED = "blocked"  # unreachable only because other robots plug the way (large teams only)

_HALF_DIAGONAL = 0.5 * 2**0.5  # cells

# 8-neighbourhood: (drow, dcol, step length in cells)
_NEIGHBOURS = [(-1, 0, 1.0), (1, 0, 1.0), (0, -1, 1.0), (0, 1, 1.0),
               (-1, -1, 2**0.5), (-1, 1, 2**0.5), (1, -1, 2**0.5), (1, 1, 2**0.5)]  # fmt: skip
_INV_LEN = np.array([1.0 / n[2] for n in _NEIGHBOURS])
_DR = np.array([n[0] for n in _NEIGHBOURS], dtype=np.int64)
_DC = np.array([n[1] for n in _NEIGHBOURS], dtype=np.int64)
# diagonal index -> indices of its two side (orthogonal) neighbours
_DIAGONAL_SIDES = {
    i: (_NEIGHBOURS.index((dr, 0, 1.0)), _NEIGHBOURS.index((0, dc, 1.0)))
    for i, (dr, dc, _) in enumerate(_NEIGHBOURS)
    if dr and dc
}


def fmm_travel_time(traversable: np.ndarray, sources: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """Travel time (cells / speed) from ``sources`` through ``traversable``; ``inf`` where unreachable."""
    free = traversable | sources
    if marching.available() and bool((speed[free] > 0).all()):
        # First order: ~40 % faster than the second-order stencil, and a grid path needs no more.
        t = marching.march(free, sources, speed=speed, order=1)
        return np.where(sources, 0.0, np.inf) if t is None else t
    phi = np.ones(traversable.shape, dtype=np.float64)
    phi[sources] = 0.0
    try:
        # First order: ~40 % faster than the second-order stencil, and a grid path needs no more.
        t = skfmm.travel_time(np.ma.MaskedArray(phi, mask=~free), speed, order=1)
    except ValueError:  # the sources touch no traversable cell
        return np.where(sources, 0.0, np.inf)
    out = np.asarray(np.ma.filled(t, np.inf), dtype=np.float64)
    out[~free] = np.inf
    out[sources] = 0.0
    return out


@dataclass
class _Field:
    goal: tuple[int, int]
    window: tuple[int, int, int, int]  # r0, r1, c0, c1 of the field (map cells)
    outer: tuple[int, int, int, int]  # window grown by the obstacle reach (for D_o)
    occupied: np.ndarray  # the outer window's occupancy the field was built from
    value: np.ndarray  # (h, w) field, inf = unreachable / blocked
    nxt: np.ndarray  # (h*w,) flat index of the descent successor, -1 at minima / sources, -2 not yet known
    clearance: np.ndarray  # (h, w) D_o in cells (distance to the nearest occupied cell)
    margin: int
    inflate: float  # cells: traversable where the clearance exceeds this
    robots: dict = dc_field(default_factory=dict)  # other robots' cells the field avoids
    taken: bool = False  # the goal is occupied by another robot: the sources ring it
    reachable: bool = True
    calls_since: int = 0
    sealed: bool = False  # unreachable for the robot in this window and in every larger one
    blocked: bool | None = None  # unreachable, but reachable with no robots in the way (None: not asked)


class LocalPlanner:
    def __init__(self, geometry: GridGeometry, robot: RobotSpec, cfg_planner, team_size: int | None = None):
        cfg = cfg_planner
        # Large teams only (small ones keep the plain "unreachable"): tell a goal that teammates
        # plug the way to from one the map cuts off, so the caller can wait instead of giving up.
        min_team = int(cfg.get("local_blocked_wait_min_robots", 0))
        self.detect_blocked = min_team > 0 and team_size is not None and int(team_size) >= min_team
        self.geometry = geometry
        res = geometry.resolution
        self.inflate = float(robot.radius + float(cfg.local_inflate_extra_m)) / res  # cells
        self.inflate_tight = min(self.inflate, float(robot.radius + float(cfg.local_inflate_tight_extra_m)) / res)
        self.lookahead = max(1, int(round(float(cfg.local_lookahead_m) / res)))
        self.goal_radius = float(cfg.local_goal_radius_m) / res
        self.margin = max(2, int(round(float(cfg.local_window_margin_m) / res)))
        self.retry = max(1, int(cfg.local_unreachable_retry_steps))
        self.escape_weight = float(cfg.local_escape_weight)
        # New obstacles this close to the remaining path (cells) make its field stale.
        self.replan_near = self.inflate + float(cfg.local_replan_near_m) / res + 1.0
        self.resistance = bool(cfg.obstacle_resistance)
        self.eps = float(cfg.resistance_eps)
        self.tau = float(cfg.resistance_tau)
        self.lam = float(cfg.resistance_lambda_o)
        # How far an obstacle's influence on the field reaches, cells.
        self.reach = int(np.ceil(self.inflate + (self.tau if self.resistance else 0.0))) + 1
        # Every use of the clearance compares it with at most max(tau, inflate + half a cell
        # diagonal), less than ``reach``: distances out to ``reach`` are all a field needs.
        dr, dc = np.mgrid[-self.reach : self.reach + 1, -self.reach : self.reach + 1]
        keep = dr**2 + dc**2 <= self.reach**2
        self._disk_dr, self._disk_dc = dr[keep].astype(np.int64), dc[keep].astype(np.int64)
        # As scipy's distance_transform_edt computes them (float squares, summed, sqrt): the same bits.
        self._disk_d = np.sqrt(self._disk_dr.astype(np.float64) ** 2 + self._disk_dc.astype(np.float64) ** 2)
        self._goal_disk = disk(int(np.ceil(self.inflate)))
        self.avoid = bool(cfg.local_avoid_robots)
        self.avoid_range = float(cfg.local_avoid_range_m) / res
        self.avoid_update = max(1, int(round(float(cfg.local_avoid_update_m) / res)))
        # Another robot blocks a disk of its radius + a margin (it moves while we plan around it).
        body_r = (robot.radius + float(cfg.local_avoid_margin_m)) / res
        body = int(np.floor(body_r))
        yy, xx = np.mgrid[-body : body + 1, -body : body + 1]
        self._body = np.hypot(yy, xx) <= body_r
        self._body_reach = body_r + self.inflate  # cells: a goal this close to a robot is taken
        self.reset()

    def reset(self) -> None:
        self._fields: dict[int, _Field] = {}
        # Each robot's last planned-from cell, row = robot index, so that the neighbour test is one
        # vector operation instead of a Python loop over the team (100 robots: 8 % of a step).
        self._last_cells = np.zeros((0, 2), dtype=np.int64)
        self._reported = np.zeros(0, dtype=bool)
        self.fields_computed = 0  # FMM runs (a re-plan may take several: window growth, fallbacks)
        self.fields_skipped = 0  # fields proven unreachable for the robot without a march
        self.calls = 0
        self.replans: dict[str, int] = {}  # why fields were rebuilt, for profiling

    # ---------------------------------------------------------------- public
    def next_waypoint(self, occ: OccupancyMap, robot_index: int, robot_cell, goal_cell, others=None):
        """(waypoint cell (2,) int64, status); the waypoint is the robot's cell unless status is "ok".

        ``others``: (M, 2) cells of the other robots, to be avoided; by default the cells that
        the other robots were last planned from (robots without a goal stand still).
        """
        self.calls += 1
        key = int(robot_index)
        robot = np.asarray(robot_cell, dtype=np.int64).reshape(2)
        goal = np.asarray(goal_cell, dtype=np.int64).reshape(2)
        self._remember_cell(key, robot)
        if np.hypot(*(robot - goal)) <= self.goal_radius:
            return goal.copy(), REACHED
        h, w = self.geometry.shape
        if not (0 <= goal[0] < h and 0 <= goal[1] < w and 0 <= robot[0] < h and 0 <= robot[1] < w):
            return robot.copy(), UNREACHABLE

        near = self._nearby_robots(key, robot, others)
        field = self._fields.get(key)
        reason = None
        if field is None or field.goal != (int(goal[0]), int(goal[1])):
            reason = "goal"
        elif not self._in_window(field, robot):
            reason = "left_window"
        elif not field.reachable:
            field.calls_since += 1
            if field.calls_since >= self.retry and (self._map_changed(occ, field) or self._robots_moved(field, near)):
                reason = "retry"
        elif self._robots_moved(field, near):
            reason = "robots"
        elif self._path_invalidated(occ, field, robot):
            reason = "obstacle"
        if reason is not None:
            margin = field.margin if reason in ("robots", "obstacle") else self.margin
            # A goal that needed the tight margin keeps it: switching back and forth between a
            # tight short cut and a roomy detour would make the robot dither on the spot.
            tight = reason != "goal" and field.inflate < self.inflate
            field = self._plan(occ, robot, goal, margin, near, tight)
            self.replans[reason] = self.replans.get(reason, 0) + 1
        self._fields[key] = field
        if not field.reachable:
            return robot.copy(), BLOCKED if self._blocked(occ, field, robot, goal) else UNREACHABLE
        if field.taken:
            start = self._start_cell(field, robot)
            if start is not None and field.value.flat[start] == 0.0:
                return robot.copy(), REACHED  # as close as the robot on the goal allows
        waypoint = self._waypoint(field, robot)
        if waypoint is None:  # the robot lost its way out (e.g. walled in since): plan afresh once
            self.replans["lost"] = self.replans.get("lost", 0) + 1
            field = self._plan(occ, robot, goal, field.margin, near)
            self._fields[key] = field
            waypoint = self._waypoint(field, robot) if field.reachable else None
            if waypoint is None:
                return robot.copy(), UNREACHABLE
        return waypoint, OK

    def path(self, robot_index: int, robot_cell, max_cells: int | None = None) -> np.ndarray:
        """(K, 2) map cells of the cached descent path from ``robot_cell`` to the goal (for views / tests)."""
        field = self._fields.get(int(robot_index))
        if field is None or not field.reachable:
            return np.zeros((0, 2), dtype=np.int64)
        start = self._start_cell(field, np.asarray(robot_cell, dtype=np.int64))
        if start is None:
            return np.zeros((0, 2), dtype=np.int64)
        flat = self._chase(field, start, max_cells or field.value.size)
        return self._to_map(field, flat)

    def _blocked(self, occ: OccupancyMap, field: _Field, robot, goal) -> bool:
        """Whether an unreachable field is only unreachable because of the robots it avoids
        (asked once per field, and only with ``detect_blocked``)."""
        if not self.detect_blocked or not field.robots:
            return False
        if field.blocked is None:
            field.blocked = bool(self._plan(occ, robot, goal, self.margin, {}).reachable)
        return field.blocked

    # -------------------------------------------------------------- planning
    def _windows(self, robot, goal, margin):
        h, w = self.geometry.shape
        lo = np.minimum(robot, goal) - margin
        hi = np.maximum(robot, goal) + margin + 1
        window = (max(0, lo[0]), min(h, hi[0]), max(0, lo[1]), min(w, hi[1]))
        r = self.reach
        outer = (max(0, window[0] - r), min(h, window[1] + r), max(0, window[2] - r), min(w, window[3] + r))
        return tuple(int(v) for v in window), tuple(int(v) for v in outer)

    def _remember_cell(self, key: int, robot: np.ndarray) -> None:
        if key >= len(self._last_cells):
            rows = max(8, 2 * len(self._last_cells), key + 1)
            self._last_cells = np.concatenate([self._last_cells, np.zeros((rows - len(self._last_cells), 2), np.int64)])
            self._reported = np.concatenate([self._reported, np.zeros(rows - len(self._reported), bool)])
        self._last_cells[key] = robot
        self._reported[key] = True

    def _nearby_robots(self, key: int, robot, others) -> dict:
        """{robot id: cell} of the other robots within ``local_avoid_range_m``."""
        if not self.avoid:
            return {}
        if others is None:
            cells, candidate = self._last_cells, self._reported.copy()
            if key < len(candidate):
                candidate[key] = False
        else:
            cells = np.asarray(others, dtype=np.int64).reshape(-1, 2)
            candidate = np.ones(len(cells), dtype=bool)
        near = candidate & (np.hypot(cells[:, 0] - robot[0], cells[:, 1] - robot[1]) <= self.avoid_range)
        picked = np.flatnonzero(near)
        chosen = cells[picked].copy()  # the stored cells change as the other robots move on
        return {int(k): c for k, c in zip(picked, chosen)}

    def _robots_moved(self, field: _Field, near: dict) -> bool:
        """Another robot came near, left, or moved enough to matter since the field was built."""
        if near.keys() != field.robots.keys():
            return True
        return any(np.abs(near[k] - field.robots[k]).max() >= self.avoid_update for k in near)

    def _plan(self, occ: OccupancyMap, robot, goal, margin, near: dict, tight: bool = False) -> _Field:
        if tight:
            field = self._plan_with(occ, robot, goal, margin, near, self.inflate_tight)
            if field.reachable:
                return field
        field = self._plan_with(occ, robot, goal, margin, near, self.inflate)
        if not field.reachable and self.inflate_tight < self.inflate:
            # A door the global planner let through (its coarse grid keeps narrow gaps open) may
            # be too tight for the full safety margin: squeeze through with the tight one.
            tight = self._plan_with(occ, robot, goal, margin, near, self.inflate_tight)
            if tight.reachable:
                return tight
        return field

    def _plan_with(self, occ: OccupancyMap, robot, goal, margin, near: dict, inflate: float) -> _Field:
        h, w = self.geometry.shape
        while True:
            field = self._compute(occ, robot, goal, margin, near, inflate)
            ok = field.reachable and self._start_cell(field, robot) is not None
            whole = field.window == (0, h, 0, w)
            if ok and not self._hugs_window_edge(field, robot):
                return field
            if whole:
                if not ok:
                    field.reachable = False
                return field
            margin *= 2
            if field.sealed:
                # Every larger window holds the same cut-off region: the loop would end on the
                # whole map, unreachable, with the margin that first covers it.
                while self._windows(robot, goal, margin)[0] != (0, h, 0, w):
                    margin *= 2
                return self._unreachable_field(occ, goal, (0, h, 0, w), (0, h, 0, w), margin, near, inflate,
                                               field.taken, occ.occupied.copy())

    def _compute(self, occ: OccupancyMap, robot, goal, margin, near: dict, inflate: float) -> _Field:
        window, outer = self._windows(robot, goal, margin)
        o0, o1, p0, p1 = outer
        occupied = occ.occupied[o0:o1, p0:p1].copy()
        blocking = occupied.copy()
        k = self._body.shape[0] // 2
        for cell in near.values():  # other robots' bodies block like obstacles (then inflated)
            r, c = int(cell[0]) - o0, int(cell[1]) - p0
            a0, a1, b0, b1 = max(0, r - k), min(o1 - o0, r + k + 1), max(0, c - k), min(p1 - p0, c + k + 1)
            if a0 < a1 and b0 < b1:
                blocking[a0:a1, b0:b1] |= self._body[a0 - r + k : a1 - r + k, b0 - c + k : b1 - c + k]
        r0, r1, c0, c1 = window
        clearance = self._clearance(blocking, (r0 - o0, r1 - o0, c0 - p0, c1 - p0))
        traversable = clearance > inflate
        gr, gc = int(goal[0]) - r0, int(goal[1]) - c0
        sources = np.zeros(traversable.shape, dtype=bool)
        taken = bool(near) and bool((np.hypot(*(np.stack(list(near.values())) - goal).T) <= self._body_reach).any())
        if taken:
            # Another robot stands on the goal: get as close as it lets us (a ring around it).
            rr, cc = np.ogrid[0 : r1 - r0, 0 : c1 - c0]
            sources = traversable & ((rr - gr) ** 2 + (cc - gc) ** 2 <= (self._body_reach + 1.5) ** 2)
        else:
            # Keep the goal's surroundings (minus obstacles) open so a goal near a wall is approachable.
            k = self._goal_disk.shape[0] // 2
            a0, a1 = max(0, gr - k), min(r1 - r0, gr + k + 1)
            b0, b1 = max(0, gc - k), min(c1 - c0, gc + k + 1)
            patch = self._goal_disk[a0 - gr + k : a1 - gr + k, b0 - gc + k : b1 - gc + k]
            traversable[a0:a1, b0:b1] |= patch & (clearance[a0:a1, b0:b1] > 0)
            sources[gr, gc] = True
        connects, sealed = self._start_may_connect(traversable | sources, sources, robot, window, inflate)
        if not connects:
            # The robot's start region is cut off from the goal inside this window (in a crowd,
            # by the other robots' bodies): the FMM field could only come out unreachable for
            # this robot, and such a field's values are never read. Skip the march.
            field = self._unreachable_field(occ, goal, window, outer, margin, near, inflate, taken, occupied)
            field.sealed = sealed
            return field
        self.fields_computed += 1
        if self.resistance:
            speed = self.eps + np.minimum(self.tau, clearance) * self.lam
            value = fmm_travel_time(traversable, sources, speed)
        else:
            value = fmm_distance(traversable, sources)
        field = _Field(
            goal=(int(goal[0]), int(goal[1])), window=window, outer=outer, occupied=occupied,
            value=value, nxt=self._successors(value), clearance=clearance, margin=int(margin),
            robots={kk: vv.copy() for kk, vv in near.items()}, inflate=inflate, taken=taken,
        )
        field.reachable = bool(sources.any() and np.isfinite(value).sum() > sources.sum())
        return field

    def _unreachable_field(self, occ, goal, window, outer, margin, near, inflate, taken, occupied) -> _Field:
        """A field known to be unreachable for its robot, built without a march: such a field is
        only asked whether it is reachable, its window, its occupancy, robots and margin."""
        self.fields_skipped += 1
        shape = (window[1] - window[0], window[3] - window[2])
        inf = np.broadcast_to(np.float64(np.inf), shape)
        field = _Field(
            goal=(int(goal[0]), int(goal[1])), window=window, outer=outer, occupied=occupied,
            value=inf, nxt=np.broadcast_to(np.int64(-1), (shape[0] * shape[1],)), clearance=inf,
            margin=int(margin), robots={kk: vv.copy() for kk, vv in near.items()}, inflate=inflate, taken=taken,
        )
        field.reachable = False
        return field

    def _start_may_connect(self, free: np.ndarray, sources: np.ndarray, robot, window, inflate: float):
        """(connects, sealed). connects: some cell that ``_start_cell`` could pick (within
        ceil(inflate) + 2 cells of the robot) is 8-connected to a source through ``free``. The
        FMM only reaches cells connected to a source (4-connected, a subset), so False proves the
        field gives this robot no start cell. sealed (with connects False): those cells' regions
        do not touch a window edge inside the map, so a larger window (whose traversable cells
        agree on this one: clearance is exact out to ``reach``) cannot connect them either."""
        h, w = free.shape
        k = int(np.ceil(inflate)) + 2
        lr, lc = int(robot[0]) - window[0], int(robot[1]) - window[2]
        a0, a1, b0, b1 = max(0, lr - k), min(h, lr + k + 1), max(0, lc - k), min(w, lc + k + 1)
        if not sources.any():
            return False, False
        labels, n_labels = ndimage.label(free, structure=np.ones((3, 3), dtype=bool))
        # Membership by lookup table (label -> bool): np.isin's sort costs more than the test.
        goal_side = np.zeros(n_labels + 1, dtype=bool)
        goal_side[labels[sources]] = True
        goal_side[0] = False
        patch = labels[a0:a1, b0:b1]
        if goal_side[patch].any():
            return True, False
        map_h, map_w = self.geometry.shape
        inner = [(window[0] > 0, labels[0, :]), (window[1] < map_h, labels[-1, :]),
                 (window[2] > 0, labels[:, 0]), (window[3] < map_w, labels[:, -1])]
        clipped = ((a0 == 0 and window[0] > 0) or (a1 == h and window[1] < map_h)
                   or (b0 == 0 and window[2] > 0) or (b1 == w and window[3] < map_w))
        mine = np.zeros(n_labels + 1, dtype=bool)
        mine[patch] = True
        mine[0] = False
        touches = any(mine[edge].any() for inside, edge in inner if inside)
        return False, not (clipped or touches)

    def _clearance(self, blocking: np.ndarray, inner: tuple[int, int, int, int]) -> np.ndarray:
        """D_o (cells) of the window ``inner`` (rows a0:a1, cols b0:b1 of ``blocking``, the outer
        window): the distance to the nearest blocking cell of the outer window, exact out to
        ``reach`` and inf beyond. Compiled, it stamps the distance disk around the blocking cells
        that have a free 4-neighbour (no other blocking cell can be the nearest one to a free
        cell) instead of a full distance transform of the outer window, which cost more than
        the march on a crowded team's small windows."""
        a0, a1, b0, b1 = inner
        if _clearance_jit is not None:
            return _clearance_jit(blocking, a0, a1, b0, b1, self.reach, self._disk_dr, self._disk_dc, self._disk_d)
        if not blocking.any():
            return np.full((a1 - a0, b1 - b0), np.inf)
        d = ndimage.distance_transform_edt(~blocking)[a0:a1, b0:b1]
        return np.where(d <= self.reach, d, np.inf)

    @staticmethod
    def _successors(value: np.ndarray) -> np.ndarray:
        """Flat index of each cell's steepest-descent neighbour (-1 where none is lower); compiled,
        only a marker (-2: not yet known) that ``_chase`` replaces along the paths it follows."""
        if _chase_jit is not None:
            return np.full(value.size, -2, dtype=np.int64)
        return _successors_numpy(value)

    # --------------------------------------------------------------- queries
    def _in_window(self, field: _Field, robot) -> bool:
        r0, r1, c0, c1 = field.window
        return r0 <= robot[0] < r1 and c0 <= robot[1] < c1

    def _local(self, field: _Field, cell) -> tuple[int, int]:
        return int(cell[0]) - field.window[0], int(cell[1]) - field.window[2]

    def _to_map(self, field: _Field, flat: np.ndarray) -> np.ndarray:
        w = field.value.shape[1]
        out = np.empty((len(flat), 2), dtype=np.int64)
        out[:, 0] = flat // w + field.window[0]
        out[:, 1] = flat % w + field.window[2]
        return out

    def _start_cell(self, field: _Field, robot) -> int | None:
        """Flat index where the robot joins the field: its own cell, or -- inside an obstacle's
        inflated margin -- the best finite cell nearby it can reach in a straight line."""
        if not self._in_window(field, robot):
            return None
        lr, lc = self._local(field, robot)
        h, w = field.value.shape
        if np.isfinite(field.value[lr, lc]):
            return lr * w + lc
        k = int(np.ceil(field.inflate)) + 2
        r0, r1 = max(0, lr - k), min(h, lr + k + 1)
        c0, c1 = max(0, lc - k), min(w, lc + k + 1)
        rr, cc = np.mgrid[r0:r1, c0:c1]
        dist = np.hypot(rr - lr, cc - lc)
        val = field.value[r0:r1, c0:c1]
        cand = np.isfinite(val) & (dist <= k)
        if not cand.any():
            return None
        # Get out of the margin first (a short sideways step back into the lane), then descend.
        order = np.argsort((val + self.escape_weight * dist)[cand], kind="stable")
        for j in order[:16]:
            tr, tc = int(rr[cand][j]), int(cc[cand][j])
            if self._visible(field, (lr, lc), (tr, tc), escape=True):
                return tr * w + tc
        return None

    def _chase(self, field: _Field, start: int, max_cells: int) -> np.ndarray:
        nxt = field.nxt
        if _chase_jit is not None and nxt.flags.writeable:
            # A path reads a few hundred cells' successors of a field's tens of thousands.
            return _chase_jit(field.value, nxt, int(start), int(max_cells), _DR, _DC, _INV_LEN)
        out = [start]
        cur = start
        for _ in range(max_cells - 1):
            cur = int(nxt[cur])
            if cur < 0:
                break
            out.append(cur)
        return np.asarray(out, dtype=np.int64)

    def _visible(self, field: _Field, a, b, escape: bool = False) -> bool:
        """Straight segment a -> b (local cells) keeps clear of the inflated obstacles; a robot
        already inside a margin may move as long as it gets no closer to the obstacle."""
        n = int(np.ceil(2 * max(abs(b[0] - a[0]), abs(b[1] - a[1])))) + 1
        t = np.linspace(0.0, 1.0, n + 1)[1:]
        rr = np.rint(a[0] + t * (b[0] - a[0])).astype(np.int64)
        cc = np.rint(a[1] + t * (b[1] - a[1])).astype(np.int64)
        d = field.clearance[rr, cc]
        if not escape:
            # A sample stands for its whole cell: keep half a cell diagonal more than the margin.
            return bool(np.all(d > field.inflate + _HALF_DIAGONAL))
        limit = min(field.inflate, float(field.clearance[a[0], a[1]]))
        return bool(np.all((d > field.inflate) | ((d >= limit) & (d > 0))))

    def _waypoint(self, field: _Field, robot) -> np.ndarray | None:
        start = self._start_cell(field, robot)
        if start is None:
            return None
        w = field.value.shape[1]
        lr, lc = self._local(field, robot)
        if start != lr * w + lc:  # escaping an obstacle margin: head straight for the entry cell
            return self._to_map(field, np.array([start]))[0]
        chain = self._chase(field, start, self.lookahead + 1)
        if len(chain) == 1:  # at the bottom of the field: the goal cell itself
            return self._to_map(field, chain)[0]
        for flat in chain[:0:-1]:
            if self._visible(field, (lr, lc), (int(flat // w), int(flat % w))):
                return self._to_map(field, np.array([flat]))[0]
        return self._to_map(field, chain[1:2])[0]

    def _map_changed(self, occ: OccupancyMap, field: _Field) -> bool:
        o0, o1, p0, p1 = field.outer
        return not np.array_equal(occ.occupied[o0:o1, p0:p1], field.occupied)

    def _path_invalidated(self, occ: OccupancyMap, field: _Field, robot) -> bool:
        o0, o1, p0, p1 = field.outer
        new = occ.occupied[o0:o1, p0:p1] & ~field.occupied
        if not new.any():
            return False
        start = self._start_cell(field, robot)
        if start is None:
            return True
        path = self._to_map(field, self._chase(field, start, field.value.size))
        new_cells = np.argwhere(new) + np.array([o0, p0])
        # Only cells near the path matter; compare with a bounding-box pre-filter first.
        lo, hi = path.min(axis=0) - self.reach, path.max(axis=0) + self.reach
        near_box = np.all((new_cells >= lo) & (new_cells <= hi), axis=1)
        if not near_box.any():
            return False
        cand = new_cells[near_box]
        d2 = ((cand[:, None, :] - path[None, ::2, :]) ** 2).sum(axis=2).min(axis=1)
        return bool((d2 <= self.replan_near**2).any())

    def _hugs_window_edge(self, field: _Field, robot) -> bool:
        """Whether the path runs along a window edge that is not the map's (the window cuts it)."""
        h, w = self.geometry.shape
        r0, r1, c0, c1 = field.window
        start = self._start_cell(field, robot)
        path = self._to_map(field, self._chase(field, start, field.value.size))
        on = np.zeros(len(path), dtype=bool)
        if r0 > 0:
            on |= path[:, 0] == r0
        if r1 < h:
            on |= path[:, 0] == r1 - 1
        if c0 > 0:
            on |= path[:, 1] == c0
        if c1 < w:
            on |= path[:, 1] == c1 - 1
        return bool(on.any())


def _successors_numpy(value: np.ndarray) -> np.ndarray:
    """Flat index of each cell's steepest-descent neighbour (-1 where none is lower)."""
    h, w = value.shape
    pad = np.pad(value, 1, constant_values=np.inf)
    nbs = np.stack([pad[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w] for dr, dc, _ in _NEIGHBOURS])
    finite = np.isfinite(nbs)
    with np.errstate(invalid="ignore"):
        slope = (nbs - value[None]) * _INV_LEN[:, None, None]
    slope[~finite] = np.inf
    # A diagonal step needs both side cells passable (no cutting between two blocked cells).
    for d, (a, b) in _DIAGONAL_SIDES.items():
        slope[d][~(finite[a] & finite[b])] = np.inf
    choice = np.argmin(slope, axis=0)
    best = np.take_along_axis(slope, choice[None], axis=0)[0]
    flat = np.arange(h * w, dtype=np.int64).reshape(h, w)
    nxt = flat + _DR[choice] * w + _DC[choice]
    nxt[~(best < 0)] = -1  # also where the cell itself is inf (nan slopes)
    return nxt.ravel()


def _successor_rule(value, r, c, dr, dc, inv_len):
    """The rule of ``_successors_numpy`` for one cell (compiled with numba). Ties go to the
    first neighbour in ``_NEIGHBOURS`` order."""
    h, w = value.shape
    v = value[r, c]
    slope = np.empty(8)
    finite = np.empty(8, dtype=np.bool_)
    for d in range(8):
        rr, cc = r + dr[d], c + dc[d]
        if 0 <= rr < h and 0 <= cc < w and np.isfinite(value[rr, cc]):
            finite[d] = True
            slope[d] = (value[rr, cc] - v) * inv_len[d]
        else:
            finite[d] = False
            slope[d] = np.inf
    # diagonals (indices 4..7) need both orthogonal side cells passable
    if not (finite[0] and finite[2]):
        slope[4] = np.inf
    if not (finite[0] and finite[3]):
        slope[5] = np.inf
    if not (finite[1] and finite[2]):
        slope[6] = np.inf
    if not (finite[1] and finite[3]):
        slope[7] = np.inf
    best, choice = slope[0], 0
    for d in range(1, 8):
        if slope[d] < best:
            best, choice = slope[d], d
    return (r + dr[choice]) * w + (c + dc[choice]) if best < 0 else -1


def _successors_loop(value, dr, dc, inv_len):
    """``_successors_numpy`` as a plain loop over ``_successor_rule`` (the tests' check of the
    compiled rule against the vectorised one)."""
    h, w = value.shape
    out = np.empty(h * w, dtype=np.int64)
    for r in range(h):
        for c in range(w):
            out[r * w + c] = _successor_at(value, r, c, dr, dc, inv_len)
    return out


def _chase_loop(value, nxt, start, max_cells, dr, dc, inv_len):
    """The descent path from ``start`` (flat indices, at most ``max_cells``), filling in the
    successors it needs where ``nxt`` holds the marker -2."""
    w = value.shape[1]
    out = np.empty(max(1, max_cells), dtype=np.int64)
    out[0] = start
    n, cur = 1, start
    while n < max_cells:
        step = nxt[cur]
        if step == -2:
            step = _successor_at(value, cur // w, cur % w, dr, dc, inv_len)
            nxt[cur] = step
        if step < 0:
            break
        out[n] = step
        n += 1
        cur = step
    return out[:n].copy()


def _clearance_loop(blocking, a0, a1, b0, b1, reach, disk_dr, disk_dc, disk_d):
    """``LocalPlanner._clearance``: the distance disk (radius ``reach``) stamped (minimum) around
    every blocking cell with a free 4-neighbour in the array; blocking cells themselves are at 0."""
    big_h, big_w = blocking.shape
    h, w = a1 - a0, b1 - b0
    out = np.full((h, w), np.inf)
    for i in range(max(0, a0 - reach), min(big_h, a1 + reach)):
        for j in range(max(0, b0 - reach), min(big_w, b1 + reach)):
            if not blocking[i, j]:
                continue
            edge = ((i > 0 and not blocking[i - 1, j]) or (i < big_h - 1 and not blocking[i + 1, j])
                    or (j > 0 and not blocking[i, j - 1]) or (j < big_w - 1 and not blocking[i, j + 1]))
            if not edge:
                if a0 <= i < a1 and b0 <= j < b1:
                    out[i - a0, j - b0] = 0.0
                continue
            for k in range(len(disk_dr)):
                r, c = i + disk_dr[k] - a0, j + disk_dc[k] - b0
                if 0 <= r < h and 0 <= c < w and disk_d[k] < out[r, c]:
                    out[r, c] = disk_d[k]
    return out


if numba is not None:
    _jit = numba.njit(cache=True, nogil=True, error_model="numpy")
    _successor_at = _jit(_successor_rule)
    _successors_jit = _jit(_successors_loop)
    _chase_jit = _jit(_chase_loop)
    _clearance_jit = _jit(_clearance_loop)
else:  # pragma: no cover - exercised where numba is absent
    _successor_at = _successors_jit = _chase_jit = _clearance_jit = None
