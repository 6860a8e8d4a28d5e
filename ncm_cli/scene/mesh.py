"""3D meshes (OBJ, PLY, GLB/glTF, STL, OFF via trimesh) sliced into a ground-truth grid.

Conventions and choices:

* Up axis: z by default; ``scene_loading.mesh_up_axis: y`` turns a y-up mesh (glTF/GLB, many game
  assets, pybullet's ``samurai_monastry.obj``) z-up by a +90 degree rotation about x,
  (x, y, z) -> (x, -z, y), the rotation pybullet's own ``samurai.urdf`` applies.
* Floor: ``mesh_floor_z`` when set. Otherwise the mesh's lowest point, unless it has a clear floor:
  an up-facing, near-horizontal surface (tilt <= ``mesh_floor_max_tilt_deg``) of at least
  ``mesh_floor_min_area_m2`` within ``mesh_floor_search_m`` above the lowest point. Then the floor is
  the level with the most such area, which is the top of a floor slab rather than its underside,
  and ignores stray geometry below the floor.
* Walls: every surface between ``floor + mesh_slice_low`` and ``floor + mesh_slice_high`` (what a
  robot of that height bumps into), rasterised at ``mesh_resolution`` by dense surface sampling;
  diagonal one-cell gaps are sealed so that 8-connected free space cannot leak through a wall.
  ``Scene.heights`` on a wall cell is the top of the highest surface through it, capped at
  ``wall_height``.
* Free space: where the mesh has a floor, the floor cells that are not wall; without a floor,
  the non-wall cells enclosed by walls (not connected to the grid border), or all non-wall cells
  when nothing is enclosed. Of those, the 8-connected region holding ``mesh_start_xy``, or the
  largest one, is FREE; every other non-wall cell is OUTSIDE. The grid is cropped to that region
  plus ``mesh_pad_m``.
* ``Scene.mesh_path`` is an OBJ in the scene's own frame (z-up, floor at z = 0, the grid's x/y), so
  the PyBullet backend can load it as it is: the original file when it already is one, else a
  converted copy in ``mesh_cache_dir``.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
from scipy import ndimage

from ncm_cli.errors import NcmError
from ncm_cli.scene._common import EIGHT, clear_border
from ncm_cli.types import FREE, OUTSIDE, WALL, GridGeometry, Scene

MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf", ".stl", ".off")
# Surface samples are at most this many cells apart: dense enough that a wall's projection is an
# unbroken line of cells, sparse enough for a few million samples per building.
_SAMPLE_SPACING_CELLS = 0.5
_SAMPLES_PER_CHUNK = 4_000_000
# Boxes written by extrude_to_mesh shrink by this fraction of a cell on each side, so a face lies
# strictly inside its boundary cell instead of exactly on the line between two cells.
_EXTRUDE_INSET_CELLS = 1e-3
# Floor levels closer than this are one level (uneven tiles, float noise).
_FLOOR_LEVEL_TOL_M = 0.02


def load_mesh_scene(path: Path, slcfg) -> Scene:
    path = Path(path)
    vertices, faces = _read_mesh(path)
    up = str(slcfg.mesh_up_axis).lower()
    if up == "y":
        vertices = np.column_stack([vertices[:, 0], -vertices[:, 2], vertices[:, 1]])
    elif up != "z":
        raise NcmError(f"scene_loading.mesh_up_axis must be z or y, got '{slcfg.mesh_up_axis}'")
    res = float(slcfg.mesh_resolution)
    if not res > 0:
        raise NcmError(f"scene_loading.mesh_resolution must be positive, got {res}")
    low, high = float(slcfg.mesh_slice_low), float(slcfg.mesh_slice_high)
    if not 0 <= low < high:
        raise NcmError(f"scene_loading: need 0 <= mesh_slice_low < mesh_slice_high, got {low} and {high}")
    wall_height = float(slcfg.wall_height)

    tri = vertices[faces]  # (T, 3, 3)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(normal, axis=1)
    area = 0.5 * norm
    with np.errstate(invalid="ignore", divide="ignore"):
        nz = np.where(norm > 0, normal[:, 2] / norm, 0.0)
    up_facing = nz >= np.cos(np.deg2rad(float(slcfg.mesh_floor_max_tilt_deg)))
    zc = tri[:, :, 2].mean(axis=1)
    floor = _floor_height(vertices, zc, area, up_facing, slcfg)

    tz_min, tz_max = tri[:, :, 2].min(axis=1), tri[:, :, 2].max(axis=1)
    in_slab = (tz_max >= floor + low) & (tz_min <= floor + high) & (area > 0)
    on_floor = up_facing & (zc >= floor - low) & (zc < floor + low)
    used = in_slab | on_floor
    if not used.any():
        raise NcmError(
            f"mesh {path}: nothing between {low} and {high} m above the floor (z = {floor:.3f}); "
            "check scene_loading.mesh_up_axis, mesh_floor_z and the slice heights"
        )
    xy = tri[used][:, :, :2].reshape(-1, 2)
    pad = float(slcfg.mesh_pad_m) + res
    origin = np.floor((xy.min(axis=0) - pad) / res) * res
    shape = tuple((np.ceil((xy.max(axis=0) + pad - origin) / res).astype(int) + 1)[::-1])

    wall = np.zeros(shape, dtype=bool)
    top = np.zeros(shape, dtype=np.float32)
    cap = min(wall_height, float(tz_max.max() - floor))
    slab_top = np.minimum(tz_max[in_slab] - floor, cap).astype(np.float32)
    for pts, owner in _surface_samples(tri[in_slab], res * _SAMPLE_SPACING_CELLS, floor + low, floor + high):
        cols = np.floor((pts[:, 0] - origin[0]) / res).astype(np.int64)
        rows = np.floor((pts[:, 1] - origin[1]) / res).astype(np.int64)
        flat = rows * shape[1] + cols
        wall.ravel()[flat] = True
        np.maximum.at(top.ravel(), flat, slab_top[owner])
    if not wall.any():
        raise NcmError(
            f"mesh {path}: no walls between {low} and {high} m above the floor (z = {floor:.3f}); "
            "check scene_loading.mesh_up_axis, mesh_floor_z and the slice heights"
        )
    _seal_diagonals(wall)

    floor_cells = np.zeros(shape, dtype=bool)
    if on_floor.any():
        cells_xy = (tri[on_floor][:, :, :2] - origin) / res
        floor_cells = _fill_triangles(cells_xy, shape)
    if floor_cells.sum() * res * res >= float(slcfg.mesh_floor_min_area_m2):
        floor_cells = ndimage.binary_closing(floor_cells, structure=EIGHT) | floor_cells
        candidates = floor_cells & ~wall
    else:
        labels, n = ndimage.label(~wall, structure=EIGHT)
        border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
        enclosed = (labels > 0) & ~np.isin(labels, border)
        candidates = enclosed if enclosed.any() else ~wall
    free = _pick_region(candidates, slcfg.mesh_start_xy, origin, res, path)

    rows = np.nonzero(free.any(axis=1))[0]
    cols = np.nonzero(free.any(axis=0))[0]
    k = int(np.ceil(float(slcfg.mesh_pad_m) / res)) + 1
    r0, r1 = max(0, rows[0] - k), min(shape[0], rows[-1] + k + 1)
    c0, c1 = max(0, cols[0] - k), min(shape[1], cols[-1] + k + 1)
    wall, free, top = wall[r0:r1, c0:c1], free[r0:r1, c0:c1], top[r0:r1, c0:c1]
    occupancy = np.full(wall.shape, OUTSIDE, dtype=np.uint8)
    occupancy[wall] = WALL
    occupancy[free] = FREE
    clear_border(occupancy)
    heights = np.where(wall, top, np.float32(0.0)).astype(np.float32)
    heights[occupancy == OUTSIDE] = wall_height
    _fill_solid_pockets(occupancy, heights)
    geometry = GridGeometry(occupancy.shape, res, (float(origin[0] + c0 * res), float(origin[1] + r0 * res)))
    return Scene(
        name=path.stem,
        occupancy=occupancy,
        heights=heights,
        geometry=geometry,
        wall_height=wall_height,
        source=str(path),
        mesh_path=_sim_mesh(path, vertices, faces, up, floor, slcfg),
    )


def _read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    if not path.is_file():
        raise NcmError(f"mesh file not found: {path}")
    try:
        import trimesh

        mesh = trimesh.load(str(path), force="mesh", process=False, skip_materials=True)
    except Exception as exc:  # trimesh raises anything from ValueError to KeyError on bad files
        text = str(exc).strip().splitlines()
        raise NcmError(f"cannot read mesh {path}: {type(exc).__name__}{': ' + text[0] if text else ''}") from None
    faces = np.asarray(getattr(mesh, "faces", np.empty((0, 3))), dtype=np.int64)
    if faces.ndim != 2 or len(faces) == 0:
        raise NcmError(f"mesh {path} has no triangles")
    return np.asarray(mesh.vertices, dtype=np.float64), faces


def _floor_height(vertices, zc, area, up_facing, slcfg) -> float:
    if slcfg.mesh_floor_z is not None:
        return float(slcfg.mesh_floor_z)
    zmin = float(vertices[:, 2].min())
    band = up_facing & (zc <= zmin + float(slcfg.mesh_floor_search_m))
    if not band.any():
        return zmin
    z, a = zc[band], area[band]
    order = np.argsort(z)
    z, cum = z[order], np.concatenate([[0.0], np.cumsum(a[order])])
    lo = np.searchsorted(z, z - _FLOOR_LEVEL_TOL_M, side="left")
    hi = np.searchsorted(z, z + _FLOOR_LEVEL_TOL_M, side="right")
    level_area = cum[hi] - cum[lo]
    best = int(np.argmax(level_area))
    if level_area[best] < float(slcfg.mesh_floor_min_area_m2):
        return zmin
    members = slice(lo[best], hi[best])
    return float(np.max(z[members]))


def _pick_region(candidates, start_xy, origin, res, path) -> np.ndarray:
    labels, n = ndimage.label(candidates, structure=EIGHT)
    if n == 0:
        raise NcmError(
            f"mesh {path}: no free floor space between the walls; check scene_loading.mesh_up_axis, "
            "mesh_floor_z and mesh_slice_low/high"
        )
    if start_xy is not None:
        x, y = float(start_xy[0]), float(start_xy[1])
        c, r = int(np.floor((x - origin[0]) / res)), int(np.floor((y - origin[1]) / res))
        inside = 0 <= r < labels.shape[0] and 0 <= c < labels.shape[1]
        if not inside or labels[r, c] == 0:
            raise NcmError(f"mesh {path}: scene_loading.mesh_start_xy ({x}, {y}) is not on free floor space")
        return labels == labels[r, c]
    counts = np.bincount(labels.ravel())
    counts[0] = 0
    return labels == int(np.argmax(counts))


def _surface_samples(tri: np.ndarray, spacing: float, z_lo: float, z_hi: float):
    """Yield (x, y of points (K, 2), owner triangle index (K,)) on a grid over each triangle, at most
    ``spacing`` apart along the two edges that meet at its widest angle, keeping only the grid
    points with z in [z_lo, z_hi]. z is linear on a grid row, so each row's kept stretch is
    computed directly instead of sampling a tall wall whole and throwing most of it away."""
    if len(tri) == 0:
        return
    edge_len = np.stack(
        [np.linalg.norm(tri[:, 1] - tri[:, 2], axis=1), np.linalg.norm(tri[:, 2] - tri[:, 0], axis=1),
         np.linalg.norm(tri[:, 0] - tri[:, 1], axis=1)], axis=1,
    )
    apex = np.argmax(edge_len, axis=1)  # the vertex opposite the longest edge
    idx = np.arange(len(tri))
    a = tri[idx, apex]
    ab = tri[idx, (apex + 1) % 3] - a
    ac = tri[idx, (apex + 2) % 3] - a
    n1 = np.maximum(1, np.ceil(np.linalg.norm(ab, axis=1) / spacing)).astype(np.int64)
    n2 = np.maximum(1, np.ceil(np.linalg.norm(ac, axis=1) / spacing)).astype(np.int64)

    # One entry per grid row i (u = i / n1): the range of j (v = j / n2) inside the triangle and slab.
    row_tri = np.repeat(idx, n1 + 1)
    i = np.arange(len(row_tri)) - np.repeat(np.cumsum(n1 + 1) - (n1 + 1), n1 + 1)
    u = i / n1[row_tri]
    m2 = n2[row_tri].astype(np.float64)
    z0 = a[row_tri, 2] + u * ab[row_tri, 2]  # z at v = 0
    dz = ac[row_tri, 2]
    eps = 1e-9
    v_lo = np.zeros_like(u)
    v_hi = 1.0 - u
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lo = (z_lo - z0) / dz
        t_hi = (z_hi - z0) / dz
    rising, falling, flat = dz > eps, dz < -eps, np.abs(dz) <= eps
    v_lo = np.where(rising, np.maximum(v_lo, t_lo), v_lo)
    v_hi = np.where(rising, np.minimum(v_hi, t_hi), v_hi)
    v_lo = np.where(falling, np.maximum(v_lo, t_hi), v_lo)
    v_hi = np.where(falling, np.minimum(v_hi, t_lo), v_hi)
    out_flat = flat & ((z0 < z_lo - eps) | (z0 > z_hi + eps))
    j_lo = np.ceil(v_lo * m2 - 1e-6).astype(np.int64)
    j_hi = np.floor(v_hi * m2 + 1e-6).astype(np.int64)
    count = np.where(out_flat, 0, np.maximum(0, j_hi - j_lo + 1))
    rows = np.nonzero(count)[0]
    row_tri, u, j_lo, count, m2 = row_tri[rows], u[rows], j_lo[rows], count[rows], m2[rows]

    start = 0
    total = np.cumsum(count)
    while start < len(rows):
        base = total[start - 1] if start else 0
        stop = max(start + 1, int(np.searchsorted(total, base + _SAMPLES_PER_CHUNK, side="right")))
        cnt = count[start:stop]
        sel = np.repeat(np.arange(start, stop), cnt)
        j = j_lo[sel] + (np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        owner = row_tri[sel]
        v = j / m2[sel]
        pts = a[owner, :2] + u[sel, None] * ab[owner, :2] + v[:, None] * ac[owner, :2]
        yield pts, owner
        start = stop


def _fill_triangles(tri_cells: np.ndarray, shape) -> np.ndarray:
    """Cells whose centre lies in any of the triangles (T, 3, 2), given in cell units (x = col)."""
    mask = np.zeros(shape, dtype=bool)
    x, y = tri_cells[..., 0], tri_cells[..., 1]
    c_lo = np.ceil(x.min(axis=1) - 0.5).astype(np.int64)
    c_hi = np.floor(x.max(axis=1) - 0.5).astype(np.int64)
    r_lo = np.ceil(y.min(axis=1) - 0.5).astype(np.int64)
    r_hi = np.floor(y.max(axis=1) - 0.5).astype(np.int64)
    size = np.maximum(c_hi - c_lo, r_hi - r_lo) + 1
    todo = size > 0
    for k in (2, 4, 8, 16, 32):
        sel = np.nonzero(todo & (size <= k))[0]
        todo[sel] = False
        dr, dc = np.mgrid[0:k, 0:k]
        dr, dc = dr.ravel(), dc.ravel()
        step = max(1, _SAMPLES_PER_CHUNK // (k * k))
        for s in range(0, len(sel), step):
            part = sel[s : s + step]
            rr = r_lo[part, None] + dr[None, :]
            cc = c_lo[part, None] + dc[None, :]
            inside = _in_triangle(tri_cells[part], cc + 0.5, rr + 0.5)
            inside &= (rr <= r_hi[part, None]) & (cc <= c_hi[part, None])
            _mark(mask, rr[inside], cc[inside])
    for t in np.nonzero(todo)[0]:
        rr, cc = np.mgrid[r_lo[t] : r_hi[t] + 1, c_lo[t] : c_hi[t] + 1]
        inside = _in_triangle(tri_cells[t : t + 1], cc.reshape(1, -1) + 0.5, rr.reshape(1, -1) + 0.5)[0]
        _mark(mask, rr.ravel()[inside], cc.ravel()[inside])
    return mask


def _in_triangle(tri, px, py) -> np.ndarray:
    """(T, K) bool: points (px, py) of shape (T, K) inside triangle t (either winding, edges in)."""
    x0, y0 = tri[:, 0, 0:1], tri[:, 0, 1:2]
    x1, y1 = tri[:, 1, 0:1], tri[:, 1, 1:2]
    x2, y2 = tri[:, 2, 0:1], tri[:, 2, 1:2]
    e0 = (x1 - x0) * (py - y0) - (y1 - y0) * (px - x0)
    e1 = (x2 - x1) * (py - y1) - (y2 - y1) * (px - x1)
    e2 = (x0 - x2) * (py - y2) - (y0 - y2) * (px - x2)
    eps = 1e-9
    return ((e0 >= -eps) & (e1 >= -eps) & (e2 >= -eps)) | ((e0 <= eps) & (e1 <= eps) & (e2 <= eps))


def _mark(mask, rows, cols) -> None:
    ok = (rows >= 0) & (rows < mask.shape[0]) & (cols >= 0) & (cols < mask.shape[1])
    mask[rows[ok], cols[ok]] = True


def _fill_solid_pockets(occupancy: np.ndarray, heights: np.ndarray) -> None:
    """Sampling finds surfaces only, so the inside of a thick wall or a box is not wall yet:
    non-free cells enclosed by wall and free cells become WALL, as high as the walls around."""
    solid = occupancy != OUTSIDE
    pockets = ndimage.binary_fill_holes(solid) & ~solid
    if not pockets.any():
        return
    labels, n = ndimage.label(pockets, structure=EIGHT)
    rim = ndimage.grey_dilation(np.where(occupancy == WALL, heights, 0.0), size=(3, 3))
    level = np.asarray(ndimage.maximum(rim, labels, np.arange(1, n + 1)), dtype=np.float32)
    occupancy[pockets] = WALL
    heights[pockets] = level[labels[pockets] - 1]


def _seal_diagonals(wall: np.ndarray) -> None:
    """Close every 2x2 block whose two wall cells touch only at a corner, in place."""
    while True:
        a, b = wall[:-1, :-1], wall[:-1, 1:]
        c, d = wall[1:, :-1], wall[1:, 1:]
        main = a & d & ~b & ~c
        anti = b & c & ~a & ~d
        if not (main.any() or anti.any()):
            return
        wall[:-1, 1:] |= main
        wall[:-1, :-1] |= anti


# ---------------------------------------------------------------- the simulator's copy of a mesh


def _sim_mesh(path, vertices, faces, up, floor, slcfg) -> Path:
    path = path.resolve()
    if up == "z" and abs(floor) < 1e-9 and path.suffix.lower() == ".obj":
        return path
    st = path.stat()
    key = hashlib.sha1(f"{path}|{st.st_mtime_ns}|{st.st_size}|{up}|{floor:.9f}".encode()).hexdigest()[:16]
    folder = Path(slcfg.mesh_cache_dir) if slcfg.mesh_cache_dir else _default_cache()
    target = folder / f"{path.stem}-{key}.obj"
    if not target.is_file():
        moved = vertices - np.array([0.0, 0.0, floor])
        try:
            folder.mkdir(parents=True, exist_ok=True)
            write_obj(target, moved, faces)
        except OSError as exc:
            raise NcmError(f"cannot write the simulator's mesh copy to {folder}: {exc.strerror or exc}") from None
    return target


def _default_cache() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ncm" / "meshes"


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Write a triangle OBJ atomically (parallel workers may read the same cache file)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as fh:
        fh.write("# written by ncm\n")
        np.savetxt(fh, vertices, fmt="v %.6f %.6f %.6f")
        np.savetxt(fh, np.asarray(faces, dtype=np.int64) + 1, fmt="f %d %d %d")
    os.replace(tmp, path)


# ---------------------------------------------------------------- plan -> mesh


def extrude_to_mesh(scene: Scene, path: str | Path, solid_outside: bool = True) -> Path:
    """Write an OBJ of ``scene``: every WALL cell as a box up to its ``heights`` value, floor quads
    under the FREE and WALL cells at z = 0, and (``solid_outside``) OUTSIDE cells that touch
    free space as full-height boxes, so a physics engine keeps robots out of them too.

    Boxes are merged row-runs of cells; the result is z-up in the scene's world frame and loads
    back (:func:`load_mesh_scene`) to the same grid at the same resolution.
    """
    path = Path(path)
    g = scene.geometry
    res = g.resolution
    occ = scene.occupancy
    solid_h = np.where(occ == WALL, scene.heights, 0.0).astype(np.float64)
    if solid_outside:
        touching = ndimage.binary_dilation(occ == FREE, structure=EIGHT) & (occ == OUTSIDE)
        solid_h[touching] = scene.wall_height
    levels = np.round(solid_h, 3)
    verts: list[np.ndarray] = []
    tris: list[np.ndarray] = []
    count = 0
    inset = _EXTRUDE_INSET_CELLS * res
    for h in np.unique(levels[levels > 0]):
        boxes = np.array(_rectangles(levels == h), dtype=np.float64)
        v, f = _boxes(boxes, g, float(h), inset)
        verts.append(v)
        tris.append(f + count)
        count += len(v)
    floor_boxes = np.array(_rectangles(occ != OUTSIDE), dtype=np.float64)
    if len(floor_boxes):
        v, f = _quads(floor_boxes, g)
        verts.append(v)
        tris.append(f + count)
    if not verts:
        raise NcmError(f"scene {scene.name} has nothing to extrude")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_obj(path, np.concatenate(verts), np.concatenate(tris))
    except OSError as exc:
        raise NcmError(f"cannot write mesh {path}: {exc.strerror or exc}") from None
    return path


def _rectangles(mask: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover ``mask`` by disjoint rectangles (r0, r1, c0, c1): runs along rows, merged down columns
    while the run is identical."""
    padded = np.zeros((mask.shape[0], mask.shape[1] + 2), dtype=np.int8)
    padded[:, 1:-1] = mask
    d = np.diff(padded, axis=1)
    sr, sc = np.nonzero(d == 1)
    er, ec = np.nonzero(d == -1)
    runs_by_row: dict[int, list[tuple[int, int]]] = {}
    for r, c0, c1 in zip(sr.tolist(), sc.tolist(), ec.tolist()):
        runs_by_row.setdefault(r, []).append((c0, c1))
    out = []
    open_runs: dict[tuple[int, int], int] = {}
    for r in range(mask.shape[0] + 1):
        runs = set(runs_by_row.get(r, ()))
        nxt = {}
        for key, r0 in open_runs.items():
            if key in runs:
                nxt[key] = r0
            else:
                out.append((r0, r, key[0], key[1]))
        for key in runs:
            nxt.setdefault(key, r)
        open_runs = nxt
    return out


