"""Start poses (the paper's spatially-close initialisation) and the ground-truth open area.

Start poses: a random anchor cell in the largest free region, then robots one at a time, each
on a cell with ``start_clearance_m`` of free space around its centre, at least
``2 * robot radius + start_margin_m`` from every robot already placed, and at geodesic distance
below ``start_separation_m`` from all of them. Geodesic distances are fast-marching (scikit-fmm)
distances over the cells a robot centre can occupy (free space eroded by the robot radius), so
they are paths the robots can actually drive. Everything is computed in a window around the
anchor: a path shorter than the separation between two points within the separation of the
anchor never leaves a disc of twice the separation around it, so the window changes nothing.

When a greedy random placement runs out of room, the next attempts pack robots compactly
(each new robot as close as possible to those placed) before giving up with an NcmError.

The separation scales with the team unless ``start_separation_m`` is set: N bodies whose centres
are ``start_gap`` apart (``2 * radius + start_margin_m``; teams of ``start_team_min_robots`` or
more keep ``start_team_margin_m`` between bodies) fill a disc of diameter about
``gap * 2 * sqrt(N * sqrt(3)/2 / pi)`` when hexagonally packed, and a building's walls and
furniture need ``start_cluster_slack`` times that. Below ``start_separation_min_m`` (the paper's
3 m, which 17 robots fit) the separation stays at that minimum, so small teams start as in the
paper. With 100 robots it is 9.6 m (7.2 m at the small teams' gap, which every procedural scene
tried fits: mp3d-large seeds 0-1, mp3d-middle 0, large 0, three start seeds each; 5 m fits none).
"""

from __future__ import annotations

import numpy as np
import skfmm
from scipy import ndimage

from ncm_cli.errors import NcmError
from ncm_cli.scene._common import EIGHT, disk, main_component, section
from ncm_cli.types import RobotSpec, Scene

# Random anchor draws checked for clearance before falling back to an exhaustive search.
_ANCHOR_DRAWS = 256


def sample_start_poses(scene: Scene, n_robots: int, rng: np.random.Generator, cfg) -> np.ndarray:
    """(N, 3) poses x, y, theta: pairwise geodesic distance < ``start_separation_m``, each with
    ``start_clearance_m`` of free space, bodies apart, headings uniform; random per ``rng``."""
    sl = section(cfg, "scene_loading")
    robot = section(cfg, "robot") if cfg is not None and "robot" in cfg else None
    radius = float(robot.radius) if robot is not None else RobotSpec().radius
    clearance = max(float(sl.start_clearance_m), radius)
    min_gap = start_gap(sl, radius, int(n_robots))
    sep = start_separation(sl, int(n_robots), min_gap)
    attempts = max(1, int(sl.start_attempts))
    n = int(n_robots)
    if n < 1:
        raise NcmError(f"need at least one robot, got {n_robots}")

    res = scene.geometry.resolution
    region = main_component(scene.free)
    if not region.any():
        raise NcmError(f"scene {scene.name} has no free space to start in")
    if n >= _AREA_CHECK_MIN_ROBOTS:
        fit = _area_bound(region, clearance, min_gap, res)
        if n > fit:
            raise NcmError(
                f"cannot place {n} robots in scene {scene.name}: its free area holds at most {fit} robot bodies "
                f"{min_gap:.2f} m apart (use fewer robots)"
            )
    best = 0
    for attempt in range(attempts):
        anchor = _draw_anchor(scene.free, region, clearance, res, rng, scene.name)
        poses = _place(scene, anchor, n, sep, clearance, radius, min_gap, rng, compact=attempt % 2 == 1)
        if len(poses) == n:
            out = np.zeros((n, 3), dtype=np.float64)
            out[:, :2] = scene.geometry.cell_to_world(np.asarray(poses))
            out[:, 2] = rng.uniform(-np.pi, np.pi, size=n)
            return out
        best = max(best, len(poses))
    raise NcmError(
        f"cannot place {n} robots in scene {scene.name}: at most {best} fit with pairwise geodesic distance "
        f"< {sep:g} m, {clearance:g} m clearance and {min_gap:.2f} m between centres "
        "(use fewer robots or raise scene_loading.start_separation_m)"
    )


