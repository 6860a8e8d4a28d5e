"""Depth images + poses of every robot -> one fused occupancy grid (explored / occupied).

Per robot and step (all robots in one compiled pass, ``_project_points_loop``; ``_project_numpy``
is the same computation vectorised, the fallback without numba and the reference of the tests):

- Pixels are subsampled (``pixel_stride_rows`` / ``pixel_stride_cols``) and back-projected with
  the pinhole model of ``CameraSpec`` (z-depth, focal = (W/2)/tan(hfov/2), row 0 at the top, the
  optical centre at the robot's position, ``mount_height`` above the floor, looking along the
  heading). Ranges are *planar* distances from the camera, so the seen area is a circular sector.
- Points between ``obstacle_min_height_m`` and ``obstacle_max_height_m`` are obstacle hits (pushed
  ``hit_push_m`` further along their ray, so that a face lying on a cell boundary -- common with
  grid-built scenes -- is mapped in the obstacle's cell, not the free one in front); points
  below the band are floor (open); points above it are overhangs and only let rays pass beneath.
  Returns beyond ``max_depth_m`` are dropped.
- Free space: every image column is a planar ray. It is open up to its visible end: the nearest
  obstacle hit of that column (minus ``free_stop_m``). A column with no hit within range -- only
  floor, overhangs, or no return at all -- is cleared up to ``max_depth_m`` when
  ``clear_empty_rays`` is on (as Active-Neural-SLAM-like mappers that paint the whole visible
  sector do), otherwise up to its farthest floor return. Rays are sampled at ``ray_step_m`` from a
  precomputed per-column table (thinned near the camera, where neighbouring rays nearly
  coincide), so a step is a handful of array operations. Floor points are only used where the
  rays do not reach (behind a low obstacle).
- Fusion keeps a small per-cell evidence count instead of freezing cells: a hit adds
  ``hit_evidence``, a cell crossed by a ray (and hit by no robot in the same step) loses
  ``miss_evidence``, clamped to [0, ``max_evidence``]; a cell is occupied while its evidence is
  positive. A new obstacle (a person, a chair pushed in) is occupied at once, and a cell that
  is re-scanned free a few times (it went away) is open again, while a wall that a ray
  merely grazes at a shallow angle in one frame survives.
- Each robot's own footprint (``robot.radius``) is explored and free -- it stands there -- unless
  a depth hit lands on it in the same step.
- Other robots (``robot_bodies``): the paper marks robots seen by others as occupied while they
  are there. Taken literally (``obstacle``: a body is just more points) that hurts twice: the
  ring of hits around a robot, just outside its footprint, walls that robot in for its own local
  planner (its cell lies inside the inflated ring), and a robot standing in a doorway makes the
  rooms behind it unreachable, which the loop can mistake for a finished map. With ``ignore``
  (default) a hit within ``radius + hit_push_m + robot_body_margin_m`` of another robot's centre
  -- poses are shared -- ends its ray (it occludes what lies behind) but is not written to the
  map, so the map holds the building only; the local planner keeps robots apart instead
  (``planner.local_avoid_robots``). Other moving things are handled by the re-labelling rule.

``update`` returns a copy of the map by default, so a caller can keep snapshots; pass
``copy=False`` for live arrays that the next ``update`` overwrites.

Per-robot maps (``Mapper(..., per_robot=True)``, off by default: ANS-DeCen asks for them):
besides the fused map, every robot keeps its own map, fused by the same evidence rule from its
own rays, hits and footprint only (``robot_maps``). A robot's map never sees another robot's
depth; only the body filter above uses the shared poses (a robot recognises another robot in its
image). The fused map's ``explored`` is exactly the union of the robots' ``explored``; its
``occupied`` fuses all robots' evidence, so it differs from the robots' own verdicts only on
cells that they saw differently (docs/ans.md measures how often). Without the flag nothing of
this is allocated or computed.
"""

from __future__ import annotations

import numpy as np

from ncm_cli.geodesic import disk
from ncm_cli.types import GridGeometry, Observation, OccupancyMap, RobotSpec

