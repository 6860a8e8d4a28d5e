"""Local planner + controller, driven kinematically on known maps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf
from scipy import ndimage

from ncm_cli.controller import Controller
from ncm_cli.local_planner import OK, REACHED, UNREACHABLE, LocalPlanner
from ncm_cli.types import Action, GridGeometry, OccupancyMap, RobotSpec
from ncm_cli.experiments.bench_stages import rooms_map

REPO = Path(__file__).resolve().parents[1]
PLANNER = OmegaConf.load(REPO / "conf" / "planner" / "_common.yaml")
CONTROLLER = OmegaConf.load(REPO / "conf" / "controller" / "default.yaml")
ROBOT = RobotSpec()
RES = 0.1


def with_(cfg, **kw):
    return OmegaConf.merge(cfg, kw)


def walled(shape):
    walls = np.zeros(shape, bool)
    walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = True
    return walls


def l_room():
    """10 x 10 m room; an L wall (up the middle from the bottom, then left) separates start and goal."""
    walls = walled((100, 100))
    walls[0:71, 50] = True
    walls[70, 30:51] = True
    return GridGeometry((100, 100), RES, (0.0, 0.0)), walls


def clearance_m(walls: np.ndarray, xy: np.ndarray, res: float = RES) -> np.ndarray:
    """Distance from points to the nearest wall *square* (exact geometry, not cell centres)."""
    cells = np.argwhere(walls)
    lo = cells[:, ::-1] * res  # (x0, y0) of each square
    d = np.maximum(np.maximum(lo[None] - xy[:, None], 0), xy[:, None] - (lo[None] + res))
    return np.hypot(d[..., 0], d[..., 1]).min(axis=1)


class KinematicSim:
    """Discrete TurtleBot moves with seeded noise; a forward move into a wall is cancelled (bump)."""

    def __init__(self, walls, pose, seed=0, res=RES):
        self.walls = walls
        self.res = res
        self.pose = np.array(pose, dtype=np.float64)
        self.rng = np.random.default_rng(seed)
        self.m = ROBOT.motion
        self.bumps = 0

    def step(self, action) -> bool:
        x, y, th = self.pose
        if action == Action.FORWARD:
            d = self.m.forward_m + self.rng.normal(0, self.m.forward_noise_m)
            th2 = th + np.deg2rad(self.rng.normal(0, self.m.turn_noise_deg))
            nxt = np.array([x + d * np.cos(th2), y + d * np.sin(th2)])
            if clearance_m(self.walls, nxt[None], self.res)[0] < ROBOT.radius:
                self.bumps += 1
                return True
            self.pose = np.array([nxt[0], nxt[1], th2])
        elif action in (Action.LEFT, Action.RIGHT):
            sign = 1.0 if action == Action.LEFT else -1.0
            self.pose[2] = th + sign * np.deg2rad(self.m.turn_deg + self.rng.normal(0, self.m.turn_noise_deg))
        return False


def drive(geom, walls, start, goal_cell, cfg=PLANNER, known=None, max_steps=1500, seed=0, truth_res=RES):
    """Drive one robot with planner + controller; ``walls`` is the truth (at ``truth_res``), the
    planner sees ``known`` (default: the truth itself)."""
    occ = OccupancyMap(geom, np.ones(geom.shape, bool), walls.copy() if known is None else known)
    planner = LocalPlanner(geom, ROBOT, cfg)
    ctrl = Controller(CONTROLLER, ROBOT.motion)
    ctrl.reset(1)
    sim = KinematicSim(walls, start, seed, truth_res)
    bumped = False
    trail = [sim.pose[:2].copy()]
    for step in range(max_steps):
        cell = geom.world_to_cell(sim.pose[:2])
        wp, status = planner.next_waypoint(occ, 0, cell, goal_cell)
        if status != OK:
            return status, np.array(trail), sim, planner, step
        wxy = geom.cell_to_world(wp)[None]
        action = ctrl.act(sim.pose[None], wxy, np.array([bumped]))[0]
        bumped = sim.step(action)
        trail.append(sim.pose[:2].copy())
    return "timeout", np.array(trail), sim, planner, max_steps


@pytest.mark.parametrize("resistance", [True, False])
def test_drives_around_l_wall_to_goal_without_collisions(resistance):
    geom, walls = l_room()
    start = (2.55, 3.05, 0.0)
    goal = geom.world_to_cell(np.array([7.55, 3.05]))
    cfg = with_(PLANNER, obstacle_resistance=resistance)
    status, trail, sim, planner, steps = drive(geom, walls, start, goal, cfg)
    assert status == REACHED, (status, steps)
    assert np.hypot(*(trail[-1] - geom.cell_to_world(goal))) <= PLANNER.local_goal_radius_m + 0.1
    assert trail[:, 1].max() > 7.1  # it went around the end of the L, not through it
    assert sim.bumps == 0
    assert clearance_m(walls, trail).min() >= ROBOT.radius
    # Nearly the geodesic: around the L is ~ 4.5 + 4.5 + 1.5 m; allow for the 12.5 deg steering.
    length = np.hypot(*np.diff(trail, axis=0).T).sum()
    assert length < 13.5, length
    # The field is cached: a handful of FMM runs for hundreds of steps.
    assert planner.fields_computed <= 3 and steps > 100


def path_clearance(resistance: bool) -> np.ndarray:
    geom, walls = l_room()
    planner = LocalPlanner(geom, ROBOT, with_(PLANNER, obstacle_resistance=resistance))
    occ = OccupancyMap(geom, np.ones(geom.shape, bool), walls)
    start = geom.world_to_cell(np.array([2.55, 3.05]))
    goal = geom.world_to_cell(np.array([7.55, 3.05]))
    _, status = planner.next_waypoint(occ, 0, start, goal)
    assert status == OK
    path = planner.path(0, start)
    assert tuple(path[-1]) == tuple(goal)
    d_o = ndimage.distance_transform_edt(~walls)
    return d_o[path[:, 0], path[:, 1]]


def test_obstacle_resistance_keeps_the_path_away_from_walls():
    with_r, without = path_clearance(True), path_clearance(False)
    inflate = (ROBOT.radius + PLANNER.local_inflate_extra_m) / RES
    assert without.min() > inflate and with_r.min() > inflate
    # Without resistance the shortest path hugs the inflated corner; with it, it keeps ~tau away.
    tau = PLANNER.resistance_tau
    assert (with_r < tau).sum() * 4 <= (without < tau).sum()
    assert with_r.min() >= without.min() + 0.5
    assert np.percentile(with_r, 10) >= tau > np.percentile(without, 10)


def test_cache_recomputes_only_when_needed():
    geom, walls = l_room()
    known = walls.copy()
    occ = OccupancyMap(geom, np.ones(geom.shape, bool), known)
    planner = LocalPlanner(geom, ROBOT, PLANNER)
    start = geom.world_to_cell(np.array([2.55, 3.05]))
    goal = geom.world_to_cell(np.array([2.55, 9.0]))  # straight up, left of the L
    wp, status = planner.next_waypoint(occ, 0, start, goal)
    assert status == OK and planner.fields_computed == 1
    assert wp[0] > start[0] and abs(wp[1] - start[1]) <= 1
    for _ in range(5):
        planner.next_waypoint(occ, 0, start, goal)
    assert planner.fields_computed == 1
    known[10:20, 10:12] = True  # a new obstacle far from the path: ignored
    planner.next_waypoint(occ, 0, start, goal)
    assert planner.fields_computed == 1
    known[45, 20:31] = True  # a new obstacle across the path: replanned around it
    wp, status = planner.next_waypoint(occ, 0, start, goal)
    assert status == OK and planner.fields_computed == 2
    path = planner.path(0, start)
    assert not np.any((path[:, 0] == 45) & (path[:, 1] >= 18) & (path[:, 1] <= 33))
    planner.next_waypoint(occ, 1, start + np.array([0, 20]), goal)  # another robot, 2 m away: its own field
    assert planner.fields_computed == 3
    planner.next_waypoint(occ, 0, start, goal + np.array([0, 3]))  # a new goal
    assert planner.fields_computed == 4
    planner.reset()
    assert planner.fields_computed == 0


def test_reached_unreachable_and_window_growth():
    geom, walls = l_room()
    occ = OccupancyMap(geom, np.ones(geom.shape, bool), walls)
    planner = LocalPlanner(geom, ROBOT, PLANNER)
    goal = np.array([30, 25])
    wp, status = planner.next_waypoint(occ, 0, goal + np.array([1, 1]), goal)
    assert status == REACHED and tuple(wp) == tuple(goal)
    boxed = walls.copy()
    boxed[80:91, 80] = boxed[80:91, 90] = boxed[80, 80:91] = boxed[90, 80:91] = True
    occ_boxed = OccupancyMap(geom, np.ones(geom.shape, bool), boxed)
    wp, status = planner.next_waypoint(occ_boxed, 0, np.array([30, 25]), np.array([85, 85]))
    assert status == UNREACHABLE
    # Start and goal 3 m apart on either side of a long wall whose only gap is 8 m away: the
    # first window is too small, the planner grows it and the robot gets there.
    long = walled((100, 120))
    long[0:90, 60] = True
    g2 = GridGeometry((100, 120), RES, (0.0, 0.0))
    status, trail, sim, planner, steps = drive(g2, long, (4.55, 1.55, 0.0), np.array([15, 75]), max_steps=2500)
    assert status == REACHED and sim.bumps == 0
    assert trail[:, 1].max() > 9.0


def test_goal_next_to_a_wall_and_robot_inside_a_margin():
    geom, walls = l_room()
    occ = OccupancyMap(geom, np.ones(geom.shape, bool), walls)
    planner = LocalPlanner(geom, ROBOT, PLANNER)
    goal = np.array([30, 49])  # touching the L's vertical wall
    status, *_ = drive(geom, walls, (2.05, 3.05, 0.0), goal)
    assert status == REACHED
    # A robot pushed into the inflated margin (0.15 m from the wall) still gets a waypoint
    # that leads away from the wall, not through it.
    robot = geom.world_to_cell(np.array([4.85, 5.05]))
    wp, status = planner.next_waypoint(occ, 0, robot, np.array([50, 20]))
    assert status == OK and wp[1] < robot[1]


def test_local_planner_reuses_fields_while_driving_a_300x400_map():
    """The drive of `ncm bench stages` (its 1 ms per robot-step target lives there): 600 steps,
    goals ~5 m away, the walls revealed as the robot goes; a field serves several steps, every
    waypoint lies off the walls, and the robot never bumps."""
    rng = np.random.default_rng(1)
    h, w = 300, 400
    walls = rooms_map(h, w)  # rooms: walls every 6 m with 1 m doors (the setup of `ncm bench stages`)
    geom = GridGeometry((h, w), RES, (0.0, 0.0))
    free = np.argwhere(ndimage.distance_transform_edt(~walls) > 4)
    # The map is revealed around the robot as it goes (new walls appear on the paths).
    known = np.zeros((h, w), bool)
    occ = OccupancyMap(geom, np.ones((h, w), bool), known)
    planner = LocalPlanner(geom, ROBOT, PLANNER)
    ctrl = Controller(CONTROLLER, ROBOT.motion)
    ctrl.reset(1)
    start = free[rng.integers(len(free))]
    sim = KinematicSim(walls, (*geom.cell_to_world(start), 0.0), seed=1)
    yy, xx = np.mgrid[0:h, 0:w]

    def new_goal(cell):
        d = np.hypot(*(free - cell).T) * RES
        pick = np.flatnonzero((d > 4.0) & (d < 6.0))
        return free[rng.choice(pick)]

    cell = geom.world_to_cell(sim.pose[:2])
    goal = new_goal(cell)
    calls, since_goal, bumped, reached = 0, 0, False, 0
    for step in range(600):
        cell = geom.world_to_cell(sim.pose[:2])
        r0, c0 = max(0, cell[0] - 32), max(0, cell[1] - 32)
        win = (slice(r0, cell[0] + 33), slice(c0, cell[1] + 33))
        known[win] |= walls[win] & ((yy[win] - cell[0]) ** 2 + (xx[win] - cell[1]) ** 2 <= 32**2)
        if since_goal >= 25:  # the global planner re-plans every 25 steps
            goal, since_goal = new_goal(cell), 0
        wp, status = planner.next_waypoint(occ, 0, cell, goal)
        calls += 1
        since_goal += 1
        if status != OK:
            reached += status == REACHED
            goal, since_goal = new_goal(cell), 0
            continue
        assert geom.inside(wp[None])[0] and not walls[wp[0], wp[1]]
        action = ctrl.act(sim.pose[None], geom.cell_to_world(wp)[None], np.array([bumped]))[0]
        bumped = sim.step(action)
    assert 0 < planner.fields_computed < calls / 5
    assert sim.bumps == 0  # walls appearing on the way are driven around, not into


def test_other_robots_are_avoided_goal_taken_and_door_plugged():
    geom, walls = l_room()
    occ = OccupancyMap(geom, np.ones(geom.shape, bool), walls)
    planner = LocalPlanner(geom, ROBOT, PLANNER)
    start, goal = np.array([30, 25]), np.array([60, 25])  # straight up the left room
    blocker = np.array([40, 25])  # a robot standing 1 m ahead, right on the straight line
    planner.next_waypoint(occ, 1, blocker, blocker)  # it reports in (reached: it stands still)
    wp, status = planner.next_waypoint(occ, 0, start, goal)
    assert status == OK
    path = planner.path(0, start)
    gap = np.hypot(*(path - blocker).T).min() * RES
    assert gap >= 2 * ROBOT.radius + PLANNER.local_avoid_margin_m
    # When it moves away the field is rebuilt and the path straightens.
    before = planner.fields_computed
    planner.next_waypoint(occ, 1, np.array([80, 80]), np.array([80, 80]))
    planner.next_waypoint(occ, 0, start, goal)
    assert planner.fields_computed == before + 1
    assert np.abs(planner.path(0, start)[:, 1] - 25).max() <= 1
    # A robot standing on the goal: drive up to it, then the goal counts as reached.
    status, trail, sim, _, steps = drive_with_others(geom, walls, (2.55, 3.05, np.pi / 2), goal, [goal])
    assert status == REACHED and sim.bumps == 0
    end_gap = np.hypot(*(trail[-1] - geom.cell_to_world(goal)))
    assert 2 * ROBOT.radius < end_gap < 2 * ROBOT.radius + 0.45
    # A robot plugging the only way (a 0.9 m door): unreachable while it stays, fine without it.
    door = walled((60, 60))
    door[30, :] = True
    door[30, 26:35] = False
    g2 = GridGeometry((60, 60), RES, (0.0, 0.0))
    occ2 = OccupancyMap(g2, np.ones(g2.shape, bool), door)
    p2 = LocalPlanner(g2, ROBOT, PLANNER)
    a, b = np.array([20, 30]), np.array([45, 30])
    assert p2.next_waypoint(occ2, 0, a, b, others=np.array([[30, 30]]))[1] == UNREACHABLE
    for _ in range(PLANNER.local_unreachable_retry_steps - 1):  # unreachable goals are retried
        assert p2.next_waypoint(occ2, 0, a, b, others=np.zeros((0, 2)))[1] == UNREACHABLE  # throttled
    assert p2.next_waypoint(occ2, 0, a, b, others=np.zeros((0, 2)))[1] == OK
    off = LocalPlanner(g2, ROBOT, with_(PLANNER, local_avoid_robots=False))
    assert off.next_waypoint(occ2, 0, a, b, others=np.array([[30, 30]]))[1] == OK


def drive_with_others(geom, walls, start, goal_cell, other_cells, max_steps=600):
    """``drive`` with standing robots at ``other_cells`` (bodies in the kinematic truth)."""
    truth = walls.copy()
    cells = np.argwhere(np.ones(geom.shape, bool))
    centres = geom.cell_to_world(cells)
    for oc in other_cells:
        c = geom.cell_to_world(np.asarray(oc))
        inside = np.hypot(*(centres - c).T) <= ROBOT.radius
        truth[cells[inside, 0], cells[inside, 1]] = True
    occ = OccupancyMap(geom, np.ones(geom.shape, bool), walls.copy())  # the map holds no robots
    planner = LocalPlanner(geom, ROBOT, PLANNER)
    ctrl = Controller(CONTROLLER, ROBOT.motion)
    ctrl.reset(1)
    sim = KinematicSim(truth, start, 0)
    others = np.asarray(other_cells).reshape(-1, 2)
    bumped, trail = False, [sim.pose[:2].copy()]
    for step in range(max_steps):
        wp, status = planner.next_waypoint(occ, 0, geom.world_to_cell(sim.pose[:2]), goal_cell, others=others)
        if status != OK:
            return status, np.array(trail), sim, planner, step
        bumped = sim.step(ctrl.act(sim.pose[None], geom.cell_to_world(wp)[None], np.array([bumped]))[0])
        trail.append(sim.pose[:2].copy())
    return "timeout", np.array(trail), sim, planner, max_steps


def test_tight_door_falls_back_to_the_tight_margin():
    """A 0.5 m door whose jambs reach 5 cm into the map cells beside it: only 4 free map cells,
    too few for radius + 5 cm, yet the robot (0.36 m) fits; the planner squeezes through."""
    fine = walled((120, 120))  # the truth at 5 cm
    fine[60:62, :] = True
    fine[60:62, 55:65] = False  # x in [2.75, 3.25)
    geom = GridGeometry((60, 60), RES, (0.0, 0.0))
    known = fine.reshape(60, 2, 60, 2).any(axis=(1, 3))  # a map cell is occupied if any part is
    assert (~known[30]).sum() == 4
    occ = OccupancyMap(geom, np.ones(geom.shape, bool), known)
    strict = LocalPlanner(geom, ROBOT, with_(PLANNER, local_inflate_tight_extra_m=PLANNER.local_inflate_extra_m))
    assert strict.next_waypoint(occ, 0, np.array([15, 30]), np.array([45, 30]))[1] == UNREACHABLE
    status, trail, sim, planner, steps = drive(
        geom, fine, (3.0, 1.55, np.pi / 2), np.array([45, 30]), known=known, truth_res=RES / 2
    )
    assert status == REACHED and sim.bumps == 0
    assert clearance_m(fine, trail, RES / 2).min() >= ROBOT.radius


def test_compiled_and_numpy_descent_agree_on_random_fields():
    import ncm_cli.local_planner.field_planner as lp

    if lp._successors_jit is None:
        pytest.skip("numba not installed: only the numpy rule runs")
    rng = np.random.default_rng(0)
    for k in range(40):
        h, w = rng.integers(1, 50, 2)
        value = rng.random((h, w)) * 10
        value[rng.random((h, w)) < 0.2] = np.inf
        if k % 4 == 0:
            value = np.round(value)  # ties: both must pick the first neighbour in order
        full = lp._successors_numpy(value)
        assert np.array_equal(full, lp._successors_jit(value, lp._DR, lp._DC, lp._INV_LEN))
        # The compiled chase fills successors in on the way; its paths are the full table's.
        lazy = np.full(value.size, -2, dtype=np.int64)
        for start in rng.integers(0, value.size, 5):
            path = [int(start)]
            while full[path[-1]] >= 0:
                path.append(int(full[path[-1]]))
            assert lp._chase_jit(value, lazy, int(start), value.size, lp._DR, lp._DC, lp._INV_LEN).tolist() == path
        assert np.array_equal(lazy[lazy != -2], full[lazy != -2])


def test_compiled_clearance_is_the_distance_transform_out_to_reach():
    """The stamped clearance against scipy's distance transform of the outer window: the same
    float64 values wherever that distance is at most ``reach`` (every field reads less), inf
    beyond, on random outer windows with walls, robots' disks and free corners."""
    import ncm_cli.local_planner.field_planner as lp

    if lp._clearance_jit is None:
        pytest.skip("numba not installed: the distance transform runs")
    planner = LocalPlanner(GridGeometry((200, 200), 0.05, (0.0, 0.0)), ROBOT, PLANNER)
    reach = planner.reach
    rng = np.random.default_rng(1)
    for k in range(30):
        h, w = rng.integers(2 * reach + 1, 120, 2)
        blocking = rng.random((h, w)) < (0.0 if k == 0 else rng.choice([0.005, 0.03, 0.2]))
        if k % 3 == 1:
            blocking[rng.integers(h), :] = True  # a wall across
            blocking[:, rng.integers(w) : w] |= rng.random() < 0.3  # a blocked slab
        inner = (int(rng.integers(0, reach + 1)), int(h - rng.integers(0, reach + 1)),
                 int(rng.integers(0, reach + 1)), int(w - rng.integers(0, reach + 1)))
        a0, a1, b0, b1 = inner
        got = planner._clearance(blocking, inner)
        if blocking.any():
            edt = ndimage.distance_transform_edt(~blocking)[a0:a1, b0:b1]
        else:
            edt = np.full((a1 - a0, b1 - b0), np.inf)
        want = np.where(edt <= reach, edt, np.inf)
        assert got.shape == want.shape and np.array_equal(got, want)


