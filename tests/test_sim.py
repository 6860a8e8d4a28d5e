"""Simulator stage: both backends, their agreement, collisions, the motion model, speed harness."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ncm_cli.config import compose, robot_spec
from ncm_cli.errors import NcmError
from ncm_cli.sim import make_simulator
from ncm_cli.sim.base import padded_heights
from ncm_cli.sim.geometry import extrude
from ncm_cli.sim.grid import CollisionWorld
from ncm_cli.sim.raycast import HeightFieldCamera, _march_columns_jit
from ncm_cli.types import FREE, WALL, Action, GridGeometry, Scene

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "scenes"
LAB_IPA = SHARED / "ipa" / "lab_ipa.yaml"
BACKENDS = ["grid", "pybullet"]
RES = 0.05


def make_scene(width_m: float, height_m: float, boxes=(), name: str = "test-room") -> Scene:
    """A walled rectangle; ``boxes`` are (x0, y0, x1, y1, height) solid blocks inside it."""
    rows, cols = int(round(height_m / RES)), int(round(width_m / RES))
    occ = np.zeros((rows, cols), np.uint8)
    wall = 3  # cells
    occ[:wall], occ[-wall:], occ[:, :wall], occ[:, -wall:] = WALL, WALL, WALL, WALL
    heights = np.where(occ != FREE, 2.5, 0.0).astype(np.float32)
    for x0, y0, x1, y1, h in boxes:
        r0, r1, c0, c1 = int(y0 / RES), int(y1 / RES), int(x0 / RES), int(x1 / RES)
        occ[r0:r1, c0:c1] = WALL
        heights[r0:r1, c0:c1] = h
    return Scene(name, occ, heights, GridGeometry((rows, cols), RES, (0.0, 0.0)), 2.5, "test")


# A 6 x 5 m room with a table-height box (0.75 m) and a low box (0.3 m, lower than the camera).
ROOM = make_scene(6.0, 5.0, boxes=[(3.6, 2.2, 4.4, 3.0, 0.75), (1.4, 3.6, 2.6, 4.0, 0.3)])
ROOM_POSES = np.array([[1.0, 1.2, 0.6], [2.0, 2.6, -0.2], [1.3, 2.2, 1.0]])


@pytest.fixture(scope="module")
def cfgs():
    return {b: compose([f"sim={b}"]) for b in BACKENDS}


def _run(cfg, scene, starts, actions, seed=0):
    sim = make_simulator(cfg)
    try:
        obs = [sim.reset(scene, starts, seed)]
        for a in actions:
            obs.append(sim.step(np.asarray(a)))
    finally:
        sim.close()
    return obs


def _compare_depth(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Median |a - b| over pixels valid in both, and the fraction of pixels valid in only one."""
    both = (a > 0) & (b > 0)
    assert both.mean() > 0.3
    return float(np.median(np.abs(a - b)[both])), float(((a > 0) != (b > 0)).mean())


