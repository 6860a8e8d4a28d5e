"""Mapping: synthetic depth from known 2.5D geometry -> the fused map must match the geometry."""

from __future__ import annotations

import numpy as np
import pytest
from omegaconf import OmegaConf
from scipy import ndimage

from ncm_cli.mapping import Mapper
from ncm_cli.types import GridGeometry, Observation, RobotSpec
from ncm_cli.experiments.bench_stages import render_depth  # a 2.5D depth renderer written apart from the mapper

REPO = __import__("pathlib").Path(__file__).resolve().parents[1]
CFG = OmegaConf.load(REPO / "conf" / "mapping" / "default.yaml")
ROBOT = RobotSpec()


def room(width_m=10.0, height_m=10.0, res=0.1):
    shape = (int(round(height_m / res)), int(round(width_m / res)))
    geom = GridGeometry(shape=shape, resolution=res, origin=(0.0, 0.0))
    return geom, np.zeros(geom.shape, dtype=np.float64)


def observe(heights, geom, poses, step=0):
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    depth = np.stack([render_depth(heights, geom, p, ROBOT.camera) for p in poses])
    return Observation(step=step, poses=poses, depth=depth, bumped=np.zeros(len(poses), bool))


def test_wall_at_two_metres_is_occupied_and_space_before_it_open():
    geom, heights = room()
    heights[:, 30] = 2.5  # a wall filling cell column 30: its face at x = 3.0 m
    mapper = Mapper(geom, ROBOT, CFG)
    pose = (1.05, 5.05, 0.0)  # 1.95 m before the wall face, looking at it
    occ = mapper.update(observe(heights, geom, pose))

    occ_rows, occ_cols = np.nonzero(occ.occupied)
    assert set(occ_cols.tolist()) == {30}
    # The 90 degree FOV spans +-1.95 m of the wall at this distance.
    seen = occ_rows * 0.1 + 0.05 - 5.05
    assert seen.min() < -1.7 and seen.max() > 1.7 and np.all(np.abs(seen) <= 2.0)
    # Every cell on the optical axis from the robot to the wall is open.
    assert occ.open[50, 11:30].all()
    # Cells inside the FOV wedge before the wall are open.
    for col in range(14, 30, 3):
        dx = col * 0.1 + 0.05 - 1.05
        lat = int(0.8 * dx / 0.1)
        assert occ.open[50 - lat : 50 + lat + 1, col].all(), col
    # Nothing behind the wall or outside the wedge is explored.
    assert not occ.explored[:, 31:].any()
    assert not occ.explored[50, :8].any()  # behind the camera (beyond the footprint)
    assert not occ.explored[80:, 12].any()  # far off to the side


def test_no_hit_rays_clear_up_to_max_depth_only():
    geom, heights = room(12.0, 12.0)
    mapper = Mapper(geom, ROBOT, CFG)
    occ = mapper.update(observe(heights, geom, (2.05, 6.05, 0.0)))
    assert not occ.occupied.any()
    row = 60
    # Open on the axis up to 3.2 m; unknown beyond (the floor is visible to 5 m but dropped).
    assert occ.open[row, 21:20 + 31].all()
    assert not occ.explored[row, 20 + 34 :].any()
    # Cells at ~3 m, 30 degrees off axis are open; 3.5 m is not.
    for ang in (-0.5, 0.5):
        for r_m, expect in ((3.0, True), (3.5, False)):
            cell = geom.world_to_cell(np.array([2.05 + r_m * np.cos(ang), 6.05 + r_m * np.sin(ang)]))
            assert occ.explored[cell[0], cell[1]] == expect, (ang, r_m)


def test_obstacle_height_band():
    geom, heights = room()
    heights[45:56, 20:22] = 0.15  # a box inside the band, 0.95 m ahead
    heights[45:56, 36:38] = 0.03  # a doorstep below the band: floor
    mapper = Mapper(geom, ROBOT, CFG)
    occ = mapper.update(observe(heights, geom, (1.05, 5.05, 0.0)))
    assert occ.occupied[48:53, 20].all()
    assert not occ.occupied[:, 22:].any()
    # The camera (0.4 m) looks over the box: floor points from ~1.85 m on (arcs, one per used
    # image row) are open, the doorstep's included; the shadow right behind the box is unknown.
    assert occ.open[45:56, 28:40].any(axis=0).sum() >= 3
    assert occ.open[45:56, 36:38].any()
    assert not occ.explored[45:56, 22:27].any()


