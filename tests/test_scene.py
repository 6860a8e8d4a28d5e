"""Scene stage: procedural generator, ROS maps, meshes, scene sets, start poses, previews."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import skfmm
from omegaconf import OmegaConf
from PIL import Image
from scipy import ndimage

from ncm_cli.config import compose
from ncm_cli.errors import NcmError
from ncm_cli.scene import (
    explorable_area_m2,
    extrude_to_mesh,
    ground_truth_open,
    load_scene,
    render_preview,
    resolve_scene_set,
    sample_start_poses,
    scene_bin,
    scene_stats,
    size_bin,
)
from ncm_cli.scene.starts import start_gap, start_separation
from ncm_cli.types import FREE, OUTSIDE, WALL

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO.parent / "shared" / "scenes"
IPA = SCENES / "ipa"
WILLOW = SCENES / "willow" / "willow-full.yaml"
BINS = ["small", "middle", "large", "mp3d-small", "mp3d-middle", "mp3d-large"]
EIGHT = np.ones((3, 3), dtype=bool)

needs_maps = pytest.mark.skipif(not IPA.is_dir(), reason="shared real maps not present")


@pytest.fixture(scope="module")
def cfg():
    return compose()


@pytest.fixture
def mesh_cfg(tmp_path):
    return compose([f"scene_loading.mesh_cache_dir={tmp_path / 'cache'}"])


def _one_line_error(fn, *args, match=None):
    with pytest.raises(NcmError, match=match) as info:
        fn(*args)
    assert "\n" not in str(info.value)
    return str(info.value)


# ------------------------------------------------------------------ bins and the generator


def test_size_bin_boundaries():
    assert size_bin(10) == "small" and size_bin(34.99) == "small" and size_bin(35) == "middle"
    assert size_bin(69.9) == "middle" and size_bin(70) == "large" and size_bin(5000) == "large"
    assert size_bin(99, "mp3d") == "mp3d-small" and size_bin(100, "mp3d") == "mp3d-middle"
    assert size_bin(300, "mp3d") == "mp3d-large"
    with pytest.raises(NcmError):
        size_bin(10, "replica")


def test_conf_bin_ranges_lie_in_the_paper_bins(cfg):
    for name, b in cfg.procedural.bins.items():
        family = "mp3d" if name.startswith("mp3d") else "gibson"
        assert b.family == family
        assert size_bin(b.min_m2, family) == name
        assert size_bin(b.max_m2 - 1e-6, family) == name


@pytest.mark.parametrize("bin_name", BINS)
def test_every_bin_generates_in_range_and_deterministic(cfg, bin_name):
    """(How fast: `ncm bench stages`, scene.procedural_load_s.)"""
    lo, hi = cfg.procedural.bins[bin_name].min_m2, cfg.procedural.bins[bin_name].max_m2
    family = "mp3d" if bin_name.startswith("mp3d") else "gibson"
    plans = []
    for seed in range(5):
        scene = load_scene(f"procedural:{bin_name}:{seed}", cfg)
        area = scene.free_area_m2
        assert lo <= area < hi
        assert size_bin(area, family) == bin_name == scene_bin(scene)
        assert scene.source == f"procedural:{bin_name}:{seed}"
        plans.append(scene.occupancy)
    again = load_scene(f"procedural:{bin_name}:3", cfg)
    assert np.array_equal(again.occupancy, plans[3])
    assert not any(np.array_equal(plans[0], p) for p in plans[1:] if p.shape == plans[0].shape)


@pytest.mark.parametrize("spec", ["procedural:small:1", "procedural:large:2", "procedural:mp3d-large:4"])
def test_procedural_scene_is_a_closed_building(cfg, spec):
    scene = load_scene(spec, cfg)
    occ, res = scene.occupancy, scene.geometry.resolution
    free = occ == FREE
    # one free region, sealed by walls: no free cell touches OUTSIDE or the grid edge
    assert ndimage.label(free, structure=EIGHT)[1] == 1
    assert not (ndimage.binary_dilation(free, structure=EIGHT) & (occ == OUTSIDE)).any()
    assert not free[[0, -1], :].any() and not free[:, [0, -1]].any()
    # a robot body (radius 0.18 m) can drive to every part of it
    drivable = ndimage.distance_transform_edt(free) * res - res / 2 >= 0.18
    assert ndimage.label(drivable, structure=EIGHT)[1] == 1
    # heights: walls full height, furniture lower, free 0
    heights = scene.heights
    assert np.all(heights[free] == 0)
    wall_levels = set(np.unique(heights[occ == WALL]).round(3))
    assert wall_levels <= {scene.wall_height, cfg.procedural.furniture_height_m}
    assert np.all(heights[occ == OUTSIDE] == scene.wall_height)


def _strips(occ, k):
    """(rows, cols) bool masks for vertical wall strips k cells thick starting at each column:
    ``stretch`` = k WALL cells with FREE left and right, ``gap`` = k FREE cells."""
    free = occ == FREE
    wall = occ == WALL
    h, w = occ.shape
    stretch = np.zeros((h, w), dtype=bool)
    gap = np.zeros((h, w), dtype=bool)
    for c in range(1, w - k):
        stretch[:, c] = wall[:, c : c + k].all(axis=1) & free[:, c - 1] & free[:, c + k]
        gap[:, c] = free[:, c : c + k].all(axis=1)
    return stretch, gap


def _door_runs(occ, t):
    """Lengths of free runs through a wall, bounded on both ends by wall with rooms on both sides."""
    stretch, gap = _strips(occ, t)
    runs = []
    for c in range(occ.shape[1]):
        r = 0
        col_s, col_g = stretch[:, c], gap[:, c]
        while r < occ.shape[0]:
            if col_g[r] and r > 0 and col_s[r - 1]:
                end = r
                while end < occ.shape[0] and col_g[end]:
                    end += 1
                if end < occ.shape[0] and col_s[end]:
                    runs.append(end - r)
                r = end
            else:
                r += 1
    return runs


@pytest.mark.parametrize("spec", ["procedural:mp3d-middle:1", "procedural:large:4"])
def test_walls_are_thin_and_doors_are_door_wide(cfg, spec):
    scene = load_scene(spec, cfg)
    occ, res = scene.occupancy, scene.geometry.resolution
    t = round(cfg.procedural.wall_thickness_m / res)
    door = round(cfg.procedural.door_width_m / res)
    runs = []
    for grid in (occ, occ.T):
        assert _strips(grid, t)[0].sum() > 0  # interior walls are exactly t cells thick ...
        for thinner in range(1, t):
            assert not _strips(grid, thinner)[0].any()  # ... never thinner
        runs += _door_runs(grid, t)
    assert len(runs) >= 3 and set(runs) == {door}


def test_furniture_switch(cfg):
    with_f = load_scene("procedural:large:0", cfg)
    no_cfg = compose(["procedural.furniture=false"])
    without = load_scene("procedural:large:0", no_cfg)
    low = cfg.procedural.furniture_height_m
    assert (with_f.heights == low).any()
    assert not (without.heights == low).any()


@pytest.mark.parametrize(
    "spec, match",
    [
        ("procedural:huge:0", "valid bins: small, middle, large, mp3d-small"),
        ("procedural:small:x", "bad seed"),
        ("procedural:small:-1", "bad seed"),
        ("procedural:small", "procedural:<bin>:<seed>"),
        ("castle.xyz", "unknown scene"),
    ],
)
def test_bad_scene_specs(cfg, spec, match):
    _one_line_error(load_scene, spec, cfg, match=match)


# ------------------------------------------------------------------ ROS map_server maps


@needs_maps
def test_ros_maps_load_with_orientation(cfg):
    """(How fast office_g loads: `ncm bench stages`, scene.rosmap_load_s.)"""
    for yaml_path in sorted(IPA.glob("*.yaml")):
        scene = load_scene(str(yaml_path), cfg)
        img = Image.open(yaml_path.with_suffix(".png"))
        assert scene.occupancy.shape == (img.height, img.width)
        assert scene.geometry.resolution == 0.05
        assert explorable_area_m2(scene) > 250 and scene_bin(scene) == "large"
    office = load_scene(str(IPA / "office_g.yaml"), cfg)
    assert 2700 < explorable_area_m2(office) < 3000


@needs_maps
def test_ros_map_flip_and_origin(cfg, tmp_path):
    image = IPA / "lab_ipa.png"
    (tmp_path / "shifted.yaml").write_text(
        f"image: {image}\nresolution: 0.05\norigin: [-3.5, 2.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.1\n"
    )
    scene = load_scene(str(tmp_path / "shifted.yaml"), cfg)
    assert scene.geometry.origin == (-3.5, 2.0)
    pixels = np.asarray(Image.open(image).convert("L"))
    p = (255.0 - pixels) / 255.0
    expected = np.full(p.shape, OUTSIDE)
    expected[p > 0.65] = WALL
    expected[p < 0.1] = FREE
    expected = expected[::-1]  # image row 0 is the top = the highest y
    inner = (slice(1, -1), slice(1, -1))  # the border ring is forced to OUTSIDE
    # identical except the free cells that seal corner-only wall contacts (seal_diagonal_gaps)
    diff = scene.occupancy[inner] != expected[inner]
    assert np.all(expected[inner][diff] == FREE) and np.all(scene.occupancy[inner][diff] == WALL)
    assert diff.sum() < 0.05 * (expected == WALL).sum()
    # a wall pixel in the image is a wall at the right world position
    i, j = np.argwhere(p > 0.65)[0]
    x = -3.5 + (j + 0.5) * 0.05
    y = 2.0 + (pixels.shape[0] - 1 - i + 0.5) * 0.05
    r, c = scene.geometry.world_to_cell(np.array([x, y]))
    assert scene.occupancy[r, c] == WALL

    negated = tmp_path / "negated.yaml"
    negated.write_text(f"image: {image}\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 1\n"
                       "occupied_thresh: 0.65\nfree_thresh: 0.1\n")
    inv = load_scene(str(negated), cfg)
    # negation swaps walls and free space (up to the cells that seal corner-only contacts)
    swapped = (inv.occupancy[inner] == WALL) != (scene.occupancy[inner] == FREE)
    assert swapped.mean() < 0.01


@needs_maps
def test_willow_streaks_belong_to_the_ground_truth(cfg):
    scene = load_scene(str(WILLOW), cfg)
    assert scene.geometry.resolution == 0.1 and scene.occupancy.shape == (587, 540)
    assert not scene.free[[0, -1], :].any() and not scene.free[:, [0, -1]].any()
    poses = sample_start_poses(scene, 3, np.random.default_rng(0), cfg)
    _check_starts(scene, poses, cfg)
    gt = ground_truth_open(scene, poses)
    labels = ndimage.label(scene.free, structure=EIGHT)[0]
    start_label = labels[tuple(scene.geometry.world_to_cell(poses[0, :2]))]
    assert np.array_equal(gt, labels == start_label)
    # laser streaks run out through the glass to the image border and stay connected
    ring = np.zeros_like(gt)
    ring[1:4, :] = ring[-4:-1, :] = ring[:, 1:4] = ring[:, -4:-1] = True
    assert (gt & ring).sum() > 20
    assert 1200 < gt.sum() * 0.01 < 1500


def _write_map(folder: Path, pixels: np.ndarray, text: str | None = None) -> Path:
    Image.fromarray(pixels.astype(np.uint8)).save(folder / "m.png")
    path = folder / "m.yaml"
    path.write_text(text or "image: m.png\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
                    "occupied_thresh: 0.65\nfree_thresh: 0.1\n")
    return path


def test_ros_map_errors(cfg, tmp_path):
    _one_line_error(load_scene, str(tmp_path / "nowhere.yaml"), cfg, match="not found")
    room = np.zeros((40, 50))
    room[5:35, 5:45] = 255
    ok = _write_map(tmp_path, room)
    assert load_scene(str(ok), cfg).free.sum() > 0
    (tmp_path / "noimg.yaml").write_text("image: missing.png\nresolution: 0.05\n")
    _one_line_error(load_scene, str(tmp_path / "noimg.yaml"), cfg, match="image not found")
    (tmp_path / "junk.png").write_bytes(b"\x89PNG not really an image")
    (tmp_path / "junk.yaml").write_text("image: junk.png\nresolution: 0.05\n")
    _one_line_error(load_scene, str(tmp_path / "junk.yaml"), cfg, match="cannot read map image")
    (tmp_path / "nores.yaml").write_text("image: m.png\norigin: [0, 0, 0]\n")
    _one_line_error(load_scene, str(tmp_path / "nores.yaml"), cfg, match="resolution")
    (tmp_path / "list.yaml").write_text("- a\n- b\n")
    _one_line_error(load_scene, str(tmp_path / "list.yaml"), cfg)
    (tmp_path / "broken.yaml").write_text("image: [unclosed\n")
    _one_line_error(load_scene, str(tmp_path / "broken.yaml"), cfg, match="cannot parse")
    black = tmp_path / "black"
    black.mkdir()
    _one_line_error(load_scene, str(_write_map(black, np.zeros((30, 30)))), cfg, match="no free space")


# ------------------------------------------------------------------ start poses and ground truth


def _free_geodesic(scene, cell):
    phi = np.ones(scene.free.shape)
    phi[tuple(cell)] = -1
    d = skfmm.distance(np.ma.MaskedArray(phi, ~scene.free), dx=scene.geometry.resolution)
    return np.ma.filled(d, np.inf) + scene.geometry.resolution / 2


def _check_starts(scene, poses, cfg):
    sl = cfg.scene_loading
    res = scene.geometry.resolution
    n = len(poses)
    assert poses.shape == (n, 3)
    assert np.all((poses[:, 2] >= -np.pi) & (poses[:, 2] < np.pi))
    cells = scene.geometry.world_to_cell(poses[:, :2])
    assert scene.free[cells[:, 0], cells[:, 1]].all()
    room = ndimage.distance_transform_edt(scene.free) * res - res / 2
    assert np.all(room[cells[:, 0], cells[:, 1]] >= sl.start_clearance_m - 1e-9)
    gap = start_gap(sl, cfg.robot.radius, n)
    sep = start_separation(sl, n, gap)
    apart = np.hypot(*(poses[:, None, :2] - poses[None, :, :2]).transpose(2, 0, 1))
    assert np.all(apart[~np.eye(n, dtype=bool)] >= gap - 1e-9)
    # Geodesics from a handful of robots: with 100 robots a field per robot takes too long.
    for i in np.linspace(0, n - 1, min(n, 9)).astype(int):
        geo = _free_geodesic(scene, cells[i])
        assert np.all(geo[cells[:, 0], cells[:, 1]] < sep)


def test_the_start_separation_scales_with_the_team_and_an_explicit_value_wins(cfg):
    sl, gap = cfg.scene_loading, 2 * cfg.robot.radius + cfg.scene_loading.start_margin_m
    assert sl.start_separation_m is None
    assert start_separation(sl, 3, gap) == start_separation(sl, 17, gap) == sl.start_separation_min_m == 3.0
    assert start_separation(sl, 18, gap) > 3.0
    assert 7.0 < start_separation(sl, 100, gap) < 7.5
    explicit = OmegaConf.merge(sl, {"start_separation_m": 4.0})
    assert start_separation(explicit, 100, gap) == 4.0
    with pytest.raises(NcmError, match="start_separation_m must be > 0"):
        start_separation(OmegaConf.merge(sl, {"start_separation_m": 0.0}), 3, gap)


def test_a_hundred_robots_start_as_a_compact_cluster_on_an_mp3d_large_scene(cfg):
    scene = load_scene("procedural:mp3d-large:0", cfg)
    poses = sample_start_poses(scene, 100, np.random.default_rng(0), cfg)
    _check_starts(scene, poses, cfg)
    spread = np.hypot(*(poses[:, :2] - poses[:, :2].mean(axis=0)).T).max()
    assert spread < start_separation(cfg.scene_loading, 100, start_gap(cfg.scene_loading, cfg.robot.radius, 100))


def test_large_teams_start_outside_each_others_avoidance_margins(cfg):
    sl, radius = cfg.scene_loading, cfg.robot.radius
    assert start_gap(sl, radius, 3) == start_gap(sl, radius, 19) == pytest.approx(2 * radius + sl.start_margin_m)
    big = start_gap(sl, radius, 20)
    assert big == pytest.approx(2 * radius + sl.start_team_margin_m) == start_gap(sl, radius, 100)
    # A teammate blocks radius + local_avoid_margin_m, grown by the local planner's radius + extra margin.
    p = cfg.planner
    assert big > radius + p.local_avoid_margin_m + radius + p.local_inflate_extra_m
    assert start_gap(OmegaConf.merge(sl, {"start_team_min_robots": 0}), radius, 100) == start_gap(sl, radius, 3)


@pytest.mark.parametrize("spec, n", [("procedural:middle:0", 3), ("procedural:mp3d-large:2", 9), ("procedural:small:4", 9)])
def test_start_poses_are_close_clear_and_apart(cfg, spec, n):
    scene = load_scene(spec, cfg)
    poses = sample_start_poses(scene, n, np.random.default_rng(7), cfg)
    _check_starts(scene, poses, cfg)
    again = sample_start_poses(scene, n, np.random.default_rng(7), cfg)
    other = sample_start_poses(scene, n, np.random.default_rng(8), cfg)
    assert np.array_equal(poses, again) and not np.allclose(poses, other)
    gt = ground_truth_open(scene, poses)
    assert np.array_equal(gt, scene.free)  # a generated building is one region


@needs_maps
def test_start_poses_on_a_real_map(cfg):
    scene = load_scene(str(IPA / "lab_d_scan_furnitures.yaml"), cfg)
    for seed in range(3):
        _check_starts(scene, sample_start_poses(scene, 4, np.random.default_rng(seed), cfg), cfg)


def test_too_many_robots(cfg, monkeypatch):
    """Giving up is bounded by work, not by a clock (how long it takes: `ncm bench stages`,
    scene.too_many_robots_s): a placement that cannot succeed tries ``start_attempts`` clusters,
    and a team the area cannot hold is refused before any."""
    from ncm_cli.scene import starts

    placed = []
    place = starts._place
    monkeypatch.setattr(starts, "_place", lambda *a, **k: placed.append(a[2]) or place(*a, **k))
    scene = load_scene("procedural:small:0", cfg)
    # 50 fit since the separation scales with the team; 80 do not (the placement tries and fails),
    # and 100 and 500 cannot by area alone (refused before any attempt).
    assert len(sample_start_poses(scene, 50, np.random.default_rng(0), cfg)) == 50
    placed.clear()
    _one_line_error(sample_start_poses, scene, 80, np.random.default_rng(0), cfg, match="at most .* fit with")
    assert placed == [80] * int(cfg.scene_loading.start_attempts)
    placed.clear()
    _one_line_error(sample_start_poses, scene, 100, np.random.default_rng(0), cfg, match="cannot place 100 robots")
    _one_line_error(sample_start_poses, scene, 500, np.random.default_rng(0), cfg, match="holds at most")
    assert placed == []
    _one_line_error(sample_start_poses, scene, 0, np.random.default_rng(0), cfg)


def test_ground_truth_is_the_start_region(cfg, tmp_path):
    rooms = np.zeros((60, 100))
    rooms[5:55, 5:45] = 255  # two rooms with no door between them
    rooms[5:55, 55:95] = 255
    scene = load_scene(str(_write_map(tmp_path, rooms)), cfg)
    poses = sample_start_poses(scene, 2, np.random.default_rng(1), cfg)
    gt = ground_truth_open(scene, poses)
    assert 0 < gt.sum() < scene.free.sum()
    labels = ndimage.label(scene.free, structure=EIGHT)[0]
    c = scene.geometry.world_to_cell(poses[:, :2])
    assert len(set(labels[c[:, 0], c[:, 1]])) == 1  # starts in one room, within 3 m of each other
    assert np.array_equal(gt, labels == labels[c[0, 0], c[0, 1]])


# ------------------------------------------------------------------ meshes


def _same_grid(a, b):
    """b's occupancy/heights compared on a's grid (b is a crop of the same world grid)."""
    res = a.geometry.resolution
    dr = int(round((b.geometry.origin[1] - a.geometry.origin[1]) / res))
    dc = int(round((b.geometry.origin[0] - a.geometry.origin[0]) / res))
    h, w = b.occupancy.shape
    return a.occupancy[dr : dr + h, dc : dc + w], a.heights[dr : dr + h, dc : dc + w]


@pytest.mark.parametrize("spec", ["procedural:middle:1", "procedural:mp3d-middle:0"])
def test_extruded_plan_loads_back(mesh_cfg, tmp_path, spec):
    plan = load_scene(spec, mesh_cfg)
    obj = extrude_to_mesh(plan, tmp_path / "plan.obj")
    scene = load_scene(str(obj), mesh_cfg)
    occ, heights = _same_grid(plan, scene)
    assert np.array_equal(occ == FREE, scene.occupancy == FREE)
    walls = scene.occupancy == WALL
    assert np.array_equal(occ[walls], np.full(walls.sum(), WALL))
    assert np.allclose(heights[walls], scene.heights[walls])
    assert scene.mesh_path == obj.resolve()  # z-up with its floor at 0: used as it is


def test_y_up_glb_and_ply(mesh_cfg, tmp_path):
    import trimesh

    plan = load_scene("procedural:small:2", mesh_cfg)
    obj = extrude_to_mesh(plan, tmp_path / "plan.obj")
    mesh = trimesh.load(str(obj), force="mesh", process=False)
    mesh.export(str(tmp_path / "plan.ply"))
    ply = load_scene(str(tmp_path / "plan.ply"), mesh_cfg)
    assert ply.free.sum() == plan.free.sum()
    assert ply.mesh_path.suffix == ".obj" and ply.mesh_path.parent == tmp_path / "cache"

    y_up = mesh.copy()
    v = y_up.vertices.copy()
    y_up.vertices = np.column_stack([v[:, 0], v[:, 2] + 1.25, -v[:, 1]])  # z-up -> y-up, floor at 1.25
    y_up.export(str(tmp_path / "plan.glb"))
    cfg_y = compose([f"scene_loading.mesh_cache_dir={tmp_path / 'cache'}", "scene_loading.mesh_up_axis=y"])
    glb = load_scene(str(tmp_path / "plan.glb"), cfg_y)
    assert glb.free.sum() == plan.free.sum()
    occ, _ = _same_grid(plan, glb)
    assert np.array_equal(occ == FREE, glb.occupancy == FREE)
    copy = trimesh.load(str(glb.mesh_path), force="mesh", process=False)
    assert abs(copy.bounds[0, 2]) < 1e-6 and abs(copy.bounds[1, 2] - plan.wall_height) < 1e-6
    _one_line_error(compose, ["scene_loading.mesh_up_axis=x"], match="mesh_up_axis='x' is not valid")  # the schema
    bad_axis = compose([f"scene_loading.mesh_cache_dir={tmp_path / 'cache'}"])
    bad_axis.scene_loading.mesh_up_axis = "x"  # built in code, past the schema: the loader's own check
    _one_line_error(load_scene, str(tmp_path / "plan.glb"), bad_axis, match="z or y")


def test_samurai_monastery(tmp_path):
    pybullet_data = pytest.importorskip("pybullet_data")
    path = Path(pybullet_data.getDataPath()) / "samurai_monastry.obj"
    cfg_y = compose([f"scene_loading.mesh_cache_dir={tmp_path}", "scene_loading.mesh_up_axis=y"])
    scene = load_scene(str(path), cfg_y)
    assert explorable_area_m2(scene) > 100
    assert scene.mesh_path is not None and scene.mesh_path.is_file() and scene.mesh_path.suffix == ".obj"
    poses = sample_start_poses(scene, 3, np.random.default_rng(0), cfg_y)
    _check_starts(scene, poses, cfg_y)
    assert ground_truth_open(scene, poses).sum() > 0


def test_mesh_errors(mesh_cfg, tmp_path):
    _one_line_error(load_scene, str(tmp_path / "gone.obj"), mesh_cfg, match="not found")
    (tmp_path / "junk.glb").write_bytes(b"glTF\x02\x00\x00\x00garbage")
    _one_line_error(load_scene, str(tmp_path / "junk.glb"), mesh_cfg, match="cannot read mesh")
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    _one_line_error(load_scene, str(tmp_path / "flat.obj"), mesh_cfg)


# ------------------------------------------------------------------ scene sets


def test_procedural_sets():
    assert resolve_scene_set("procedural:small,middle:0-4") == [
        f"procedural:{b}:{s}" for b in ("small", "middle") for s in range(5)
    ]
    assert resolve_scene_set("procedural:large:1,5,9") == ["procedural:large:1", "procedural:large:5", "procedural:large:9"]
    for bad, match in [("procedural:tiny:0", "valid bins"), ("procedural:small:4-2", "below"),
                       ("procedural:small:a-b", "bad seeds"), ("procedural:small", "procedural:<bins>:<seeds>")]:
        _one_line_error(resolve_scene_set, bad, match=match)


@needs_maps
def test_file_sets(tmp_path):
    maps = resolve_scene_set(str(IPA))
    assert len(maps) == 40 and all(m.endswith(".yaml") for m in maps) and maps == sorted(maps)
    assert resolve_scene_set(str(IPA / "office_*_furnitures.yaml")) == sorted(str(p) for p in IPA.glob("office_*_furnitures.yaml"))
    # A bracket glob reaches the scene loader as a path through the Hydra override too.
    bracket = compose([f"scenes={IPA}/office_[gi].yaml"]).scenes
    assert resolve_scene_set(bracket) == [str(IPA / "office_g.yaml"), str(IPA / "office_i.yaml")]
    mixed = resolve_scene_set(f"{IPA / 'lab_ipa.yaml'},{WILLOW},procedural:small:0,{IPA / 'lab_ipa.yaml'}")
    assert mixed == [str(IPA / "lab_ipa.yaml"), str(WILLOW), "procedural:small:0"]

    (tmp_path / "notes.yaml").write_text("title: not a map\n")
    (tmp_path / "a.obj").write_text("v 0 0 0\n")
    (tmp_path / "b.txt").write_text("x")
    _write_map(tmp_path, np.full((10, 10), 255))
    assert resolve_scene_set(str(tmp_path)) == [str(tmp_path / "a.obj"), str(tmp_path / "m.yaml")]
    empty = tmp_path / "empty"
    empty.mkdir()
    _one_line_error(resolve_scene_set, str(empty), match="empty")
    _one_line_error(resolve_scene_set, str(tmp_path / "*.pgm"), match="empty")
    _one_line_error(resolve_scene_set, str(tmp_path / "missing.yaml"), match="not found")
    _one_line_error(resolve_scene_set, "", match="empty")


# ------------------------------------------------------------------ preview and stats


def test_preview_and_stats(cfg, tmp_path):
    scene = load_scene("procedural:large:3", cfg)
    poses = sample_start_poses(scene, 3, np.random.default_rng(0), cfg)
    out = render_preview(scene, poses, tmp_path / "sub" / "preview.png")
    with Image.open(out) as im:
        assert im.format == "PNG" and min(im.size) > 200
        rgb = np.asarray(im.convert("RGB")).astype(int)
    # the robot discs are drawn in their colours
    assert (np.abs(rgb - [214, 39, 40]).sum(axis=2) < 30).sum() > 10
    stats = scene_stats(scene)
    assert stats["name"] == "procedural-large-3" and stats["source"] == "procedural:large:3"
    assert stats["size_bin"] == "large" and 70 <= stats["free_area_m2"] < 150
    assert stats["grid_shape"] == list(scene.occupancy.shape) and stats["resolution"] == 0.05
    w, h = scene.geometry.extent
    assert stats["width_m"] == pytest.approx(w, abs=1e-3) and stats["height_m"] == pytest.approx(h, abs=1e-3)


def test_drawn_staircase_walls_have_no_corner_gaps():
    from ncm_cli.scene._common import seal_diagonal_gaps
    from ncm_cli.types import FREE, WALL

    occ = np.full((6, 6), FREE, dtype=np.uint8)
    for i in range(6):
        occ[i, i] = WALL  # a one-pixel diagonal wall: corner contacts only
    assert seal_diagonal_gaps(occ, WALL) > 0
    solid = occ != FREE
    gaps = (solid[:-1, :-1] & solid[1:, 1:] & ~solid[:-1, 1:] & ~solid[1:, :-1]) | (
        solid[:-1, 1:] & solid[1:, :-1] & ~solid[:-1, :-1] & ~solid[1:, 1:]
    )
    assert not gaps.any()
    # the two sides of the wall are no longer 4- or 8-connected through it
    from scipy import ndimage

    labels, count = ndimage.label(~solid, structure=np.ones((3, 3)))
    assert count == 2


def test_real_maps_load_without_corner_gaps():
    from ncm_cli.types import FREE

    scene = load_scene(str(SCENES / "ipa" / "lab_ipa.yaml"), compose([]))
    solid = scene.occupancy != FREE
    gaps = (solid[:-1, :-1] & solid[1:, 1:] & ~solid[:-1, 1:] & ~solid[1:, :-1]) | (
        solid[:-1, 1:] & solid[1:, :-1] & ~solid[:-1, :-1] & ~solid[1:, 1:]
    )
    assert not gaps.any()
