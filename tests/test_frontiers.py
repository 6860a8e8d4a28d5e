"""Frontier cells and pooled nodes on hand-built maps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from ncm_cli.frontiers import extract_frontiers, frontier_mask, is_frontier
from ncm_cli.types import GridGeometry, OccupancyMap

REPO = Path(__file__).resolve().parents[1]
CFG = OmegaConf.load(REPO / "conf" / "frontiers" / "default.yaml")


def half_explored_room(size=100, explored_cols=50, res=0.1):
    """A walled square room whose left part is mapped; the right part is unknown."""
    geom = GridGeometry(shape=(size + 20, size + 20), resolution=res, origin=(0.0, 0.0))
    walls = np.zeros(geom.shape, bool)
    o = 10  # the room sits inside a margin of unknown space
    walls[o, o : o + size] = walls[o + size - 1, o : o + size] = True
    walls[o : o + size, o] = walls[o : o + size, o + size - 1] = True
    explored = np.zeros(geom.shape, bool)
    explored[o : o + size, o : o + explored_cols] = True
    return OccupancyMap(geom, explored, walls & explored), o


def test_half_explored_room_frontier_and_nodes():
    occ, o = half_explored_room()
    fs = extract_frontiers(occ, CFG)
    edge_col = o + 49
    # The frontier is exactly the last explored column, minus the cells within 2 of the walls.
    clear = int(CFG.obstacle_clearance_cells)
    expected_rows = np.arange(o + 1 + clear, o + 99 - clear)
    assert set(map(tuple, fs.cells.tolist())) == {(r, edge_col) for r in expected_rows}
    # 4-cell pools aligned to the map: rows o+3 .. o+96 = 13 .. 106 -> pools 3 .. 26.
    k = int(round(CFG.node_m / occ.geometry.resolution))
    pools = np.unique(expected_rows // k)
    assert len(fs.nodes) == len(pools) == 24
    assert fs.node_sizes.sum() == len(expected_rows)
    sizes = dict(zip((fs.nodes[:, 0] // k).tolist(), fs.node_sizes.tolist()))
    assert sizes[13 // k] == 3 and sizes[106 // k] == 3 and sizes[50 // k] == 4
    # Representatives are frontier cells of their own pool, nearest to the members' centroid.
    assert np.all(fs.nodes[:, 1] == edge_col)
    for node in fs.nodes:
        members = expected_rows[expected_rows // k == node[0] // k]
        assert abs(node[0] - members.mean()) <= 0.5 + 1e-9
    assert is_frontier(occ, fs.nodes, CFG).all()


def test_closing_ignores_unknown_specks_and_obstacle_clearance():
    occ, o = half_explored_room()
    speck = (o + 50, o + 20)
    occ.explored[speck] = False  # one cell between rays never seen
    occ.explored[o + 30 : o + 32, o + 30] = False
    occ.occupied[o + 70, o + 47] = True  # a chair leg near the frontier
    occ.explored[o + 70, o + 47] = True
    fs = extract_frontiers(occ, CFG)
    assert not (fs.cells[:, 1] < o + 40).any()  # nothing around the specks
    near = np.hypot(fs.cells[:, 0] - (o + 70), fs.cells[:, 1] - (o + 47)) <= CFG.obstacle_clearance_cells
    assert not near.any()
    assert ((fs.cells[:, 0] == o + 80) & (fs.cells[:, 1] == o + 49)).any()
    # A real opening (3 cells wide) in the explored area is a frontier again.
    occ.explored[o + 50 : o + 53, o + 20 : o + 23] = False
    fs = extract_frontiers(occ, CFG)
    assert (fs.cells[:, 1] < o + 40).sum() >= 8


def test_map_border_is_not_a_frontier_and_empty_map():
    geom = GridGeometry(shape=(40, 60), resolution=0.1, origin=(0.0, 0.0))
    explored = np.zeros(geom.shape, bool)
    explored[:, :30] = True  # touches the top, bottom and left borders
    occ = OccupancyMap(geom, explored, np.zeros(geom.shape, bool))
    fs = extract_frontiers(occ, CFG)
    assert set(fs.cells[:, 1].tolist()) == {29}
    assert len(fs.cells) == 40
    empty = extract_frontiers(OccupancyMap(geom, np.zeros(geom.shape, bool), np.zeros(geom.shape, bool)), CFG)
    assert empty.empty and empty.cells.shape == (0, 2) and empty.node_sizes.shape == (0,)
    full = extract_frontiers(OccupancyMap(geom, np.ones(geom.shape, bool), np.zeros(geom.shape, bool)), CFG)
    assert full.empty


def test_is_frontier_matches_extract_on_random_maps():
    rng = np.random.default_rng(3)
    geom = GridGeometry(shape=(70, 90), resolution=0.1, origin=(-3.0, 2.0))
    for trial in range(5):
        explored = np.zeros(geom.shape, bool)
        for _ in range(12):  # union of random rectangles, some touching the border
            r, c = rng.integers(0, 60), rng.integers(0, 80)
            explored[r : r + rng.integers(3, 25), c : c + rng.integers(3, 25)] = True
        occupied = explored & (rng.random(geom.shape) < 0.03)
        occ = OccupancyMap(geom, explored, occupied)
        mask = frontier_mask(occ, CFG)
        assert mask.any()
        cells = np.argwhere(np.ones(geom.shape, bool))
        np.testing.assert_array_equal(is_frontier(occ, cells, CFG), mask.ravel())
        # With a radius: any frontier cell within it.
        probe = cells[rng.choice(len(cells), 300, replace=False)]
        near = is_frontier(occ, probe, CFG, radius_cells=2)
        fr = np.argwhere(mask)
        d = np.hypot(*(probe[:, None, :] - fr[None, :, :]).transpose(2, 0, 1)).min(axis=1)
        np.testing.assert_array_equal(near, d <= 2 + 1e-9)
    assert not is_frontier(occ, np.array([[-1, 5], [70, 0]]), CFG).any()


def _reference_frontier_mask(occ, cfg):
    """The frontier rule of ncm_cli/frontiers/extract.py written with scipy's morphology on the
    whole map (no crop): close the explored mask (outside the map counts as explored), keep the
    closed cells 4-adjacent to a not-closed one that are open, drop those near obstacles."""
    from scipy import ndimage

    pad = 4
    e = np.pad(occ.explored, pad, constant_values=True)
    box = np.ones((3, 3), bool)
    closed = ndimage.binary_erosion(ndimage.binary_dilation(e, box), box, border_value=1)
    cross = ndimage.generate_binary_structure(2, 1)
    boundary = (closed & ~ndimage.binary_erosion(closed, cross, border_value=1))[pad:-pad, pad:-pad]
    k = int(cfg.obstacle_clearance_cells)
    yy, xx = np.mgrid[-k : k + 1, -k : k + 1]
    near = ndimage.binary_dilation(occ.occupied, yy**2 + xx**2 <= k * k)
    return boundary & occ.explored & ~occ.occupied & ~near


def test_600x600_map_matches_a_whole_map_reference():
    """The map of `ncm bench stages` (its speed target lives there): the cropped extraction
    gives the cells of a plain whole-map reference, every pool one node among its own cells,
    the same answer on every call, and ``is_frontier`` agrees on the nodes and on probes."""
    rng = np.random.default_rng(0)
    geom = GridGeometry(shape=(600, 600), resolution=0.1, origin=(0.0, 0.0))
    yy, xx = np.mgrid[0:600, 0:600]
    explored = ((yy - 300) ** 2 + (xx - 300) ** 2 < 250**2) & (rng.random(geom.shape) < 0.995)
    explored &= ~((yy % 60 < 8) & (xx % 70 < 10))  # unknown pockets: lots of frontier
    occupied = explored & ((yy % 50 == 0) | (xx % 50 == 0)) & (xx % 50 > 10)
    occ = OccupancyMap(geom, explored, occupied)
    fs = extract_frontiers(occ, CFG)
    want = _reference_frontier_mask(occ, CFG)
    assert len(fs.cells) > 1000
    np.testing.assert_array_equal(fs.cells, np.argwhere(want))
    k = int(round(CFG.node_m / geom.resolution))
    pools = np.unique(fs.cells // k, axis=0)
    assert len(fs.nodes) == len(pools) and fs.node_sizes.sum() == len(fs.cells)
    assert want[fs.nodes[:, 0], fs.nodes[:, 1]].all()
    again = extract_frontiers(occ, CFG)
    for a, b in ((fs.cells, again.cells), (fs.nodes, again.nodes), (fs.node_sizes, again.node_sizes)):
        np.testing.assert_array_equal(a, b)
    assert is_frontier(occ, fs.nodes[:9], CFG).all()
    probe = np.stack([rng.integers(0, 600, 500), rng.integers(0, 600, 500)], axis=1)
    np.testing.assert_array_equal(is_frontier(occ, probe, CFG), want[probe[:, 0], probe[:, 1]])


def slot_room(res=0.1):
    """A mapped room (robot inside) with a slot 30 cm wide in its right wall, looked into but
    never seen to its end (too deep to see into from where a robot can stand), and a stretch of the top wall never seen. The optimistic geodesic
    reaches the slot's end from the outside, through unseen space; a robot never could."""
    geom = GridGeometry(shape=(90, 90), resolution=res, origin=(0.0, 0.0))
    occupied = np.zeros(geom.shape, bool)
    explored = np.zeros(geom.shape, bool)
    top, bottom, left, right = 10, 60, 10, 50
    explored[top : bottom + 1, left : right + 1] = True
    occupied[[top, bottom], left : right + 1] = True
    occupied[top : bottom + 1, [left, right]] = True
    depth = 8  # the slot: rows 30-32, 80 cm deep, walled below ...
    occupied[30:33, right] = False
    explored[30:33, right : right + depth] = True
    occupied[33:41, right : right + depth] = explored[33:41, right : right + depth] = True
    slot_end = (30, right + depth - 1)  # ... open at its end, next to unseen cells above and beyond
    explored[top - 1 : top + 1, 20:30] = occupied[top, 20:30] = False  # top wall never seen
    speck = (40, 30)  # one cell between rays: must not block anything
    explored[speck] = False
    return OccupancyMap(geom, explored, occupied & explored), slot_end