def _corners(boxes: np.ndarray, g: GridGeometry, inset: float):
    res = g.resolution
    x0 = g.origin[0] + boxes[:, 2] * res + inset
    x1 = g.origin[0] + boxes[:, 3] * res - inset
    y0 = g.origin[1] + boxes[:, 0] * res + inset
    y1 = g.origin[1] + boxes[:, 1] * res - inset
    return x0, x1, y0, y1


def _boxes(boxes, g, height, inset):
    x0, x1, y0, y1 = _corners(boxes, g, inset)
    n = len(boxes)
    z0, z1 = np.zeros(n), np.full(n, height)
    # 8 corners: bottom 0-3 counter-clockwise from (x0, y0), top 4-7 above them
    v = np.stack(
        [np.stack(c, axis=1) for c in (
            (x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
            (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1),
        )], axis=1,
    ).reshape(-1, 3)
    # outward-facing sides and top (no bottom: it rests on the floor)
    local = np.array([
        [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6],
        [3, 0, 4], [3, 4, 7], [4, 5, 6], [4, 6, 7],
    ])
    f = (local[None, :, :] + 8 * np.arange(n)[:, None, None]).reshape(-1, 3)
    return v, f


def _quads(boxes, g):
    x0, x1, y0, y1 = _corners(boxes, g, 0.0)
    z = np.zeros(len(boxes))
    v = np.stack([np.stack(c, axis=1) for c in ((x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z))], axis=1)
    local = np.array([[0, 1, 2], [0, 2, 3]])  # counter-clockwise from above: normal +z
    f = (local[None, :, :] + 4 * np.arange(len(boxes))[:, None, None]).reshape(-1, 3)
    return v.reshape(-1, 3), f