def test_obstacle_that_moves_away_becomes_open_again():
    geom, heights = room()
    heights[:, 60] = 2.5  # a far wall, so every column has a hit
    box = heights.copy()
    box[48:53, 25:28] = 0.45  # something 1.5 m ahead (another robot, a person)
    mapper = Mapper(geom, ROBOT, CFG)
    pose = (1.05, 5.05, 0.0)
    for k in range(3):
        occ = mapper.update(observe(box, geom, pose, step=k))
    assert occ.occupied[48:53, 25].all()
    frames_to_clear = int(np.ceil(CFG.max_evidence / CFG.miss_evidence))
    for k in range(frames_to_clear - 1):
        occ = mapper.update(observe(heights, geom, pose, step=10 + k))
    assert occ.occupied[48:53, 25].any()  # not forgotten after a single glimpse
    occ = mapper.update(observe(heights, geom, pose, step=20))
    assert not occ.occupied[45:56, 24:29].any()
    assert occ.open[48:53, 25:28].all()


def test_grazing_rays_do_not_erase_a_wall_seen_head_on():
    geom, heights = room()
    heights[70, :] = 2.5  # a wall along y = 7.0 .. 7.1
    mapper = Mapper(geom, ROBOT, CFG)
    head_on = (5.05, 5.05, np.pi / 2)
    mapper.update(observe(heights, geom, head_on))
    before = mapper.occupied[70].copy()
    grazing = (1.05, 6.65, np.deg2rad(3.0))  # looking almost along the wall, 0.35 m from it
    for k in range(3):
        occ = mapper.update(observe(heights, geom, grazing, step=k + 1))
    assert before[35:66].all()
    lost = before & ~occ.occupied[70]
    assert lost.sum() <= 2  # at most a cell or two where the hit lands next door


def test_footprint_per_robot_record_and_robots_see_each_other():
    geom, heights = room()
    # Robot B stands 1.5 m in front of A. Render its body as a 0.45 m tall disk for A's camera.
    a, b = (2.05, 5.05, 0.0), (3.55, 5.05, np.pi)
    body = heights.copy()
    cells = np.stack(np.nonzero(np.ones(geom.shape, bool)), axis=1)
    centres = geom.cell_to_world(cells)
    # Blocky cells: keep the body's outline within the radius (+ a couple of cm).
    on_b = np.hypot(centres[:, 0] - b[0], centres[:, 1] - b[1]) <= ROBOT.radius - 0.05
    body[cells[on_b, 0], cells[on_b, 1]] = ROBOT.height
    depth = np.stack([render_depth(body, geom, a, ROBOT.camera), render_depth(heights, geom, b, ROBOT.camera)])
    obs = Observation(0, np.array([a, b]), depth, np.zeros(2, bool))
    b_cell = geom.world_to_cell(np.array(b[:2]))
    a_cell = geom.world_to_cell(np.array(a[:2]))
    # Taken literally, B's front surface as A sees it is an obstacle, next to B's free centre.
    literal = Mapper(geom, ROBOT, OmegaConf.merge(CFG, {"robot_bodies": "obstacle"})).update(obs)
    assert literal.occupied[b_cell[0], b_cell[1] - 3 : b_cell[1]].any()
    assert literal.open[b_cell[0], b_cell[1]]
    # By default a robot body occludes (nothing behind B on A's axis is seen) but is not mapped.
    mapper = Mapper(geom, ROBOT, CFG)
    occ = mapper.update(obs)
    assert not occ.occupied.any()
    assert occ.open[b_cell[0], b_cell[1] - 4 : b_cell[1] + 1].all() and occ.open[a_cell[0], a_cell[1]]
    assert not occ.explored[50, b_cell[1] + 3 : b_cell[1] + 12].any()
    by = mapper.explored_by_robot
    assert by.shape == (2, *geom.shape)
    # A looks at +x, B at -x: each alone saw its own side.
    assert by[0, 60, 40:48].all() and not by[1, 60, 40:48].any()
    assert by[1, 50, 10:18].all() and not by[0, 50, 10:18].any()
    assert np.all(np.any(by, axis=0) == occ.explored)
    counts = mapper.explored_cells_by_robot()
    assert 0.0 < mapper.overlap_ratio() == pytest.approx(counts.sum() / occ.explored.sum() - 1.0)
    np.testing.assert_allclose(mapper.explored_area_by_robot(), counts * 0.01)