def test_frontiers_reachable_only_through_unseen_space_are_dropped():
    from ncm_cli.config import compose
    from ncm_cli.episode.loop import _reachable_frontiers
    from ncm_cli.geodesic import GeodesicOracle, GeodesicSettings

    occ, slot_end = slot_room()
    robot = np.array([[45, 30]])
    cfg = compose(["sim=grid"])
    settings = GeodesicSettings.from_cfg(cfg.geodesic)
    oracle = GeodesicOracle(occ, settings)
    top_gap = (11, 25)  # the mapped cell below the unseen stretch of wall: a real frontier
    assert np.isfinite(oracle.distances(robot[0], np.array([slot_end, top_gap]))).all()
    known = oracle.reachable_through_known(robot, np.array([slot_end, top_gap, (41, 30)]), cfg.episode.goal_reached_m)
    assert known.tolist() == [False, True, True]  # the speck at (40, 30) blocks nothing

    fs = extract_frontiers(occ, CFG)
    in_slot = np.hypot(*(fs.cells - np.array(slot_end)).T) < 2
    assert in_slot.any(), "the slot's end is a frontier cell"
    excluded = np.zeros((0, 2), np.int64)
    optimistic, _ = _reachable_frontiers(
        occ, robot, compose(["sim=grid", "episode.frontier_reachability=optimistic"]), settings, excluded
    )
    kept, _ = _reachable_frontiers(occ, robot, cfg, settings, excluded)
    def near_slot(cells):
        return bool((np.hypot(*(cells - np.array(slot_end)).T) < 2).any())
    assert near_slot(optimistic.cells) and near_slot(optimistic.nodes)
    assert not near_slot(kept.cells) and not near_slot(kept.nodes)
    assert (np.abs(kept.nodes - np.array(top_gap)).max(axis=1) <= 3).any()

    # Once the top wall and the slot's mouth (which a robot can look into) are seen, only the
    # slot's end is left: the known rule calls the map complete.
    occ.explored[top_gap[0] - 2 : top_gap[0], 20:30] = True
    occ.occupied[top_gap[0] - 1, 20:30] = True
    occ.explored[29, 50:55] = occ.occupied[29, 50:55] = True
    assert not _reachable_frontiers(occ, robot, cfg, settings, excluded)[0].nodes.size