def test_nearby_robots_are_the_teammates_within_range_by_their_last_cells():
    """The stacked neighbour test against the plain rule: every other robot whose last
    planned-from cell lies within local_avoid_range_m, with that cell, whoever reported last."""
    geom = GridGeometry((200, 200), RES, (0.0, 0.0))
    occ = OccupancyMap(geom, np.ones(geom.shape, bool), walled(geom.shape))
    planner = LocalPlanner(geom, ROBOT, PLANNER)
    rng = np.random.default_rng(5)
    last = {}
    for _ in range(300):  # robots report in random order, some many times, some never
        key = int(rng.integers(0, 40))
        cell = rng.integers(2, 198, size=2)
        planner.next_waypoint(occ, key, cell, cell)
        last[key] = cell.copy()
        probe = int(rng.integers(0, 40))
        at = rng.integers(2, 198, size=2)
        got = planner._nearby_robots(probe, at, None)
        want = {k: c for k, c in last.items() if k != probe and np.hypot(*(c - at)) <= planner.avoid_range}
        assert got.keys() == want.keys()
        assert all(np.array_equal(got[k], want[k]) for k in want)
    others = rng.integers(2, 198, size=(12, 2))
    got = planner._nearby_robots(0, others[3], others)
    want = {k: c for k, c in enumerate(others) if np.hypot(*(c - others[3])) <= planner.avoid_range}
    assert got.keys() == want.keys() and all(np.array_equal(got[k], want[k]) for k in want)