try:
    import numba
except ImportError:  # pragma: no cover - exercised where numba is absent
    numba = None


class Mapper:
    def __init__(self, geometry: GridGeometry, robot: RobotSpec, cfg_mapping, per_robot: bool = False):
        self.geometry = geometry
        self.per_robot = bool(per_robot)
        self.robot = robot
        cam = robot.camera
        cfg = cfg_mapping
        self.max_depth = float(cfg.max_depth_m)
        self.h_min = float(cfg.obstacle_min_height_m)
        self.h_max = float(cfg.obstacle_max_height_m)
        self.stride_r = max(1, int(cfg.pixel_stride_rows))
        self.stride_c = max(1, int(cfg.pixel_stride_cols))
        self.free_stop = float(cfg.free_stop_m)
        self.hit_push = float(cfg.hit_push_m)
        bodies = str(cfg.robot_bodies)
        if bodies not in ("ignore", "obstacle"):
            raise ValueError(f"mapping.robot_bodies must be 'ignore' or 'obstacle', got {bodies!r}")
        self.ignore_bodies = bodies == "ignore"
        self._body_r2 = (robot.radius + self.hit_push + float(cfg.robot_body_margin_m)) ** 2
        self.clear_empty_rays = bool(cfg.clear_empty_rays)
        self.hit_ev = int(cfg.hit_evidence)
        self.miss_ev = int(cfg.miss_evidence)
        self.max_ev = int(cfg.max_evidence)
        if not (0 < self.hit_ev <= self.max_ev <= 127 and self.miss_ev > 0):
            raise ValueError("mapping evidence must satisfy 0 < hit_evidence <= max_evidence <= 127, miss_evidence > 0")

        f = cam.focal_px
        # Sample the pixel centres in the middle of each stride block.
        self._r0 = self.stride_r // 2
        self._c0 = self.stride_c // 2
        rows = np.arange(self._r0, cam.height, self.stride_r)
        cols = np.arange(self._c0, cam.width, self.stride_c)
        right = (cols + 0.5 - cam.width / 2.0) / f  # lateral offset per metre of depth, + = right
        down = (rows + 0.5 - cam.height / 2.0) / f  # height drop per metre of depth
        self._left = (-right).astype(np.float32)  # (C,)
        self._range_per_z = np.sqrt(1.0 + right**2).astype(np.float32)  # planar range / z
        self._down = down.astype(np.float32)  # (R,)
        self._col_angle = np.arctan2(-right, 1.0)  # (C,) ray bearing relative to the heading
        self._mount = float(cam.mount_height)

        step = float(cfg.ray_step_m)
        n_samples = int(np.ceil(self.max_depth / step)) + 1
        ray_s = np.minimum(np.arange(n_samples) * step, self.max_depth)  # (K,)
        # Near the camera neighbouring rays are much closer than a sample step: thin them out
        # (every 2^j-th column) so that the lateral spacing stays about ``ray_step_m``.
        d_angle = float(np.abs(np.diff(self._col_angle)).max()) if len(cols) > 1 else np.pi
        thin = np.floor(np.log2(np.maximum(1.0, step / np.maximum(ray_s * d_angle, 1e-9))))
        every = (2 ** thin).astype(np.int64)  # (K,)
        cc, kk = np.nonzero((np.arange(len(cols))[:, None] % every[None, :]) == 0)
        self._ray_c = cc  # (M,) column of each kept sample
        self._ray_sm = ray_s[kk].astype(np.float32)  # (M,) its range

        res = geometry.resolution
        fp = disk(int(np.ceil(robot.radius / res)))
        yy, xx = np.nonzero(fp)
        r = fp.shape[0] // 2
        off = np.stack([yy - r, xx - r], axis=1)
        # Cells whose centre lies under the robot body.
        keep = np.hypot(off[:, 0], off[:, 1]) * res <= robot.radius + 1e-9
        self._footprint = off[keep]  # (F, 2)

        h, w = geometry.shape
        self._hw = h * w
        self._hit_now = np.zeros(self._hw, dtype=bool)
        self.n_robots = 0
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, n_robots: int | None = None) -> None:
        h, w = self.geometry.shape
        self.explored = np.zeros((h, w), dtype=bool)
        self.occupied = np.zeros((h, w), dtype=bool)
        self.evidence = np.zeros((h, w), dtype=np.int8)
        self.n_robots = int(n_robots) if n_robots else 0
        self._by_robot = np.zeros((self.n_robots, h, w), dtype=bool)
        if self.per_robot:
            self._robot_evidence = np.zeros((self.n_robots, h, w), dtype=np.int8)
            self._robot_occupied = np.zeros((self.n_robots, h, w), dtype=bool)
            self._robot_hit_now = np.zeros(self.n_robots * h * w, dtype=bool)
        self.updates = 0

    @property
    def map(self) -> OccupancyMap:
        """The live map (arrays change on the next ``update``)."""
        return OccupancyMap(self.geometry, self.explored, self.occupied)

    def robot_maps(self, copy: bool = True) -> list[OccupancyMap]:
        """Each robot's own map (``per_robot=True`` only): its ``explored`` is ``explored_by_robot[i]``.
        ``copy=False``: live arrays that the next ``update`` overwrites."""
        if not self.per_robot:
            raise RuntimeError("per-robot maps were not asked for: build the Mapper with per_robot=True")
        pick = (lambda a: a.copy()) if copy else (lambda a: a)
        return [OccupancyMap(self.geometry, pick(self._by_robot[i]), pick(self._robot_occupied[i]))
                for i in range(self.n_robots)]

    @property
    def explored_by_robot(self) -> np.ndarray:
        """(N, H, W) bool: cells each robot has seen (or stood on) itself."""
        return self._by_robot

    def explored_cells_by_robot(self) -> np.ndarray:
        return self._by_robot.reshape(self.n_robots, -1).sum(axis=1)

    def explored_area_by_robot(self) -> np.ndarray:
        """(N,) square metres each robot explored itself."""
        return self.explored_cells_by_robot() * self.geometry.resolution**2

    def overlap_ratio(self) -> float:
        """sum over robots of their own explored area / fused explored area - 1 (0 = no overlap)."""
        union = int(self.explored.sum())
        if union == 0 or self.n_robots == 0:
            return 0.0
        return float(self.explored_cells_by_robot().sum()) / union - 1.0

    # ----------------------------------------------------------------- update
    def update(self, obs: Observation, copy: bool = True) -> OccupancyMap:
        poses = np.asarray(obs.poses, dtype=np.float64).reshape(-1, 3)
        n = len(poses)
        if n != self.n_robots:
            if self.updates:
                raise ValueError(f"the mapper saw {self.n_robots} robots, now {n}: call reset() between episodes")
            self.reset(n)
        if obs.depth is None:
            raise ValueError("the mapper needs depth images (the simulator returned none)")

        hit_idx, hit_robot, free_idx, free_robot = self._project(poses, np.asarray(obs.depth))
        fp_idx, fp_robot = self._footprint_cells(poses)

        self._vote(self.evidence.reshape(-1), self.occupied.reshape(-1), self._hit_now, hit_idx, free_idx, fp_idx)
        exp = self.explored.reshape(-1)
        exp[hit_idx] = True
        exp[free_idx] = True
        exp[fp_idx] = True
        by = self._by_robot.reshape(n, -1)
        by[hit_robot, hit_idx] = True
        by[free_robot, free_idx] = True
        by[fp_robot, fp_idx] = True
        if self.per_robot:
            self._update_robot_maps(hit_idx, hit_robot, free_idx, free_robot, fp_idx, fp_robot)
        self.updates += 1
        if copy:
            return OccupancyMap(self.geometry, self.explored.copy(), self.occupied.copy())
        return self.map

    def _update_robot_maps(self, hit_idx, hit_robot, free_idx, free_robot, fp_idx, fp_robot) -> None:
        """The fused rule of ``update`` on each robot's own evidence: indices into the stacked
        (N, H, W) arrays, so that a robot's hits only shield its own misses."""
        hw = self._hw
        hits = hit_robot * hw + hit_idx
        free = free_robot * hw + free_idx
        feet = fp_robot * hw + fp_idx
        self._vote(self._robot_evidence.reshape(-1), self._robot_occupied.reshape(-1), self._robot_hit_now, hits, free, feet)

    def _vote(self, ev: np.ndarray, occ: np.ndarray, hit_now: np.ndarray, hits: np.ndarray, free: np.ndarray,
              feet: np.ndarray) -> None:
        """One step's evidence on flat cell indices: a hit adds ``hit_ev``, a ray passing through
        without a hit this step takes ``miss_ev``, a robot's footprint clears; ``occ`` follows."""
        hit_now[hits] = True
        miss = free[~hit_now[free]]
        # Fancy assignment with repeated indices writes one value: one vote per cell and step.
        ev[hits] = np.minimum(ev[hits].astype(np.int16) + self.hit_ev, self.max_ev).astype(np.int8)
        ev[miss] = np.maximum(ev[miss].astype(np.int16) - self.miss_ev, 0).astype(np.int8)
        feet_free = feet[~hit_now[feet]]
        ev[feet_free] = 0
        hit_now[hits] = False
        for idx in (hits, miss, feet_free):
            occ[idx] = ev[idx] > 0

    def _cells_flat(self, x: np.ndarray, y: np.ndarray, *extra: np.ndarray):
        """World points -> flat cell indices of those inside the map (and the matching extras)."""
        g = self.geometry
        col = np.floor((x - g.origin[0]) / g.resolution).astype(np.int64)
        row = np.floor((y - g.origin[1]) / g.resolution).astype(np.int64)
        h, w = g.shape
        ok = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        flat = row[ok] * w + col[ok]
        return (flat, *(e[ok] for e in extra))

    def _project(self, poses: np.ndarray, depth: np.ndarray):
        if _project_points_jit is not None:
            return self._project_compiled(poses, depth)
        return self._project_numpy(poses, depth)

    def _project_compiled(self, poses: np.ndarray, depth: np.ndarray):
        """``_project_numpy`` as one compiled pass (``_project_points_loop``): the same float32 and
        float64 operations in the same order, so the same cells: 0.7 ms a step instead of 2.7 with 3
        robots on lab_ipa, 37 instead of 96 with 100 (docs/results.md#performance)."""
        z = np.ascontiguousarray(depth[:, self._r0 :: self.stride_r, self._c0 :: self.stride_c], dtype=np.float32)
        g = self.geometry
        inv = 1.0 / g.resolution
        px, py = poses[:, 0].copy(), poses[:, 1].copy()
        bearing = poses[:, 2:3] + self._col_angle[None, :]  # (N, C)
        f32 = np.float32
        return _project_points_jit(
            z, self._range_per_z, self._down, self._left, np.cos(poses[:, 2]), np.sin(poses[:, 2]), px, py,
            f32(self._mount), f32(self.max_depth), f32(self.h_min), f32(self.h_max), f32(self.free_stop),
            f32(self.hit_push), bool(self.clear_empty_rays), self._ray_c, self._ray_sm,
            (np.cos(bearing) * inv).astype(np.float32), (np.sin(bearing) * inv).astype(np.float32),
            ((px - g.origin[0]) * inv).astype(np.float32), ((py - g.origin[1]) * inv).astype(np.float32),
            float(g.origin[0]), float(g.origin[1]), float(g.resolution), g.shape[0], g.shape[1],
            bool(self.ignore_bodies and len(poses) > 1), float(self._body_r2),
        )

    def _project_numpy(self, poses: np.ndarray, depth: np.ndarray):
        n = len(poses)
        z = depth[:, self._r0 :: self.stride_r, self._c0 :: self.stride_c].astype(np.float32, copy=False)
        z = np.where(np.isfinite(z), z, 0.0).astype(np.float32, copy=False)  # (N, R, C)
        rng = z * self._range_per_z
        height = self._mount - z * self._down[:, None]
        inrange = (z > 0) & (rng <= self.max_depth)
        obstacle = inrange & (height >= self.h_min) & (height <= self.h_max)
        floor = inrange & (height < self.h_min)

        # Visible end of every column: its nearest obstacle hit.
        hit_rng = np.where(obstacle, rng, np.inf).min(axis=1)  # (N, C)
        has_hit = np.isfinite(hit_rng)
        if self.clear_empty_rays:
            empty_end = np.full_like(hit_rng, self.max_depth)
        else:
            empty_end = np.where(floor, rng, 0.0).max(axis=1)
        end = np.where(has_hit, hit_rng - self.free_stop, empty_end)

        cos_t, sin_t = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        px, py = poses[:, 0], poses[:, 1]
        robot_of = np.broadcast_to(np.arange(n)[:, None, None], z.shape)

        # Obstacle hits, and the floor points that the rays miss (behind a low obstacle), in the world.
        pts = obstacle | (floor & (rng > end[:, None, :]))
        zi = z[pts]
        li = np.broadcast_to(self._left, z.shape)[pts]
        ri = robot_of[pts]
        is_hit = obstacle[pts]
        # A hit lies on the surface; a face on a cell boundary would land in the free cell in
        # front about half the time. Push hits a little along the ray, into the surface's cell.
        zi = np.where(is_hit, zi * (1.0 + self.hit_push / np.maximum(rng[pts], 1e-6)), zi)
        ci, si = cos_t[ri], sin_t[ri]
        wx = px[ri] + zi * (ci - li * si)
        wy = py[ri] + zi * (si + li * ci)

        # Ray samples in front of the visible end, in cell units straight away.
        g = self.geometry
        inv = 1.0 / g.resolution
        bearing = poses[:, 2:3] + self._col_angle[None, :]  # (N, C)
        dcx = (np.cos(bearing) * inv).astype(np.float32)[:, self._ray_c]  # (N, M)
        dcy = (np.sin(bearing) * inv).astype(np.float32)[:, self._ray_c]
        cx0 = ((px - g.origin[0]) * inv).astype(np.float32)[:, None]
        cy0 = ((py - g.origin[1]) * inv).astype(np.float32)[:, None]
        s = self._ray_sm[None, :]
        col = np.floor(cx0 + s * dcx).astype(np.int64)  # (N, M)
        row = np.floor(cy0 + s * dcy).astype(np.int64)
        h, w = g.shape
        take = (s <= end[:, self._ray_c]) & (row >= 0) & (row < h) & (col >= 0) & (col < w)
        ray_idx = (row * w + col)[take]
        ray_robot = np.broadcast_to(np.arange(n)[:, None], take.shape)[take]
        return self._finish_projection(poses, n, wx, wy, ri, is_hit, ray_idx, ray_robot)

    def _finish_projection(self, poses, n, wx, wy, ri, is_hit, ray_idx, ray_robot):
        """The projected points (obstacle hits and unreached floor) and ray samples -> the cells
        hit and the cells seen free, with the robot that saw each."""
        if self.ignore_bodies and n > 1:
            # Hits on another robot's body (poses are shared) occlude the ray but are no map
            # obstacle: see the module notes.
            is_hit = is_hit & ~self._on_other_robot(wx, wy, ri, poses)
        flat, ri, is_hit = self._cells_flat(wx, wy, ri, is_hit)
        hit_idx, hit_robot = flat[is_hit], ri[is_hit]
        floor_idx, floor_robot = flat[~is_hit], ri[~is_hit]
        free_idx = np.concatenate([ray_idx, floor_idx])
        free_robot = np.concatenate([ray_robot, floor_robot])
        return hit_idx, hit_robot, free_idx, free_robot

    def _on_other_robot(self, wx, wy, ri, poses) -> np.ndarray:
        """Whether each point lies on the body of a robot other than the one that saw it."""
        if _on_other_robot_jit is not None:
            # The (points x robots) arrays below cost ~1.8 s a step with 100 robots; the loop
            # tests the same float64 expression, so the answer is bit-for-bit the same.
            return _on_other_robot_jit(
                np.ascontiguousarray(wx, dtype=np.float64), np.ascontiguousarray(wy, dtype=np.float64),
                np.ascontiguousarray(ri, dtype=np.int64), np.ascontiguousarray(poses[:, 0], dtype=np.float64),
                np.ascontiguousarray(poses[:, 1], dtype=np.float64), float(self._body_r2),
            )
        dx = wx[:, None] - poses[None, :, 0]
        dy = wy[:, None] - poses[None, :, 1]
        near = (dx * dx + dy * dy) <= self._body_r2  # (P, N)
        near[np.arange(len(ri)), ri] = False
        return near.any(axis=1)

    def _footprint_cells(self, poses: np.ndarray):
        cells = self.geometry.world_to_cell(poses[:, :2])  # (N, 2)
        all_cells = cells[:, None, :] + self._footprint[None, :, :]  # (N, F, 2)
        robot_of = np.broadcast_to(np.arange(len(poses))[:, None], all_cells.shape[:2])
        ok = self.geometry.inside(all_cells)
        flat = all_cells[..., 0][ok] * self.geometry.shape[1] + all_cells[..., 1][ok]
        return flat, robot_of[ok]