def test_frontier_reachability_setting_is_checked_and_old_configs_run_optimistic():
    import pytest
    from omegaconf import open_dict

    from ncm_cli.config import compose
    from ncm_cli.episode import frontier_reachability
    from ncm_cli.errors import NcmError

    cfg = compose(["sim=grid"])
    assert frontier_reachability(cfg) == "known"
    with pytest.raises(NcmError, match="episode.frontier_reachability='sometimes' is not valid"):
        frontier_reachability(compose(["episode.frontier_reachability=sometimes"]))
    with open_dict(cfg):
        del cfg.episode["frontier_reachability"]  # a run directory's config from before the key
    assert frontier_reachability(cfg) == "optimistic"


def test_reachability_morphology_matches_scipy():
    from scipy import ndimage

    from ncm_cli.geodesic.oracle import _close_3x3, _dilate, disk

    rng = np.random.default_rng(1)
    for _ in range(200):
        h, w = rng.integers(1, 50, 2)
        mask = rng.random((h, w)) < rng.random()
        closed = ndimage.binary_closing(mask, structure=np.ones((3, 3), bool), border_value=1)
        assert (_close_3x3(mask) == closed).all()
        for radius in (1, 2, 3):
            assert (_dilate(mask, disk(radius)) == ndimage.binary_dilation(mask, structure=disk(radius))).all()