def test_backends_render_the_same_depth_in_a_furnished_room(cfgs):
    depth = {b: _run(cfgs[b], ROOM, ROOM_POSES, [])[0].depth for b in BACKENDS}
    cam = robot_spec(cfgs["grid"]).camera
    for n in range(len(ROOM_POSES)):
        med, only_one = _compare_depth(depth["grid"][n], depth["pybullet"][n])
        assert med < 0.05, (n, med)
        assert only_one < 0.03, (n, only_one)
        # The walls above the horizon are not the analytic floor: compare them on their own.
        upper = slice(0, cam.height // 2 - 2)
        med_up, _ = _compare_depth(depth["grid"][n][upper], depth["pybullet"][n][upper])
        assert med_up < 0.05, (n, med_up)
    for d in depth.values():
        assert d.dtype == np.float32 and d.shape == (3, cam.height, cam.width)
        assert d.max() <= cam.far and d[d > 0].min() >= cam.near


def test_depth_sees_furniture_floor_and_other_robots(cfgs):
    robot = robot_spec(cfgs["grid"])
    cam = robot.camera
    # Robot 0 looks along +x at the 0.75 m box 1.6 m ahead; robot 1 stands 1 m in front of it.
    poses = np.array([[2.0, 2.6, 0.0], [3.0, 1.7, 0.0]])
    for b in BACKENDS:
        d = _run(cfgs[b], ROOM, poses, [])[0].depth[0]
        mid = cam.width // 2
        just_below_horizon = cam.height // 2 + 2
        assert d[just_below_horizon, mid] == pytest.approx(3.6 - 2.0, abs=0.02)  # the box face
        assert d[cam.height // 4, mid] == pytest.approx(6.0 - 3 * RES - 2.0, abs=0.02)  # the far wall, above the box
        assert d[0, mid] == 0.0  # above the wall: nothing within range
        bottom = (cam.height / 2 - (cam.height - 0.5)) / cam.focal_px
        assert d[-1, 0] == pytest.approx(cam.mount_height / -bottom, abs=0.01)  # the floor
        # Robot 1 is 0.9 m to the right: its near side shows in the right half at depth ~0.82.
        u = (cam.width / 2 - (np.arange(cam.width) + 0.5)) / cam.focal_px
        col = int(np.argmin(np.abs(u - (-0.9 / 1.0))))
        assert d[cam.height // 2 + 4, col] == pytest.approx(1.0 - robot.radius, abs=0.05)


@pytest.mark.skipif(not LAB_IPA.is_file(), reason="shared maps not checked out")
def test_backends_agree_on_lab_ipa(cfgs):
    from ncm_cli.scene import load_scene, sample_start_poses

    scene = load_scene(str(LAB_IPA), cfgs["grid"])
    rng = np.random.default_rng(5)
    starts = sample_start_poses(scene, 3, rng, cfgs["grid"])
    actions = rng.choice([Action.FORWARD, Action.LEFT, Action.RIGHT], size=(20, 3), p=[0.6, 0.2, 0.2])
    poses = _run(cfgs["grid"], scene, starts, actions)[-1].poses
    grid = _run(cfgs["grid"], scene, poses, [])[0].depth
    bullet = _run(cfgs["pybullet"], scene, poses, [])[0].depth
    for n in range(3):
        med, only_one = _compare_depth(grid[n], bullet[n])
        assert med < 0.05 and only_one < 0.05, (n, med, only_one)


def test_mesh_scene_loads_as_collision_and_render_geometry(cfgs, tmp_path):
    from ncm_cli.scene import extrude_to_mesh

    mesh = extrude_to_mesh(ROOM, tmp_path / "room.obj")
    scene = Scene(ROOM.name, ROOM.occupancy, ROOM.heights, ROOM.geometry, ROOM.wall_height, str(mesh), mesh_path=mesh)
    # Robot 0 looks around; robot 1 drives at the wall 1.85 m ahead.
    starts = np.array([ROOM_POSES[0], [4.0, 1.0, 0.0]])
    grid = _run(cfgs["grid"], ROOM, starts, [])[0].depth
    obs = _run(cfgs["pybullet"], scene, starts, [[Action.STAY, Action.FORWARD]] * 40)
    for n in range(2):
        med, only_one = _compare_depth(grid[n], obs[0].depth[n])
        assert med < 0.05 and only_one < 0.05
    world = CollisionWorld(ROOM)
    radius = robot_spec(cfgs["pybullet"]).radius
    assert obs[-1].bumped[1]
    assert all(world.clearance(o.poses[1, :2], 1.0) > radius - 0.02 for o in obs)
    assert world.clearance(obs[-1].poses[1, :2], 1.0) < radius + 0.03


@pytest.mark.parametrize("backend", BACKENDS)
def test_forward_moves_6_5_cm_on_average_with_noise(cfgs, backend):
    motion = robot_spec(cfgs[backend]).motion
    assert motion.forward_noise_m > 0 and motion.turn_noise_deg > 0
    scene = make_scene(6.0, 2.0)
    obs = _run(cfgs[backend], scene, np.array([[0.8, 1.0, 0.0]]), [[Action.FORWARD]] * 40, seed=1)
    xy = np.array([o.poses[0, :2] for o in obs])
    steps = np.hypot(*np.diff(xy, axis=0).T)
    assert steps.mean() == pytest.approx(motion.forward_m, abs=0.002)
    assert steps.std() > 0.2 * motion.forward_noise_m  # the noise is on
    assert not any(o.bumped[0] for o in obs)


@pytest.mark.parametrize("backend", BACKENDS)
def test_robot_driven_into_a_wall_stops_at_it(cfgs, backend):
    radius = robot_spec(cfgs[backend]).radius
    tol = 1e-6 if backend == "grid" else 0.01  # PyBullet resolves contacts with a little slack
    scene = make_scene(3.0, 3.0)
    world = CollisionWorld(scene)
    # Head-on and at a grazing angle, towards the wall at x = 3 - 0.15.
    starts = np.array([[2.1, 1.0, 0.0], [2.1, 2.0, 0.5]])
    obs = _run(cfgs[backend], scene, starts, [[Action.FORWARD] * 2] * 30)
    for o in obs:
        for n in range(2):
            assert world.clearance(o.poses[n, :2], 1.0) >= radius - tol
    last = obs[-1]
    assert last.bumped.all()
    assert world.clearance(last.poses[0, :2], 1.0) < radius + 0.02  # stopped at the wall, not before
    assert last.poses[0, 0] == pytest.approx(3.0 - 3 * RES - radius, abs=0.02)


@pytest.mark.parametrize("backend", BACKENDS)
def test_two_robots_driven_into_each_other_never_overlap(cfgs, backend):
    radius = robot_spec(cfgs[backend]).radius
    tol = 1e-6 if backend == "grid" else 0.01
    scene = make_scene(4.0, 2.0)
    starts = np.array([[1.5, 1.0, 0.0], [2.5, 1.05, np.pi]])
    obs = _run(cfgs[backend], scene, starts, [[Action.FORWARD] * 2] * 20)
    gaps = [np.hypot(*(o.poses[0, :2] - o.poses[1, :2])) for o in obs]
    assert min(gaps) >= 2 * radius - tol
    assert gaps[-1] < 2 * radius + 0.05  # they did meet
    assert obs[-1].bumped.any()


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_gives_the_same_trajectory(cfgs, backend):
    rng = np.random.default_rng(0)
    actions = rng.choice([Action.FORWARD, Action.LEFT, Action.RIGHT, Action.STAY], size=(30, 3))
    a = _run(cfgs[backend], ROOM, ROOM_POSES, actions, seed=3)
    b = _run(cfgs[backend], ROOM, ROOM_POSES, actions, seed=3)
    c = _run(cfgs[backend], ROOM, ROOM_POSES, actions, seed=4)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.poses, y.poses)
        np.testing.assert_array_equal(x.depth, y.depth)
        np.testing.assert_array_equal(x.bumped, y.bumped)
    assert not np.allclose(a[-1].poses, c[-1].poses)
    assert [o.step for o in a] == list(range(31))
    # A second episode on the same simulator (scene kept loaded) repeats it too.
    sim = make_simulator(cfgs[backend])
    try:
        for _ in range(2):
            obs = sim.reset(ROOM, ROOM_POSES, 3)
            for act in actions:
                obs = sim.step(act)
            np.testing.assert_array_equal(obs.poses, a[-1].poses)
            np.testing.assert_array_equal(obs.depth, a[-1].depth)
    finally:
        sim.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_left_turns_counter_clockwise_and_right_clockwise(cfgs, backend):
    motion = robot_spec(cfgs[backend]).motion
    start = np.array([[3.0, 2.5, 0.3]])
    left = _run(cfgs[backend], ROOM, start, [[Action.LEFT]] * 3)
    right = _run(cfgs[backend], ROOM, start, [[Action.RIGHT]] * 3)
    stay = _run(cfgs[backend], ROOM, start, [[Action.STAY]] * 3)
    turn = np.deg2rad(motion.turn_deg)
    for k in range(1, 4):
        assert left[k].poses[0, 2] - left[k - 1].poses[0, 2] == pytest.approx(turn, abs=4 * np.deg2rad(motion.turn_noise_deg))
        assert right[k].poses[0, 2] - right[k - 1].poses[0, 2] == pytest.approx(-turn, abs=4 * np.deg2rad(motion.turn_noise_deg))
        np.testing.assert_allclose(left[k].poses[0, :2], start[0, :2], atol=1e-3)  # in place
    np.testing.assert_allclose(stay[-1].poses, start, atol=1e-4)


def test_render_depth_off_gives_no_images(cfgs):
    for b in BACKENDS:
        cfg = compose([f"sim={b}", "sim.render_depth=false"])
        obs = _run(cfg, ROOM, ROOM_POSES, [[Action.FORWARD] * 3])
        assert obs[0].depth is None and obs[1].depth is None


def test_bad_inputs_raise_one_line_errors(cfgs):
    sim = make_simulator(cfgs["grid"])
    with pytest.raises(NcmError, match="start pose 0"):
        sim.reset(ROOM, np.array([[4.0, 2.6, 0.0]]), 0)  # inside the table
    with pytest.raises(NcmError, match="overlap"):
        sim.reset(ROOM, np.array([[1.0, 1.0, 0.0], [1.2, 1.0, 0.0]]), 0)
    with pytest.raises(NcmError, match="reset"):
        sim.step(np.array([Action.FORWARD]))
    sim.reset(ROOM, ROOM_POSES, 0)
    with pytest.raises(NcmError, match="3 actions"):
        sim.step(np.array([Action.FORWARD]))
    with pytest.raises(NcmError, match="actions must be"):
        sim.step(np.array([0, 1, 7]))
    with pytest.raises(NcmError, match="unknown simulator"):
        cfg = compose([])
        cfg.sim.name = "nope"
        make_simulator(cfg)


def test_raycaster_is_exact_against_fine_marching(cfgs):
    robot = robot_spec(cfgs["grid"])
    cam = robot.camera
    heights, origin = padded_heights(ROOM)
    caster = HeightFieldCamera(heights, origin, RES, cam, robot.radius, robot.height)
    xy, theta = ROOM_POSES[:, :2], ROOM_POSES[:, 2]
    fast = caster.render(xy, theta)
    if _march_columns_jit is not None:
        np.testing.assert_allclose(caster.render(xy, theta, compiled=False), fast, atol=1e-4)
    # Brute force: march every pixel's 3D ray in 2 mm steps over the height field.
    f = cam.focal_px
    u = (cam.width / 2 - (np.arange(cam.width) + 0.5)) / f
    v = (cam.height / 2 - (np.arange(cam.height) + 0.5)) / f
    t = np.arange(0.002, cam.far * np.sqrt(2) + 0.1, 0.002)
    for n in range(len(xy)):
        for j in range(0, cam.width, 9):
            alpha = theta[n] + np.arctan(u[j])
            cols = np.floor((xy[n, 0] + t * np.cos(alpha) - origin[0]) / RES).astype(int)
            rows = np.floor((xy[n, 1] + t * np.sin(alpha) - origin[1]) / RES).astype(int)
            inside = (rows >= 0) & (rows < heights.shape[0]) & (cols >= 0) & (cols < heights.shape[1])
            h = np.where(inside, heights[np.clip(rows, 0, heights.shape[0] - 1), np.clip(cols, 0, heights.shape[1] - 1)], -1)
            z_ray = cam.mount_height + (v[:, None] / np.sqrt(1 + u[j] ** 2)) * t[None, :]
            blocked = (z_ray <= h[None, :]) | (z_ray <= 0)
            first = np.where(blocked.any(1), t[np.argmax(blocked, 1)], np.inf) / np.sqrt(1 + u[j] ** 2)
            want = np.where((first >= cam.near) & (first <= cam.far), first, 0.0)
            np.testing.assert_allclose(fast[n, :, j], want, atol=0.003)


def test_extrusion_covers_the_exposed_surface_with_few_faces():
    # One 1 x 0.5 m block of height 0.75 in a free grid: 4 side faces and 1 top when merged.
    heights = np.zeros((40, 40), np.float32)
    heights[10:20, 10:30] = 0.75
    merged = extrude(heights, (0.0, 0.0), RES, tile_m=10.0)
    cells = extrude(heights, (0.0, 0.0), RES, tile_m=10.0, merge=False)
    assert len(merged.quads) == 5 and len(cells.quads) == 200 + 60

    def areas(fs):
        e1 = fs.quads[:, 1] - fs.quads[:, 0]
        e2 = fs.quads[:, 3] - fs.quads[:, 0]
        a = np.linalg.norm(np.cross(e1, e2), axis=1)
        top = np.abs(np.cross(e1, e2)[:, 2]) > 0
        return a[~top].sum(), a[top].sum(), np.cross(e1, e2)

    for fs in (merged, cells):
        side, top, normals = areas(fs)
        assert side == pytest.approx(2 * (1.0 + 0.5) * 0.75)
        assert top == pytest.approx(0.5)
        # Outward winding: every normal points away from the block's centre.
        centre = np.array([1.0, 0.75, 0.375])
        mid = fs.quads.mean(axis=1)
        assert np.all(((mid - centre) * normals).sum(1) > 0)
    # Long faces are cut for the rasteriser; tiles group faces by position.
    cut = extrude(heights, (0.0, 0.0), RES, tile_m=0.5, face_max_m=0.25)
    assert len(cut.quads) > len(merged.quads) and len(np.unique(cut.tile)) > 1


def test_bench_sim_reports_both_backends(cfgs):
    from ncm_cli.sim.bench import bench_sim

    cfg = compose(["robots=3"])
    result = bench_sim(cfg, [ROOM], 5)
    for b in BACKENDS:
        assert result[b]["robot_steps_per_s"] > 0 and result[b]["load_s"] >= 0
        assert set(result[b]["scenes"]) == {ROOM.name}
    with pytest.raises(NcmError):
        bench_sim(cfg, [], 5)