def _on_other_robot_loop(wx, wy, ri, px, py, r2):
    """``Mapper._on_other_robot`` as a loop (compiled with numba), the same float64 test
    ``dx * dx + dy * dy <= r2``. Robots are visited in x order from a slightly widened
    ``x - r`` on, and the scan stops past ``x + r``: only a cheap pre-filter, the exact test decides."""
    n_pts = wx.shape[0]
    order = np.argsort(px)
    sx = px[order]
    sy = py[order]
    r = np.sqrt(r2) * (1.0 + 1e-9) + 1e-12
    out = np.zeros(n_pts, dtype=np.bool_)
    for p in range(n_pts):
        x = wx[p]
        y = wy[p]
        own = ri[p]
        k = np.searchsorted(sx, x - r)
        while k < sx.shape[0] and sx[k] <= x + r:
            if order[k] != own:
                dx = x - sx[k]
                dy = y - sy[k]
                if dx * dx + dy * dy <= r2:
                    out[p] = True
                    break
            k += 1
    return out


def _project_points_loop(z, range_per_z, down, left, cos_t, sin_t, px, py, mount, max_depth, h_min, h_max,
                         free_stop, hit_push, clear_empty_rays, ray_c, ray_sm, dcx, dcy, cx0, cy0,
                         origin_x, origin_y, resolution, h, w, ignore_bodies, body_r2):
    """``Mapper._project_numpy`` as loops (compiled with numba). Every quantity keeps the dtype
    that numpy gives it there (float32 for depth-derived values, with the float settings rounded
    to float32 as numpy does for a Python scalar, float64 for world coordinates), and the cells
    come out in the same order."""
    n, n_rows, n_cols = z.shape
    n_rays = ray_c.shape[0]
    zero = np.float32(0.0)
    one = np.float32(1.0)
    eps = np.float32(1e-6)
    wx = np.empty(n * n_rows * n_cols, dtype=np.float64)
    wy = np.empty(n * n_rows * n_cols, dtype=np.float64)
    ri = np.empty(n * n_rows * n_cols, dtype=np.int64)
    is_hit = np.empty(n * n_rows * n_cols, dtype=np.bool_)
    ray_idx = np.empty(n * n_rays, dtype=np.int64)
    ray_robot = np.empty(n * n_rays, dtype=np.int64)
    end = np.empty(n_cols, dtype=np.float32)
    depth = np.empty((n_rows, n_cols), dtype=np.float32)  # one robot's image: z (0 = no return),
    ranges = np.empty((n_rows, n_cols), dtype=np.float32)  # planar range,
    heights = np.empty((n_rows, n_cols), dtype=np.float32)  # height above the floor
    n_pts = 0
    n_ray = 0
    for k in range(n):
        for r in range(n_rows):
            for c in range(n_cols):
                zv = z[k, r, c]
                if not np.isfinite(zv):
                    zv = zero
                depth[r, c] = zv
                ranges[r, c] = zv * range_per_z[c]
                heights[r, c] = mount - zv * down[r]
        # The visible end of every column: its nearest obstacle hit (or the empty-ray rule).
        for c in range(n_cols):
            hit_rng = np.float32(np.inf)
            floor_max = zero
            for r in range(n_rows):
                rng = ranges[r, c]
                height = heights[r, c]
                if depth[r, c] > zero and rng <= max_depth:
                    if height >= h_min and height <= h_max:
                        if rng < hit_rng:
                            hit_rng = rng
                    elif height < h_min and rng > floor_max:
                        floor_max = rng
            if np.isfinite(hit_rng):
                end[c] = hit_rng - free_stop
            elif clear_empty_rays:
                end[c] = max_depth
            else:
                end[c] = floor_max
        # Obstacle hits and the floor points that the rays miss, in the world.
        for r in range(n_rows):
            for c in range(n_cols):
                zv = depth[r, c]
                rng = ranges[r, c]
                height = heights[r, c]
                if not (zv > zero and rng <= max_depth):
                    continue
                obstacle = height >= h_min and height <= h_max
                if not (obstacle or (height < h_min and rng > end[c])):
                    continue
                zi = zv
                if obstacle:
                    zi = zv * (one + hit_push / (rng if rng > eps else eps))
                li = np.float64(left[c])
                zd = np.float64(zi)
                wx[n_pts] = px[k] + zd * (cos_t[k] - li * sin_t[k])
                wy[n_pts] = py[k] + zd * (sin_t[k] + li * cos_t[k])
                ri[n_pts] = k
                is_hit[n_pts] = obstacle
                n_pts += 1
        # Ray samples in front of the visible end, in cell units.
        for m in range(n_rays):
            s = ray_sm[m]
            c = ray_c[m]
            if not s <= end[c]:
                continue
            col = np.int64(np.floor(cx0[k] + s * dcx[k, c]))
            row = np.int64(np.floor(cy0[k] + s * dcy[k, c]))
            if row >= 0 and row < h and col >= 0 and col < w:
                ray_idx[n_ray] = row * w + col
                ray_robot[n_ray] = k
                n_ray += 1
    wx, wy, ri, is_hit = wx[:n_pts], wy[:n_pts], ri[:n_pts], is_hit[:n_pts]
    if ignore_bodies:
        is_hit &= ~_on_other_robot_jit(wx, wy, ri, px, py, body_r2)
    # The points' cells (those on the map): hits, then the free ones after the ray samples.
    hit_idx = np.empty(n_pts, dtype=np.int64)
    hit_robot = np.empty(n_pts, dtype=np.int64)
    free_idx = np.empty(n_ray + n_pts, dtype=np.int64)
    free_robot = np.empty(n_ray + n_pts, dtype=np.int64)
    free_idx[:n_ray] = ray_idx[:n_ray]
    free_robot[:n_ray] = ray_robot[:n_ray]
    n_hit = 0
    n_free = n_ray
    for p in range(n_pts):
        col = np.int64(np.floor((wx[p] - origin_x) / resolution))
        row = np.int64(np.floor((wy[p] - origin_y) / resolution))
        if not (row >= 0 and row < h and col >= 0 and col < w):
            continue
        if is_hit[p]:
            hit_idx[n_hit] = row * w + col
            hit_robot[n_hit] = ri[p]
            n_hit += 1
        else:
            free_idx[n_free] = row * w + col
            free_robot[n_free] = ri[p]
            n_free += 1
    return hit_idx[:n_hit], hit_robot[:n_hit], free_idx[:n_free], free_robot[:n_free]


_project_points_jit = (
    numba.njit(cache=True, nogil=True, error_model="numpy")(_project_points_loop) if numba is not None else None
)

_on_other_robot_jit = (
    numba.njit(cache=True, nogil=True, error_model="numpy")(_on_other_robot_loop) if numba is not None else None
)