# Teams this large are first checked against the area bound: a hopeless placement fails at once
# instead of after every attempt.
_AREA_CHECK_MIN_ROBOTS = 20


def _area_bound(region: np.ndarray, clearance: float, min_gap: float, res: float) -> int:
    """An upper bound on the robots that can start in ``region``: centres ``min_gap`` apart have
    disjoint discs of radius ``min_gap / 2``, all inside the start cells grown by that radius."""
    room = ndimage.distance_transform_edt(region) * res - res / 2
    grown = ndimage.binary_dilation(room >= clearance, structure=disk(min_gap / 2 / res))
    return int(grown.sum() * res * res / (np.pi * (min_gap / 2) ** 2))


def start_gap(scene_loading, radius: float, n_robots: int) -> float:
    """Least distance between start centres: bodies ``start_margin_m`` apart, or, in teams of at
    least ``start_team_min_robots``, ``start_team_margin_m`` apart. A large team packed at the small
    gap starts as one knot: every robot inside its neighbours' local-planner avoidance margins
    (radius + local_avoid_margin_m + radius + local_inflate_extra_m = 0.51 m between centres), so
    each first has to escape before it can go anywhere (docs/design.md, "Large teams")."""
    team_min = int(scene_loading.get("start_team_min_robots") or 0)  # 0 / null: never
    large_team = team_min > 0 and n_robots >= team_min
    margin = scene_loading.get("start_team_margin_m") if large_team else None
    return 2.0 * radius + float(scene_loading.start_margin_m if margin is None else margin)


def start_separation(scene_loading, n_robots: int, min_gap_m: float) -> float:
    """``start_separation_m`` if set, else the team-size rule of the module docstring."""
    explicit = scene_loading.get("start_separation_m")
    if explicit is not None:
        sep = float(explicit)
    else:
        packed_diameter = min_gap_m * 2.0 * np.sqrt(max(1, n_robots) * (np.sqrt(3.0) / 2.0) / np.pi)
        sep = max(float(scene_loading.get("start_separation_min_m", 3.0)),
                  float(scene_loading.get("start_cluster_slack", 1.5)) * packed_diameter)
    if not sep > 0:
        raise NcmError(f"scene_loading.start_separation_m must be > 0, got {explicit!r}")
    return sep


def ground_truth_open(scene: Scene, start_poses: np.ndarray) -> np.ndarray:
    """(H, W) bool: FREE cells 8-connected to a start cell, the area coverage is measured against."""
    free = scene.free
    labels, _ = ndimage.label(free, structure=EIGHT)
    cells = scene.geometry.world_to_cell(np.asarray(start_poses, dtype=np.float64)[:, :2])
    ok = scene.geometry.inside(cells)
    ids = labels[cells[ok, 0], cells[ok, 1]]
    ids = np.unique(ids[ids > 0])
    if len(ids) == 0:
        raise NcmError(f"no start pose of scene {scene.name} lies on free space")
    return np.isin(labels, ids)


def _draw_anchor(free, region, clearance, res, rng, name) -> tuple[int, int]:
    k = int(np.ceil(clearance / res)) + 1
    stencil = _clearance_stencil(clearance, res, k)
    rows, cols = np.nonzero(region)
    h, w = free.shape
    for _ in range(_ANCHOR_DRAWS):
        i = int(rng.integers(len(rows)))
        r, c = int(rows[i]), int(cols[i])
        if r - k < 0 or c - k < 0 or r + k >= h or c + k >= w:
            continue
        if free[r - k : r + k + 1, c - k : c + k + 1][stencil].all():
            return r, c
    # Few cells have the clearance (narrow scenes): find them all, then draw among them.
    ok = region & (ndimage.distance_transform_edt(free) * res - res / 2 >= clearance)
    rows, cols = np.nonzero(ok)
    if len(rows) == 0:
        raise NcmError(f"scene {name} has no free cell with {clearance:g} m clearance for a robot to start on")
    i = int(rng.integers(len(rows)))
    return int(rows[i]), int(cols[i])