def test_update_returns_snapshots_and_reset_forgets():
    geom, heights = room()
    heights[:, 30] = 2.5
    mapper = Mapper(geom, ROBOT, CFG)
    first = mapper.update(observe(heights, geom, (1.05, 5.05, 0.0)))
    n_first = first.explored.sum()
    mapper.update(observe(heights, geom, (1.05, 5.05, np.pi)))
    assert first.explored.sum() == n_first < mapper.explored.sum()
    mapper.reset()
    assert not mapper.explored.any() and not mapper.occupied.any() and mapper.n_robots == 0


def test_repeated_updates_on_a_600x600_map_are_stable_and_live():
    """The setup of `ncm bench stages` (its 1 ms per robot per update target lives there): three
    robots, 128 x 128 depth, a 600 x 600 map. ``copy=False`` hands out the live arrays; the same
    observation again changes nothing after the first update; only the wall and the box are
    occupied, and the wall where a robot faces it."""
    geom, heights = room(60.0, 60.0)  # a 600 x 600 map
    heights[:, 330] = 2.5
    heights[250:260, 310:320] = 0.4
    poses = np.array([[31.05, 30.05, 0.1], [30.5, 31.0, 0.8], [30.0, 29.0, -0.6]])
    depth = np.stack([render_depth(heights, geom, p, ROBOT.camera) for p in poses])
    obs = Observation(0, poses, depth, np.zeros(3, bool))
    mapper = Mapper(geom, ROBOT, CFG)
    first = mapper.update(obs)  # a snapshot
    for _ in range(3):
        live = mapper.update(obs, copy=False)
        assert live.explored is mapper.explored and live.occupied is mapper.occupied
        np.testing.assert_array_equal(live.explored, first.explored)
        np.testing.assert_array_equal(live.occupied, first.occupied)
    assert live.explored is not first.explored
    rows, cols = np.nonzero(live.occupied)
    assert len(rows) > 0 and np.all(heights[rows, cols] > CFG.obstacle_min_height_m)
    assert live.occupied[300, 330] and not live.explored[:, 331:].any()  # nothing seen behind the wall
    assert live.explored[300, 312:330].all()  # open up to it on the first robot's axis
    assert np.array_equal(mapper.explored_by_robot.any(axis=0), live.explored)
    assert np.all(mapper.explored_cells_by_robot() > 0)


