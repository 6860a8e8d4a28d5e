"""Classical global planners on hand-built map snapshots (10 cm cells, origin 0)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from ncm_cli.config import compose
from ncm_cli.errors import NcmError
from ncm_cli.geodesic import GeodesicOracle, GeodesicSettings
from ncm_cli.planners import PLANNERS, PlanningContext, ReplanEvents, make_planner
from ncm_cli.planners.classical import greedy_assign, pool_nodes
from ncm_cli.planners.coscan import CoScanPlanner
from ncm_cli.planners.greedy import GreedyPlanner
from ncm_cli.planners.mtsp import MTSPPlanner
from ncm_cli.planners.voronoi import VoronoiPlanner
from ncm_cli.types import Assignment, FrontierSet, GridGeometry, OccupancyMap

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO.parent / "shared" / "scenes"
RES = 0.1
NAMES = ("greedy", "voronoi", "mtsp", "coscan")


@pytest.fixture(scope="module")
def cfgs():
    return {name: compose([f"planner={name}"]) for name in NAMES}


def planner_for(cfgs, name, **overrides):
    cfg = cfgs[name].planner.copy()
    for key, value in overrides.items():
        cfg[key] = value
    planner = make_planner(cfg)
    return planner


# --------------------------------------------------------------------------- map building


def snapshot(walls: np.ndarray, explored: np.ndarray) -> OccupancyMap:
    geometry = GridGeometry(walls.shape, RES, (0.0, 0.0))
    return OccupancyMap(geometry, explored.copy(), walls & explored)


def corridor_walls(h: int = 40, w: int = 200) -> np.ndarray:
    """A closed box with a 1-cell outer wall."""
    walls = np.zeros((h, w), dtype=bool)
    walls[[0, -1], :] = True
    walls[:, [0, -1]] = True
    return walls


def frontiers_from_nodes(nodes, sizes=None) -> FrontierSet:
    nodes = np.asarray(nodes, dtype=np.int64).reshape(-1, 2)
    sizes = np.ones(len(nodes), dtype=np.int64) if sizes is None else np.asarray(sizes, dtype=np.int64)
    return FrontierSet(nodes.copy(), nodes, sizes)


def extract_frontiers(occ: OccupancyMap, pool: int = 4, clearance: int = 2) -> FrontierSet:
    """Open cells next to unknown, away from obstacles, max-pooled into pool x pool nodes
    (the method notes' recipe, enough to make realistic node sets for the planners)."""
    unknown = ~occ.explored
    near_unknown = ndimage.binary_dilation(unknown, structure=ndimage.generate_binary_structure(2, 1))
    near_obstacle = ndimage.binary_dilation(occ.occupied, iterations=clearance)
    frontier = occ.open & near_unknown & ~near_obstacle
    cells = np.argwhere(frontier).astype(np.int64)
    if len(cells) == 0:
        return FrontierSet(cells, np.zeros((0, 2), np.int64), np.zeros(0, np.int64))
    keys = cells // pool
    _, first, counts = np.unique(keys, axis=0, return_index=True, return_counts=True)
    return FrontierSet(cells, cells[first], counts.astype(np.int64))


def context(occ, frontiers, robot_cells, cfg, seed=0, step=0) -> PlanningContext:
    robot_cells = np.asarray(robot_cells, dtype=np.int64).reshape(-1, 2)
    geometry = occ.geometry
    xy = geometry.cell_to_world(robot_cells)
    poses = np.concatenate([xy, np.zeros((len(robot_cells), 1))], axis=1)
    oracle = GeodesicOracle(occ, GeodesicSettings.from_cfg(cfg.geodesic))
    return PlanningContext(
        step=step,
        map=occ,
        frontiers=frontiers,
        robot_cells=robot_cells,
        robot_poses=poses,
        geodesic=oracle,
        previous=Assignment.none(len(robot_cells)),
        goal_reached=np.zeros(len(robot_cells), dtype=bool),
        rng=np.random.default_rng(seed),
    )


def plan(cfgs, name, occ, frontiers, robots, seed=0, **overrides):
    planner = planner_for(cfgs, name, **overrides)
    planner.reset(len(robots))
    ctx = context(occ, frontiers, robots, cfgs[name], seed=seed)
    return planner, ctx, planner.plan(ctx)


def assert_valid(assignment: Assignment, frontiers: FrontierSet, n: int) -> None:
    goals = assignment.goals
    assert goals.shape == (n, 2) and goals.dtype == np.int64
    node_set = {tuple(x) for x in frontiers.nodes.tolist()}
    for g in goals.tolist():
        assert tuple(g) == (-1, -1) or tuple(g) in node_set


def open_corridor():
    walls = corridor_walls()
    return snapshot(walls, np.ones_like(walls))


# --------------------------------------------------------------------------- registry


def test_registry_builds_each_planner(cfgs):
    classes = {"greedy": GreedyPlanner, "voronoi": VoronoiPlanner, "mtsp": MTSPPlanner, "coscan": CoScanPlanner}
    assert set(classes) <= set(PLANNERS)
    for name, cls in classes.items():
        planner = make_planner(cfgs[name].planner)
        assert type(planner) is cls and planner.name == name


def test_registry_unknown_name_lists_valid(cfgs):
    cfg = cfgs["greedy"].planner.copy()
    cfg.name = "astar"
    with pytest.raises(NcmError, match="coscan.*greedy.*mtsp.*voronoi"):
        make_planner(cfg)


def test_bad_planner_options_raise(cfgs):
    with pytest.raises(NcmError, match="objective"):
        planner_for(cfgs, "mtsp", objective="fastest")
    with pytest.raises(NcmError, match="first_solution"):
        planner_for(cfgs, "mtsp", first_solution="NOPE")
    with pytest.raises(NcmError, match="tour"):
        planner_for(cfgs, "coscan", tour="zigzag")


# --------------------------------------------------------------------------- helpers


def test_greedy_assign_takes_globally_closest_pair_first():
    inf = np.inf
    cost = np.array([[1.0, 2.0, inf], [1.5, 9.0, 3.0]])
    # (r0, n0) is the closest pair; r1 then takes n2 rather than sharing n0.
    assert greedy_assign(cost).tolist() == [0, 2]
    # Nothing left for a robot: it shares its nearest reachable node; no reachable: -1.
    cost = np.array([[1.0, inf], [2.0, inf], [inf, inf]])
    assert greedy_assign(cost).tolist() == [0, 0, -1]


def test_pool_nodes_covers_regions_and_keeps_requested():
    rng = np.random.default_rng(0)
    left = np.stack([rng.integers(0, 30, 80), rng.integers(0, 30, 80)], axis=1)
    right = left + np.array([0, 300])
    nodes = np.concatenate([left, right])
    sizes = np.ones(len(nodes))
    keep = np.array([5])
    chosen = pool_nodes(nodes, sizes, cap=10, keep=keep)
    assert 0 < len(chosen) <= 10 and 5 in chosen
    assert (chosen < 80).any() and (chosen >= 80).any()  # both regions stay represented
    assert pool_nodes(nodes[:7], sizes[:7], cap=10).tolist() == list(range(7))


# --------------------------------------------------------------------------- all planners


@pytest.mark.parametrize("name", NAMES)
def test_goals_are_valid_nodes_on_partial_map(cfgs, name):
    walls = corridor_walls(60, 120)
    walls[30, 1:50] = True  # a long wall with the corridor above and a room below
    walls[30, 60:119] = True
    explored = np.zeros_like(walls)
    explored[:, :70] = True
    explored[35:, 70:100] = True
    occ = snapshot(walls, explored)
    frontiers = extract_frontiers(occ)
    assert len(frontiers.nodes) > 5
    robots = [(20, 20), (22, 24), (40, 30)]
    _, _, a = plan(cfgs, name, occ, frontiers, robots)
    assert_valid(a, frontiers, 3)
    assert a.has_goal().all()
    # Spread out: with many nodes no two robots share a goal.
    assert len({tuple(g) for g in a.goals.tolist()}) == 3


@pytest.mark.parametrize("name", NAMES)
def test_no_frontiers_no_goals(cfgs, name):
    occ = open_corridor()
    empty = FrontierSet(np.zeros((0, 2), np.int64), np.zeros((0, 2), np.int64), np.zeros(0, np.int64))
    _, _, a = plan(cfgs, name, occ, empty, [(20, 100), (20, 102)])
    assert not a.has_goal().any()


@pytest.mark.parametrize("name", NAMES)
def test_fewer_nodes_than_robots_shares_but_spreads(cfgs, name):
    occ = open_corridor()
    frontiers = frontiers_from_nodes([(20, 20), (20, 180)])
    _, _, a = plan(cfgs, name, occ, frontiers, [(20, 100), (22, 100), (18, 100)])
    assert a.has_goal().all()
    goals = {tuple(g) for g in a.goals.tolist()}
    assert goals == {(20, 20), (20, 180)}  # both nodes in use, one shared

    one = frontiers_from_nodes([(20, 20)])
    _, _, a = plan(cfgs, name, occ, one, [(20, 100), (22, 100), (18, 100)])
    assert (a.goals == [20, 20]).all()


def sealed_room_map():
    """A corridor and, inside it, a closed room (known walls) with unexplored space inside."""
    walls = corridor_walls(60, 200)
    walls[10:50, 120] = walls[10:50, 180] = True
    walls[10, 120:181] = walls[49, 120:181] = True
    explored = np.ones_like(walls)
    explored[20:40, 140:160] = False  # unknown inside the sealed room
    return snapshot(walls, explored)


@pytest.mark.parametrize("name", NAMES)
def test_unreachable_nodes_are_never_picked(cfgs, name):
    occ = sealed_room_map()
    inside = [(30, 139), (25, 139), (35, 161), (19, 150)]  # frontiers inside the room
    outside = [(30, 20)]
    robots = [(30, 100), (32, 100), (28, 100)]  # nearer to the room than to the outside node
    overrides = {"cluster_downsample": 4} if name == "coscan" else {}
    frontiers = frontiers_from_nodes(inside + outside)
    _, ctx, a = plan(cfgs, name, occ, frontiers, robots, **overrides)
    assert np.isinf(ctx.geodesic.distances(robots[0], np.array(inside))).all()
    assert (a.goals == outside[0]).all()

    # Nothing reachable: no goals at all.
    _, _, a = plan(cfgs, name, occ, frontiers_from_nodes(inside), robots, **overrides)
    assert not a.has_goal().any()


@pytest.mark.parametrize("name", NAMES)
def test_robot_that_reaches_nothing_gets_no_goal(cfgs, name):
    occ = sealed_room_map()
    occ.explored[20:40, 140:160] = True  # the room is fully known and sealed; a robot is trapped in it
    frontiers = frontiers_from_nodes([(30, 20), (30, 60)])
    _, _, a = plan(cfgs, name, occ, frontiers, [(30, 100), (30, 150)])
    assert a.has_goal().tolist() == [True, False]
    assert (a.goals[1] == -1).all()


@pytest.mark.parametrize("name", NAMES)
def test_robots_in_separate_components_stay_in_their_own(cfgs, name):
    occ = sealed_room_map()  # robot 1 is locked in the room, which still has unknown inside
    inside = [(25, 139), (35, 139), (30, 161)]
    outside = [(30, 20), (30, 40), (30, 60)]
    frontiers = frontiers_from_nodes(outside + inside)
    robots = [(30, 100), (30, 130)]
    for seed in range(3):
        _, _, a = plan(cfgs, name, occ, frontiers, robots, seed=seed)
        assert tuple(a.goals[0]) in outside and tuple(a.goals[1]) in inside


@pytest.mark.parametrize("name", NAMES)
def test_deterministic_given_rng(cfgs, name):
    walls = corridor_walls(80, 160)
    walls[40, 1:70] = walls[40, 90:159] = True
    explored = np.zeros_like(walls)
    explored[:, 30:130] = True
    explored[45:70, 60:100] = False
    occ = snapshot(walls, explored)
    frontiers = extract_frontiers(occ)
    robots = [(20, 80), (22, 84), (60, 50)]
    runs = [plan(cfgs, name, occ, frontiers, robots, seed=7)[2].goals for _ in range(3)]
    assert all(np.array_equal(runs[0], r) for r in runs[1:])


# --------------------------------------------------------------------------- per planner


def test_greedy_picks_nearest(cfgs):
    occ = open_corridor()
    frontiers = frontiers_from_nodes([(20, 20), (20, 130), (20, 190)])
    _, ctx, a = plan(cfgs, "greedy", occ, frontiers, [(20, 100)])
    d = ctx.geodesic.distances((20, 100), frontiers.nodes)
    assert tuple(a.goals[0]) == tuple(frontiers.nodes[np.argmin(d)]) == (20, 130)
    # Two robots: the closest pair (robot 1, 130) goes first although 130 is robot 0's nearest
    # too; robot 0 then takes its nearest remaining node (20 at 8 m rather than 190 at 9 m).
    _, _, a = plan(cfgs, "greedy", occ, frontiers, [(20, 100), (20, 125)])
    assert a.goals.tolist() == [[20, 20], [20, 130]]


def two_wings():
    """Left and right wing joined by a door at column 100."""
    walls = corridor_walls(40, 200)
    walls[:, 100] = True
    walls[17:23, 100] = False
    return snapshot(walls, np.ones_like(walls))


def test_voronoi_keeps_each_robot_in_its_wing(cfgs):
    occ = two_wings()
    near_left, far_left, far_right = (20, 95), (20, 40), (20, 190)
    frontiers = frontiers_from_nodes([near_left, far_left, far_right])
    robots = [(20, 90), (20, 110)]  # robot 0 in the left wing, robot 1 in the right wing
    _, _, a = plan(cfgs, "voronoi", occ, frontiers, robots)
    assert a.goals.tolist() == [list(near_left), list(far_right)]
    # Greedy differs here: robot 1's nearest free node is the far left one, in the other wing.
    _, _, g = plan(cfgs, "greedy", occ, frontiers, robots)
    assert g.goals.tolist() == [list(near_left), list(far_left)]


def test_voronoi_robot_with_empty_region_takes_an_unchosen_node(cfgs):
    occ = open_corridor()
    frontiers = frontiers_from_nodes([(20, 20), (20, 30), (20, 40)])
    # Robot 0 is nearer to every node, so robot 1's region is empty.
    planner, _, a = plan(cfgs, "voronoi", occ, frontiers, [(20, 60), (20, 120)])
    assert (planner.last_regions == 0).all()
    assert a.goals.tolist() == [[20, 40], [20, 30]]


def two_clusters():
    """Robots in the middle of a long corridor, frontier groups at both ends; the left one
    is a little nearer and larger."""
    occ = open_corridor()
    left = [(20, c) for c in range(15, 40, 4)]
    right = [(20, c) for c in range(176, 196, 4)]
    return occ, left, right


def test_mtsp_spreads_robots_over_opposite_clusters(cfgs):
    occ, left, right = two_clusters()
    frontiers = frontiers_from_nodes(left + right)
    robots = [(19, 100), (21, 100)]
    planner, _, a = plan(cfgs, "mtsp", occ, frontiers, robots)
    goals = [tuple(g) for g in a.goals.tolist()]
    sides = sorted("L" if g in left else "R" for g in goals)
    assert sides == ["L", "R"]
    # Each tour starts at its side's nearest node and covers that side.
    assert set(goals) == {left[-1], right[0]}
    covered = sorted(len(r) for r in planner.last_routes)
    assert covered == sorted([len(left), len(right)])
    # Greedy, for contrast, sends both robots to the nearer left group.
    _, _, g = plan(cfgs, "greedy", occ, frontiers, robots)
    assert all(tuple(x) in left for x in g.goals.tolist())


def test_mtsp_caps_graph_size(cfgs):
    occ = open_corridor()
    nodes = [(r, c) for r in (10, 20, 30) for c in range(5, 195, 3)]
    frontiers = frontiers_from_nodes(nodes)
    planner, ctx, a = plan(cfgs, "mtsp", occ, frontiers, [(20, 100), (22, 100)], max_nodes=10)
    assert sum(len(r) for r in planner.last_routes) <= 10
    # One field per robot plus at most max_nodes node fields (the robots share one coarse cell).
    assert ctx.geodesic.fields_computed <= 2 + 10
    assert a.has_goal().all()


@pytest.mark.parametrize("tour", ["nearest", "tsp"])
def test_coscan_clusters_two_groups_onto_two_robots(cfgs, tour):
    occ, left, right = two_clusters()
    frontiers = frontiers_from_nodes(left + right)
    nl = len(left)
    for seed in range(4):
        planner, _, a = plan(cfgs, "coscan", occ, frontiers, [(19, 100), (21, 100)], seed=seed, tour=tour)
        labels = planner.last_labels
        assert len(set(labels[:nl])) == 1 and len(set(labels[nl:])) == 1 and labels[0] != labels[-1]
        goals = [tuple(g) for g in a.goals.tolist()]
        assert sorted("L" if g in left else "R" for g in goals) == ["L", "R"]
    # Optimal transport: each robot gets the cluster on its own side, whatever the init.
    planner, _, a = plan(cfgs, "coscan", occ, frontiers, [(20, 150), (20, 50)], tour=tour)
    assert tuple(a.goals[0]) in right and tuple(a.goals[1]) in left
    if tour == "nearest":
        assert tuple(a.goals[0]) == right[0] and tuple(a.goals[1]) == left[-1]


def test_coscan_coarse_clustering_grid_gives_same_split(cfgs):
    occ, left, right = two_clusters()
    frontiers = frontiers_from_nodes(left + right)
    _, _, a = plan(cfgs, "coscan", occ, frontiers, [(19, 100), (21, 100)], cluster_downsample=4)
    assert {tuple(g) for g in a.goals.tolist()} == {left[-1], right[0]}


def events(n, reached=(), gone=(), left=None):
    r = np.zeros(n, dtype=bool)
    g = np.zeros(n, dtype=bool)
    r[list(reached)] = True
    g[list(gone)] = True
    return ReplanEvents(step=5, goal_reached=r, goal_not_frontier=g, goals_left=n if left is None else left)


def test_coscan_replans_on_events(cfgs):
    occ, left, right = two_clusters()
    frontiers = frontiers_from_nodes(left + right)
    planner, _, a = plan(cfgs, "coscan", occ, frontiers, [(19, 100), (21, 100), (20, 102)])
    assert a.has_goal().all()
    assert not planner.needs_replan(events(3))
    assert planner.needs_replan(events(3, reached=[1]))
    assert planner.needs_replan(events(3, gone=[2]))
    assert planner.needs_replan(events(3, left=1))
    assert not planner.needs_replan(events(3, left=2))

    # Events of a robot that had no goal at the last plan do not count.
    occ = sealed_room_map()
    occ.explored[20:40, 140:160] = True
    planner, _, a = plan(cfgs, "coscan", occ, frontiers_from_nodes([(30, 20), (30, 60)]), [(30, 100), (30, 150)])
    assert a.has_goal().tolist() == [True, False]
    assert not planner.needs_replan(events(2, reached=[1], gone=[1]))
    assert not planner.needs_replan(events(2, left=1))  # one goal was all it ever had
    assert planner.needs_replan(events(2, reached=[0]))

    # reset forgets the plan.
    planner.reset(2)
    assert not planner.needs_replan(events(2, reached=[0]))


def test_other_planners_replan_only_when_asked(cfgs):
    occ, left, right = two_clusters()
    frontiers = frontiers_from_nodes(left + right)
    for name in ("greedy", "voronoi", "mtsp"):
        planner, _, _ = plan(cfgs, name, occ, frontiers, [(19, 100), (21, 100)])
        assert not planner.needs_replan(events(2, reached=[0, 1], gone=[0]))
        planner, _, _ = plan(cfgs, name, occ, frontiers, [(19, 100), (21, 100)], replan_on_events=True)
        assert planner.needs_replan(events(2, reached=[0]))
    planner, _, _ = plan(cfgs, "coscan", occ, frontiers, [(19, 100), (21, 100)], replan_on_events=False)
    assert not planner.needs_replan(events(2, reached=[0]))


# --------------------------------------------------------------------------- speed


def explore_from(free: np.ndarray, start, radius_m: float, pockets: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """A mid-episode explored mask: free space within ``radius_m`` (geodesic) of the start,
    the walls bordering it, and small unscanned pockets (shadows of furniture)."""
    from ncm_cli.geodesic import fmm_distance

    seeds = np.zeros_like(free)
    seeds[tuple(start)] = True
    dist = fmm_distance(free, seeds, dx=RES)
    explored = ndimage.binary_dilation(dist < radius_m, iterations=1)
    inside = np.argwhere(dist < radius_m - 1.0)
    for r, c in inside[rng.choice(len(inside), pockets, replace=False)]:
        explored[r : r + rng.integers(4, 10), c : c + rng.integers(4, 10)] = False
    return explored, dist


def spread_robots(free, dist, n, lo_m, hi_m, rng) -> np.ndarray:
    """n robots at lo..hi m (geodesic) from the start, pairwise far apart (farthest-point)."""
    cand = np.argwhere(free & (dist > lo_m) & (dist < hi_m))
    picks = [cand[rng.integers(len(cand))]]
    for _ in range(n - 1):
        d = np.min([np.abs(cand - p).sum(axis=1) for p in picks], axis=0)
        picks.append(cand[int(np.argmax(d))])
    return np.array(picks, dtype=np.int64)


def office_snapshot(seed: int = 0):
    """A 300 x 400 (30 m x 40 m) office floor mid-episode: rooms off two corridors joined at
    the left end, explored 14 m around the start with pockets: about 300 frontier nodes."""
    h, w = 300, 400
    walls = corridor_walls(h, w)
    walls[[92, 108, 192, 208], :] = True  # corridor walls: corridors are rows 93-107, 193-207
    for c in range(50, w, 50):  # room dividers
        walls[1:92, c] = walls[109:192, c] = walls[209:299, c] = True
    for c0 in range(0, w, 50):  # doors
        walls[[92, 108, 192, 208], c0 + 20 : c0 + 29] = False
    walls[92:209, 1:12] = False  # the corridors meet at the left end
    walls[92:209, 12] = True
    walls[[92, 208], 1:12] = True
    walls[:, [0, -1]] = True
    free = ~walls
    rng = np.random.default_rng(seed)
    start = np.array([100, 200])
    explored, dist = explore_from(free, start, 14.0, 25, rng)
    occ = snapshot(walls, explored)
    frontiers = extract_frontiers(occ)
    robots = spread_robots(occ.open, dist, 3, 8.0, 12.0, rng)
    return occ, frontiers, robots


def lab_ipa_snapshot(seed: int = 0):
    """lab_ipa (about 300 m2 free) at 10 cm, mid-episode: explored 10 m around a start point."""
    from PIL import Image

    img = np.asarray(Image.open(SCENES / "ipa" / "lab_ipa.png"))[::-1]  # row 0 at y = 0
    free5 = (255 - img.astype(np.float64)) / 255 < 0.1  # the map_server free threshold
    h, w = img.shape[0] // 2, img.shape[1] // 2
    free = free5[: 2 * h, : 2 * w].reshape(h, 2, w, 2).all(axis=(1, 3))
    walls = ~free
    rng = np.random.default_rng(seed)
    labels, _ = ndimage.label(free)
    free &= labels == np.argmax(np.bincount(labels[labels > 0]))  # the building, not specks
    cells = np.argwhere(free)
    start = cells[np.argmin(np.abs(cells - cells.mean(axis=0)).sum(axis=1))]
    explored, dist = explore_from(free, start, 10.0, 25, rng)
    occ = snapshot(walls, explored)
    frontiers = extract_frontiers(occ)
    robots = spread_robots(occ.open, dist, 3, 5.0, 9.0, rng)
    return occ, frontiers, robots


def time_planner(cfg, occ, frontiers, robots, repeats: int) -> float:
    """Mean ms of a full plan on a fresh oracle (the loop builds one per snapshot); the first,
    untimed plan pays the one-off imports (OR-Tools)."""
    times = []
    for rep in range(-1, repeats):
        planner = make_planner(cfg.planner)
        planner.reset(len(robots))
        ctx = context(occ, frontiers, robots, cfg, seed=max(rep, 0))
        t0 = time.perf_counter()
        a = planner.plan(ctx)
        if rep >= 0:
            times.append(time.perf_counter() - t0)
        assert a.has_goal().all()
    return 1000.0 * float(np.mean(times))


@pytest.mark.slow
def test_coscan_plans_on_lab_ipa(cfgs):
    """CoScan on a real map mid-episode: a goal for every robot, the same on a fresh planner and
    oracle. How fast (the 40 ms target per plan on lab_ipa) is `ncm bench episode`'s to measure
    (plan_ms.coscan), not a test's."""
    occ, frontiers, robots = lab_ipa_snapshot()
    plans = []
    for _ in range(2):
        planner = make_planner(cfgs["coscan"].planner)
        planner.reset(len(robots))
        plans.append(planner.plan(context(occ, frontiers, robots, cfgs["coscan"])))
    assert all(a.has_goal().all() for a in plans)
    assert plans[0].goals.tolist() == plans[1].goals.tolist()


if __name__ == "__main__":  # python tests/test_planners.py: planning times on realistic snapshots
    cfg_all = {name: compose([f"planner={name}"]) for name in NAMES}
    for label, (occ, frontiers, robots) in (
        ("office 300x400", office_snapshot()),
        ("lab_ipa 10cm", lab_ipa_snapshot()),
    ):
        print(f"{label}: {len(frontiers.nodes)} nodes, {int(occ.explored.sum())} explored cells")
        for name in NAMES:
            ms = time_planner(cfg_all[name], occ, frontiers, robots, repeats=10)
            print(f"  {name:8s} {ms:7.1f} ms / plan")


# --------------------------------------------------------------------------- privileged teacher


def _oracle_cfg():
    return compose(["planner=coscan_oracle"])


def _with_truth(ctx, truth):
    from dataclasses import replace

    return replace(ctx, truth=truth)


def _corridor_explored_between(c0: int, c1: int):
    """The closed corridor, explored between columns c0 and c1: (walls, explored, map, frontiers)."""
    walls = corridor_walls()
    explored = np.zeros_like(walls)
    explored[:, c0:c1] = True
    occ = snapshot(walls, explored)
    return walls, explored, occ, extract_frontiers(occ)


def test_coscan_oracle_splits_the_unexplored_truth_and_plans_valid_goals():
    cfg = _oracle_cfg()
    walls, _, occ, frontiers = _corridor_explored_between(80, 120)
    planner = make_planner(cfg.planner)
    planner.reset(2)
    assignment = planner.plan(_with_truth(context(occ, frontiers, [[20, 95], [20, 105]], cfg), ~walls))
    assert_valid(assignment, frontiers, 2)
    goals = assignment.goals
    # Equal shares of the corridor left and right: one robot each way, not both to the nearer side.
    assert sorted(int(g[1]) < 100 for g in goals) == [False, True]


def test_coscan_oracle_with_nothing_true_left_plans_as_coscan():
    cfg = _oracle_cfg()
    walls, explored, occ, frontiers = _corridor_explored_between(60, 140)
    robots = [[20, 90], [20, 110], [10, 100]]
    oracle, coscan = make_planner(cfg.planner), make_planner(compose(["planner=coscan"]).planner)
    oracle.reset(3)
    coscan.reset(3)
    truth = explored & ~walls  # every frontier borders something that is not there (a wall's far side)
    got = oracle.plan(_with_truth(context(occ, frontiers, robots, cfg, seed=4), truth)).goals
    want = coscan.plan(context(occ, frontiers, robots, cfg, seed=4)).goals
    assert np.array_equal(got, want)


def test_coscan_oracle_refuses_a_context_without_the_truth():
    cfg = _oracle_cfg()
    occ = open_corridor()
    planner = make_planner(cfg.planner)
    planner.reset(1)
    with pytest.raises(NcmError, match="needs the ground truth"):
        planner.plan(context(occ, frontiers_from_nodes([[20, 50]]), [[20, 20]], cfg))


def test_only_privileged_planners_are_handed_the_truth(monkeypatch):
    from ncm_cli.episode import Episode
    from ncm_cli.planners.coscan_oracle import CoScanOraclePlanner

    seen = {}

    def recording(cls):
        original = cls.assign

        def assign(self, ctx):
            seen.setdefault(type(self).__name__, ctx.truth)
            return original(self, ctx)

        monkeypatch.setattr(cls, "assign", assign)

    recording(CoScanPlanner)
    recording(CoScanOraclePlanner)
    truths = {}
    for name in ("coscan", "coscan_oracle"):
        cfg = compose([f"planner={name}", "sim=grid", "log.mcap=false", "episode.max_steps_base=40",
                       "episode.max_steps_per_m2=0"])
        episode = Episode(cfg, "procedural:small:0", 0)
        episode.run()
        truths[name] = episode.truth
    assert seen["CoScanPlanner"] is None
    assert seen["CoScanOraclePlanner"] is not None and np.array_equal(seen["CoScanOraclePlanner"], truths["coscan_oracle"])
