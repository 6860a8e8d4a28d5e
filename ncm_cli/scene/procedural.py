"""Built-in generator of indoor floor plans: ``procedural:<bin>:<seed>``.

A building is a rectangle (optionally with a corner room left out, giving an L shape) split
recursively, binary-space-partition style, in integer cells:

* a region large enough gets a corridor along its long axis; a region deeper than
  ``corridor_depth_m`` behind a corridor gets a branch corridor perpendicular to it, whose end
  opens into the parent corridor, so the corridors form one tree;
* every other region is split by a wall (preferably across the corridor edge, so both halves keep
  corridor access) until its rooms are at most ``room_max_m`` long and ``room_max_area_m2`` big.

Rooms on a corridor get a door to it; the rest are linked to their neighbours by doors in random
order until every room is reachable (a random spanning tree over the room adjacency graph),
plus a few extra doors for loops. Furniture (lower obstacles) stands against walls or in the
middle of big rooms, never in front of a door, and never cuts a room in two for a robot-sized
body. The building's exterior wall is closed, so all free space is one connected region.

All randomness flows from ``np.random.default_rng([seed, bin])``; the FREE area lands inside the
bin's ``procedural.bins`` range (the footprint is rescaled and the plan redrawn when it misses).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ncm_cli.errors import NcmError
from ncm_cli.scene._common import FOUR, main_component
from ncm_cli.types import FREE, OUTSIDE, WALL, GridGeometry, Scene

# Plans redrawn (rescaled to the measured free fraction) before giving up; two are usually enough.
_MAX_ATTEMPTS = 16
# First guess of free area / footprint area; corrected from the first plan's measurement.
_FREE_FRACTION_GUESS = 0.8
# Target areas are drawn from the middle of a bin's range, so rescaling rarely overshoots it.
_TARGET_INSET = 0.15
# Placement tries per wanted piece of furniture.
_FURNITURE_TRIES = 4


def bin_table(pcfg) -> dict[str, tuple[float, float]]:
    return {str(k): (float(v.min_m2), float(v.max_m2)) for k, v in pcfg.bins.items()}


def parse_spec(spec: str, pcfg) -> tuple[str, int]:
    """``procedural:<bin>:<seed>`` -> (bin, seed); bad parts raise an NcmError listing valid bins."""
    bins = bin_table(pcfg)
    valid = ", ".join(bins)
    parts = spec.split(":")
    if len(parts) != 3 or parts[0] != "procedural":
        raise NcmError(f"bad procedural scene '{spec}': write procedural:<bin>:<seed> with bin one of {valid}")
    _, bin_name, seed_text = parts
    if bin_name not in bins:
        raise NcmError(f"unknown size bin '{bin_name}' in '{spec}'; valid bins: {valid}")
    if not seed_text.isdigit():
        raise NcmError(f"bad seed '{seed_text}' in '{spec}': a non-negative integer (valid bins: {valid})")
    return bin_name, int(seed_text)


@dataclass(frozen=True)
class _P:
    """Generator parameters in cells."""

    res: float
    t: int  # wall thickness
    door: int
    door_margin: int
    margin: int
    room_min: int
    room_max: int
    room_max_area: float  # m2
    cw: tuple[int, int]
    corridor_area: float  # m2
    corridor_depth: int
    extra_door_prob: float
    cutout_prob: float
    aspect_max: float
    furniture: bool
    furniture_max: int
    f_depth: tuple[int, int]
    f_length: tuple[int, int]
    f_door_clear: int
    f_gap: int
    f_clearance: float  # cells

    @staticmethod
    def from_cfg(p) -> "_P":
        res = float(p.resolution)

        def cells(m: float) -> int:
            return max(1, int(round(float(m) / res)))

        return _P(
            res=res,
            t=cells(p.wall_thickness_m),
            door=cells(p.door_width_m),
            door_margin=cells(p.door_margin_m),
            margin=cells(p.outside_margin_m),
            room_min=cells(p.room_min_m),
            room_max=cells(p.room_max_m),
            room_max_area=float(p.room_max_area_m2),
            cw=(cells(p.corridor_width_m[0]), cells(p.corridor_width_m[1])),
            corridor_area=float(p.corridor_min_region_m2),
            corridor_depth=cells(p.corridor_depth_m),
            extra_door_prob=float(p.extra_door_prob),
            cutout_prob=float(p.cutout_prob),
            aspect_max=float(p.aspect_max),
            furniture=bool(p.furniture),
            furniture_max=int(p.furniture_max_per_room),
            f_depth=(cells(p.furniture_depth_m[0]), cells(p.furniture_depth_m[1])),
            f_length=(cells(p.furniture_length_m[0]), cells(p.furniture_length_m[1])),
            f_door_clear=cells(p.furniture_door_clear_m),
            f_gap=cells(p.furniture_gap_m),
            f_clearance=float(p.furniture_clearance_m) / res,
        )


@dataclass
class _Rect:
    r0: int
    r1: int
    c0: int
    c1: int
    corridor: bool = False

    @property
    def h(self) -> int:
        return self.r1 - self.r0

    @property
    def w(self) -> int:
        return self.c1 - self.c0


def generate(spec: str, pcfg, wall_height: float) -> Scene:
    bin_name, seed = parse_spec(spec, pcfg)
    lo, hi = bin_table(pcfg)[bin_name]
    p = _P.from_cfg(pcfg)
    code = zlib.crc32(bin_name.encode())
    rng0 = np.random.default_rng([seed, code])
    target = rng0.uniform(lo + _TARGET_INSET * (hi - lo), hi - _TARGET_INSET * (hi - lo))
    aspect = rng0.uniform(1.0, p.aspect_max)
    portrait = bool(rng0.random() < 0.5)
    footprint = target / _FREE_FRACTION_GUESS
    for attempt in range(_MAX_ATTEMPTS):
        rng = np.random.default_rng([seed, code, attempt])
        long_side = np.sqrt(footprint * aspect)
        w = max(2 * p.room_min + p.t, int(round(long_side / p.res)))
        h = max(p.room_min, int(round(footprint / long_side / p.res)))
        if portrait:
            w, h = h, w
        plan = _build(h, w, rng, p)
        if plan is None:
            continue
        occupancy, furniture = plan
        free_area = float((occupancy == FREE).sum()) * p.res**2
        if lo <= free_area < hi:  # half-open like the paper's bins: 70 m2 is large, not middle
            heights = np.zeros(occupancy.shape, dtype=np.float32)
            heights[(occupancy == WALL) | (occupancy == OUTSIDE)] = wall_height
            heights[furniture] = float(pcfg.furniture_height_m)
            return Scene(
                name=f"procedural-{bin_name}-{seed}",
                occupancy=occupancy,
                heights=heights,
                geometry=GridGeometry(occupancy.shape, p.res, (0.0, 0.0)),
                wall_height=float(wall_height),
                source=f"procedural:{bin_name}:{seed}",
            )
        footprint *= target / max(free_area, p.res)
    raise RuntimeError(f"procedural generator missed bin {bin_name} ({lo}-{hi} m2) for seed {seed}")


def _build(h: int, w: int, rng: np.random.Generator, p: _P):
    t, m = p.t, p.margin
    occ = np.full((h + 2 * (t + m), w + 2 * (t + m)), OUTSIDE, dtype=np.uint8)
    occ[m : m + h + 2 * t, m : m + w + 2 * t] = WALL
    inner = _Rect(m + t, m + t + h, m + t, m + t + w)
    footprint_m2 = h * w * p.res**2
    max_area = min(p.room_max_area, max(footprint_m2 / 2.5, 1.5 * (p.room_min * p.res) ** 2))
    rects: list[_Rect] = []
    _split(inner, frozenset(), True, rects, rng, p, max_area)

    rooms = [i for i, r in enumerate(rects) if not r.corridor]
    if len(rooms) >= 4 and rng.random() < p.cutout_prob:
        corners = [
            i
            for i in rooms
            if (rects[i].r0 == inner.r0 or rects[i].r1 == inner.r1)
            and (rects[i].c0 == inner.c0 or rects[i].c1 == inner.c1)
            and rects[i].h * rects[i].w < 0.3 * h * w
        ]
        if corners:
            rects.pop(int(rng.choice(corners)))

    for r in rects:
        occ[r.r0 : r.r1, r.c0 : r.c1] = FREE
    doors = _place_doors(occ, rects, rng, p)
    if doors is None:
        return None
    furniture = np.zeros(occ.shape, dtype=bool)
    if p.furniture:
        _place_furniture(occ, furniture, rects, doors, rng, p)

    free = occ == FREE
    main = main_component(free)
    occ[free & ~main] = WALL  # pockets robots cannot reach are solid, so FREE is one region
    # Walls of a left-out corner room lie more than a wall thickness from any room: outside now.
    near = ndimage.maximum_filter(main | furniture, size=2 * t + 1)
    occ[(occ == WALL) & ~near] = OUTSIDE
    return occ, furniture


def _split(rect, csides, root, out, rng, p: _P, max_area) -> None:
    """Cut ``rect`` into rooms and corridors, appended to ``out``.

    ``csides`` names the sides of ``rect`` that face a corridor across one wall ('r0' = low
    rows, 'r1' = high rows, 'c0', 'c1'); corridors always span whole regions, so a side either
    faces a corridor along its full length or not at all.
    """
    t = p.t
    area = rect.h * rect.w * p.res**2
    cw = int(rng.integers(p.cw[0], p.cw[1] + 1))
    need = 2 * p.room_min + 2 * t + cw  # a corridor plus a room on each side of it

    # Corridor: "rows" = a strip of rows (running along x), "cols" = a strip of columns.
    strip = None
    if root:
        if area >= p.corridor_area * rng.uniform(0.8, 1.25):
            strip = "rows" if rect.w >= rect.h else "cols"
            if (rect.h if strip == "rows" else rect.w) < need:
                strip = None
    else:
        options = []
        if csides & {"r0", "r1"} and rect.h > p.corridor_depth and rect.w >= need:
            options.append((rect.h, "cols"))  # branch runs across rows, its end meets the corridor
        if csides & {"c0", "c1"} and rect.w > p.corridor_depth and rect.h >= need:
            options.append((rect.w, "rows"))
        if options:
            strip = max(options)[1]
    if strip is not None:
        length = rect.h if strip == "rows" else rect.w
        lo, hi = p.room_min + t, length - p.room_min - t - cw
        off = int(round(lo + (hi - lo) * rng.uniform(0.3, 0.7)))
        if strip == "rows":
            a = rect.r0 + off
            out.append(_Rect(a, a + cw, rect.c0, rect.c1, corridor=True))
            _split(_Rect(rect.r0, a - t, rect.c0, rect.c1), csides | {"r1"}, False, out, rng, p, max_area)
            _split(_Rect(a + cw + t, rect.r1, rect.c0, rect.c1), csides | {"r0"}, False, out, rng, p, max_area)
        else:
            a = rect.c0 + off
            out.append(_Rect(rect.r0, rect.r1, a, a + cw, corridor=True))
            _split(_Rect(rect.r0, rect.r1, rect.c0, a - t), csides | {"c1"}, False, out, rng, p, max_area)
            _split(_Rect(rect.r0, rect.r1, a + t + cw, rect.c1), csides | {"c0"}, False, out, rng, p, max_area)
        return

    max_dim = p.room_max * rng.uniform(0.7, 1.0)
    too_big = area > max_area * rng.uniform(0.7, 1.0)
    can_rows = rect.h >= 2 * p.room_min + t  # a wall across the rows (a horizontal wall)
    can_cols = rect.w >= 2 * p.room_min + t
    want_rows = can_rows and (rect.h > max_dim or too_big)
    want_cols = can_cols and (rect.w > max_dim or too_big)
    if not (want_rows or want_cols):
        out.append(rect)
        return
    if want_rows and want_cols:
        # Keep both halves on the corridor: cut across a corridor-facing side, unless the room
        # is too deep from that side, then the deep dimension goes first.
        along = None
        if csides & {"r0", "r1"} and rect.h <= max_dim:
            along = "cols"
        elif csides & {"c0", "c1"} and rect.w <= max_dim:
            along = "rows"
        if along is None:
            along = "rows" if rect.h > rect.w else "cols"
        want_rows, want_cols = along == "rows", along == "cols"
    length = rect.h if want_rows else rect.w
    lo, hi = p.room_min, length - p.room_min - t
    off = int(round(lo + (hi - lo) * rng.uniform(0.2, 0.8)))
    if want_rows:
        a = rect.r0 + off
        _split(_Rect(rect.r0, a, rect.c0, rect.c1), csides - {"r1"}, False, out, rng, p, max_area)
        _split(_Rect(a + t, rect.r1, rect.c0, rect.c1), csides - {"r0"}, False, out, rng, p, max_area)
    else:
        a = rect.c0 + off
        _split(_Rect(rect.r0, rect.r1, rect.c0, a), csides - {"c1"}, False, out, rng, p, max_area)
        _split(_Rect(rect.r0, rect.r1, a + t, rect.c1), csides - {"c0"}, False, out, rng, p, max_area)


def _adjacency(rects: list[_Rect], t: int):
    """Pairs of rects one wall apart: (i, j, axis, wall_lo, wall_hi, overlap_lo, overlap_hi).

    axis 'c': the wall is a strip of columns [wall_lo, wall_hi) over rows [overlap_lo, overlap_hi);
    axis 'r': a strip of rows over columns.
    """
    pairs = []
    for i, a in enumerate(rects):
        for j in range(i + 1, len(rects)):
            b = rects[j]
            for x, y in ((a, b), (b, a)):
                if x.c1 + t == y.c0:
                    lo, hi = max(x.r0, y.r0), min(x.r1, y.r1)
                    if hi > lo:
                        pairs.append((i, j, "c", x.c1, y.c0, lo, hi))
                if x.r1 + t == y.r0:
                    lo, hi = max(x.c0, y.c0), min(x.c1, y.c1)
                    if hi > lo:
                        pairs.append((i, j, "r", x.r1, y.r0, lo, hi))
    return pairs


def _place_doors(occ, rects, rng, p: _P):
    """Carve doors until all rects are connected; returns door openings or None if impossible."""
    parent = list(range(len(rects)))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    doors: list[tuple[int, int, int, int]] = []  # (r0, r1, c0, c1) openings

    def carve(pair, full=False):
        _, _, axis, w0, w1, o0, o1 = pair
        if full:
            a, b = o0, o1
        else:
            a = int(rng.integers(o0 + p.door_margin, o1 - p.door_margin - p.door + 1))
            b = a + p.door
        box = (a, b, w0, w1) if axis == "c" else (w0, w1, a, b)
        occ[box[0] : box[1], box[2] : box[3]] = FREE
        doors.append(box)

    def fits(pair):
        return pair[6] - pair[5] >= p.door + 2 * p.door_margin

    pairs = _adjacency(rects, p.t)
    order = rng.permutation(len(pairs))
    pairs = [pairs[k] for k in order]
    done = set()
    for k, pr in enumerate(pairs):
        if rects[pr[0]].corridor and rects[pr[1]].corridor:
            carve(pr, full=True)
            parent[find(pr[0])] = find(pr[1])
            done.add(k)
    room_has_corridor_door = set()
    for k, pr in enumerate(pairs):
        i, j = pr[0], pr[1]
        if rects[i].corridor == rects[j].corridor or not fits(pr):
            continue
        room = j if rects[i].corridor else i
        if room in room_has_corridor_door:
            continue
        carve(pr)
        parent[find(i)] = find(j)
        room_has_corridor_door.add(room)
        done.add(k)
    for k, pr in enumerate(pairs):
        if k not in done and fits(pr) and find(pr[0]) != find(pr[1]):
            carve(pr)
            parent[find(pr[0])] = find(pr[1])
            done.add(k)
    if len({find(i) for i in range(len(rects))}) != 1:
        return None
    for k, pr in enumerate(pairs):
        i, j = pr[0], pr[1]
        if k in done or rects[i].corridor or rects[j].corridor or not fits(pr):
            continue
        if rng.random() < p.extra_door_prob:
            carve(pr)
    return doors


def _place_furniture(occ, furniture, rects, doors, rng, p: _P) -> None:
    keepout = np.zeros(occ.shape, dtype=bool)
    k = p.f_door_clear
    for r0, r1, c0, c1 in doors:
        keepout[max(0, r0 - k) : r1 + k, max(0, c0 - k) : c1 + k] = True
    table_clear = 2 * p.f_gap
    for room in rects:
        if room.corridor or p.furniture_max <= 0:
            continue
        wanted = int(rng.integers(0, p.furniture_max + 1))
        placed: list[tuple[int, int, int, int]] = []
        local = np.ones((room.h + 2, room.w + 2), dtype=bool)  # room free cells, walls around
        local[0, :] = local[-1, :] = local[:, 0] = local[:, -1] = False
        for _ in range(wanted * _FURNITURE_TRIES):
            if len(placed) >= wanted:
                break
            piece = _draw_piece(room, rng, p, table_clear)
            if piece is None:
                continue
            r0, r1, c0, c1 = piece
            if keepout[r0:r1, c0:c1].any():
                continue
            g = p.f_gap
            if any(r0 < b1 + g and b0 < r1 + g and c0 < d1 + g and d0 < c1 + g for b0, b1, d0, d1 in placed):
                continue
            trial = local.copy()
            trial[r0 - room.r0 + 1 : r1 - room.r0 + 1, c0 - room.c0 + 1 : c1 - room.c0 + 1] = False
            roomy = ndimage.distance_transform_edt(trial) > p.f_clearance
            n = ndimage.label(roomy, structure=FOUR)[1]
            if n != 1:
                continue
            local = trial
            placed.append(piece)
            occ[r0:r1, c0:c1] = WALL
            furniture[r0:r1, c0:c1] = True


def _draw_piece(room: _Rect, rng, p: _P, table_clear: int):
    """A furniture rectangle (r0, r1, c0, c1) inside ``room``: flush against a wall, or a table
    standing free in the middle of a big room."""
    if min(room.h, room.w) >= 2 * table_clear + p.f_length[1] and rng.random() < 0.35:
        a = int(rng.integers(p.f_depth[1], p.f_length[0] + p.f_depth[1] + 1))
        b = int(rng.integers(p.f_length[0], p.f_length[1] + 1))
        if rng.random() < 0.5:
            a, b = b, a
        if room.h - 2 * table_clear < a or room.w - 2 * table_clear < b:
            return None
        r0 = int(rng.integers(room.r0 + table_clear, room.r1 - table_clear - a + 1))
        c0 = int(rng.integers(room.c0 + table_clear, room.c1 - table_clear - b + 1))
        return r0, r0 + a, c0, c0 + b
    depth = int(rng.integers(p.f_depth[0], p.f_depth[1] + 1))
    length = int(rng.integers(p.f_length[0], p.f_length[1] + 1))
    side = int(rng.integers(4))
    along = room.w if side < 2 else room.h
    across = room.h if side < 2 else room.w
    if length > along - 2 * p.f_gap or depth > across // 3:
        return None
    s = int(rng.integers(0, along - length + 1))
    if side == 0:
        return room.r0, room.r0 + depth, room.c0 + s, room.c0 + s + length
    if side == 1:
        return room.r1 - depth, room.r1, room.c0 + s, room.c0 + s + length
    if side == 2:
        return room.r0 + s, room.r0 + s + length, room.c0, room.c0 + depth
    return room.r0 + s, room.r0 + s + length, room.c1 - depth, room.c1