def test_grid_backend_room_is_mapped_by_the_whole_stack():
    """Integration: the grid simulator's depth -> Mapper -> frontiers -> local planner ->
    controller -> simulator, two robots in a small procedural scene, nearest-frontier goals."""
    from ncm_cli.config import compose, robot_spec
    from ncm_cli.controller import Controller
    from ncm_cli.frontiers import extract_frontiers
    from ncm_cli.geodesic import GeodesicOracle, GeodesicSettings
    from ncm_cli.local_planner import LocalPlanner
    from ncm_cli.scene import load_scene, sample_start_poses
    from ncm_cli.sim import make_simulator
    from ncm_cli.types import FREE, Action

    cfg = compose(["sim=grid"])
    robot = robot_spec(cfg)
    scene = load_scene("procedural:small:0", cfg)
    n = 2
    starts = sample_start_poses(scene, n, np.random.default_rng(0), cfg)
    cell = float(cfg.mapping.cell_m)
    w_m, h_m = scene.geometry.extent
    geom = GridGeometry((int(np.ceil(h_m / cell - 1e-9)), int(np.ceil(w_m / cell - 1e-9))), cell, scene.geometry.origin)
    # Truth on the map grid: a map cell is "solid" if any scene cell in it is, "free" if none is.
    f = int(round(cell / scene.geometry.resolution))
    h, w = geom.shape
    solid = np.ones((h * f, w * f), bool)
    solid[: scene.occupancy.shape[0], : scene.occupancy.shape[1]] = scene.occupancy != FREE
    blocks = solid.reshape(h, f, w, f)
    any_solid, all_solid = blocks.any(axis=(1, 3)), blocks.all(axis=(1, 3))

    mapper = Mapper(geom, robot, cfg.mapping)
    planner = LocalPlanner(geom, robot, cfg.planner)
    ctrl = Controller(cfg.controller, robot.motion)
    ctrl.reset(n)
    settings = GeodesicSettings.from_cfg(cfg.geodesic)
    with make_simulator(cfg) as sim:
        obs = sim.reset(scene, starts, 0)
        occ = mapper.update(obs)
        for _ in range(30):  # a full turn on the spot first
            obs = sim.step(np.full(n, Action.LEFT))
            occ = mapper.update(obs)
        goals, given_up, bumps, done = np.full((n, 2), -1), set(), 0, False
        for step in range(600):
            cells = geom.world_to_cell(obs.poses[:, :2])
            if (goals[:, 0] < 0).any():
                fs = extract_frontiers(occ, cfg.frontiers)
                d = GeodesicOracle(occ, settings).matrix(cells, fs.nodes) if not fs.empty else np.zeros((n, 0))
                for j, node in enumerate(fs.nodes):
                    if tuple(node) in given_up:
                        d[:, j] = np.inf
                if not np.isfinite(d).any():
                    done = True
                    break
                for i in np.flatnonzero(goals[:, 0] < 0):
                    j = int(np.argmin(d[i]))
                    goals[i] = fs.nodes[j] if np.isfinite(d[i, j]) else -1
                    d[:, j] = np.inf
            waypoints = np.full((n, 2), np.nan)
            for i in range(n):
                if goals[i, 0] < 0:
                    continue
                wp, status = planner.next_waypoint(occ, i, cells[i], goals[i])
                if status == "ok":
                    waypoints[i] = geom.cell_to_world(wp)
                else:
                    given_up.add(tuple(goals[i]))
                    goals[i] = -1
            obs = sim.step(ctrl.act(obs.poses, waypoints, obs.bumped))
            bumps += int(obs.bumped.sum())
            occ = mapper.update(obs)
    assert done, "frontiers left after 600 steps"
    free_truth = ~any_solid
    labels, _ = ndimage.label(free_truth)
    start = geom.world_to_cell(starts[0, :2])
    reachable_truth = labels == labels[start[0], start[1]]
    coverage = (occ.open & reachable_truth).sum() / reachable_truth.sum()
    assert coverage > 0.95, coverage
    assert (occ.occupied & ~any_solid).sum() <= 3  # obstacles only where the scene is solid
    assert (occ.open & all_solid).sum() == 0  # nothing open inside walls
    assert bumps <= 3
    assert mapper.overlap_ratio() > 0.0



@pytest.mark.parametrize("clear_empty_rays", [True, False])
def test_compiled_projection_gives_the_numpy_cells_exactly(clear_empty_rays):
    """The compiled pass (``_project_compiled``) and the numpy reference agree bit for bit:
    walls, a low obstacle, an overhang, teammates in view, and pixels with no return (0, inf, NaN)."""
    pytest.importorskip("numba")
    from ncm_cli.mapping import mapper as mapper_module

    assert mapper_module._project_points_jit is not None
    geom, heights = room(12.0, 10.0)
    heights[:, 55] = 2.5
    heights[30:34, 40:44] = 0.15  # below the obstacle band's top: a low obstacle
    heights[60:64, 20:30] = 3.0
    heights[54:58, 38:42] = ROBOT.height  # the body of the second robot, seen by the first
    poses = np.array([[3.05, 5.02, 0.1], [4.0, 5.6, 0.3], [3.3, 3.9, -2.2], [6.4, 2.0, 1.9]])
    depth = np.stack([render_depth(heights, geom, p, ROBOT.camera, step=0.02) for p in poses])
    rng = np.random.default_rng(0)
    for value in (0.0, np.inf, np.nan):
        hole = rng.random(depth.shape) < 0.03
        depth[hole] = value
    cfg = OmegaConf.merge(CFG, {"clear_empty_rays": clear_empty_rays})
    mapper = Mapper(geom, ROBOT, cfg)
    for n in (1, len(poses)):
        compiled = mapper._project_compiled(poses[:n], depth[:n])
        reference = mapper._project_numpy(poses[:n], depth[:n])
        for got, want in zip(compiled, reference):
            assert got.dtype == want.dtype
            np.testing.assert_array_equal(got, want)
        assert len(compiled[0]) > 0 and len(compiled[2]) > 0
    body = np.hypot(*(geom.cell_to_world(np.stack(np.unravel_index(compiled[0], geom.shape), 1)) - poses[1, :2]).T)
    assert body.min() > ROBOT.radius  # the teammate's body was seen and left off the map