def _clearance_stencil(clearance, res, k) -> np.ndarray:
    """Cells whose centres are within clearance + res/2 of the centre cell: the cells that must be
    free for an obstacle edge to be at least ``clearance`` away (matching the EDT test)."""
    d = disk(clearance / res + 0.5)
    pad = k - (d.shape[0] // 2)
    return np.pad(d, pad) if pad > 0 else d


def _place(scene, anchor, n, sep, clearance, radius, min_gap, rng, compact) -> list[tuple[int, int]]:
    res = scene.geometry.resolution
    k = int(np.ceil((2 * sep + clearance) / res)) + 2
    h, w = scene.free.shape
    r0, c0 = max(0, anchor[0] - k), max(0, anchor[1] - k)
    r1, c1 = min(h, anchor[0] + k + 1), min(w, anchor[1] + k + 1)
    free = scene.free[r0:r1, c0:c1]
    # EDT from cell centres; an obstacle's edge is half a cell closer than its centre.
    room = ndimage.distance_transform_edt(free) * res - res / 2
    drivable = room >= radius
    start_ok = room >= clearance
    a = (anchor[0] - r0, anchor[1] - c0)
    near = _geodesic(drivable, a, res, sep) < sep
    cand = start_ok & near
    rr, cc = np.mgrid[0 : free.shape[0], 0 : free.shape[1]]
    placed = [a]
    worst = np.zeros(free.shape)  # max geodesic distance to the robots placed so far
    while len(placed) < n:
        d = _geodesic(drivable, placed[-1], res, sep)
        worst = np.maximum(worst, d)
        pr, pc = placed[-1]
        cand &= (worst < sep) & (np.hypot(rr - pr, cc - pc) * res >= min_gap)
        idx = np.flatnonzero(cand)
        if len(idx) == 0:
            break
        if compact:
            score = worst.ravel()[idx] + 1e-3 * rng.random(len(idx))
            pick = int(idx[np.argmin(score)])
        else:
            pick = int(idx[rng.integers(len(idx))])
        placed.append(divmod(pick, free.shape[1]))
    return [(r + r0, c + c0) for r, c in placed]


def _geodesic(drivable, cell, res, limit) -> np.ndarray:
    """Fast-marching distance (m) from ``cell`` over ``drivable``; inf beyond ``limit`` or unreachable.

    Marched only in the square of half-side ``limit`` around the cell, which holds every path
    shorter than ``limit``."""
    k = int(np.ceil(limit / res)) + 2
    r0, c0 = max(0, cell[0] - k), max(0, cell[1] - k)
    r1, c1 = min(drivable.shape[0], cell[0] + k + 1), min(drivable.shape[1], cell[1] + k + 1)
    sub = drivable[r0:r1, c0:c1]
    src = (cell[0] - r0, cell[1] - c0)
    phi = np.ones(sub.shape)
    phi[src] = -1.0
    field = skfmm.distance(np.ma.MaskedArray(phi, ~sub), dx=res, narrow=limit + 2 * res)
    # The zero level set sits half a cell from the source centre; add it back.
    local = np.full(sub.shape, np.inf)
    valid = ~np.ma.getmaskarray(field)
    local[valid] = np.abs(np.ma.getdata(field)[valid]) + res / 2
    local[src] = 0.0
    out = np.full(drivable.shape, np.inf)
    out[r0:r1, c0:c1] = local
    return out
