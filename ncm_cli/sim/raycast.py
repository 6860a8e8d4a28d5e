"""Depth images of a 2.5D height field by exact ray casting, all robots and pixels at once.

Every image column is one horizontal ray from the camera. The ray crosses the grid's vertical
lines (x = const) and horizontal lines (y = const) at two arithmetic sequences of distances
``t_k``; at each crossing it leaves one cell and enters another, and blocks the pixel rows of
its column whose ray is at or below ``max(h_left, h_entered)`` there, i.e. whose vertical slope
``s <= a_k = (h_k - cam_h) / t_k``. Within a column the rows are evenly spaced in ``s``, so the
rows a crossing blocks are all rows from ``i_k = ceil(c - a_k * g)`` down; with the running
minimum of ``i_k`` over the crossings, the first crossing that blocks row ``i`` is the number of
crossings whose ``i_k > i``: one histogram and one cumulative sum for all columns at once. The
two sequences are handled separately and the nearer hit wins, so they never need merging.

When the blocking crossing leaves a cell whose top the ray reached inside that cell, the hit
is on the top, at ``(cam_h - h) / -s``, but not before the cell begins (the previous crossing
of either sequence, known in closed form). The floor (z = 0) is everywhere, so it is added
analytically (``r = cam_h / -s``) and free cells count as empty. Other robots are solid
cylinders, intersected analytically. Horizontal distance ``r`` along a column whose ray is
``phi`` off the optical axis is z-depth ``r cos(phi)``.
"""

from __future__ import annotations

import numpy as np

from ncm_cli.types import CameraSpec

try:  # optional: the same algorithm as one compiled loop per column, several times faster
    import numba
except ImportError:  # pragma: no cover - exercised where numba is absent
    numba = None

_TINY = 1e-7  # direction components below this count as parallel to a grid axis
_F = np.float32


class HeightFieldCamera:
    """Renders z-depth images of a height field for cameras at given poses."""

    def __init__(
        self,
        heights: np.ndarray,
        origin: tuple[float, float],
        resolution: float,
        camera: CameraSpec,
        robot_radius: float,
        robot_height: float,
    ):
        self.cam = camera
        self.res = float(resolution)
        self.robot_radius = float(robot_radius)
        self.robot_height = float(robot_height)

        f = camera.focal_px
        u = (camera.width / 2.0 - (np.arange(camera.width) + 0.5)) / f  # + = left of the axis
        v = (camera.height / 2.0 - (np.arange(camera.height) + 0.5)) / f  # + = up
        self.phi = np.arctan(u)  # (W,)
        self.cos_phi = np.cos(self.phi)
        self.slope = (v[:, None] * self.cos_phi[None, :]).astype(np.float64)  # (H, W) dz / dr
        # A crossing may close the last cell a little past the far plane; a cell's exit lies
        # within res * sqrt(2) of its entry in at least one of the two sequences.
        self.r_lim = camera.far / self.cos_phi + 1.5 * self.res  # (W,)
        # Row i of column j is blocked by slope a when i >= c - a * g_j.
        self.row_c = camera.height / 2.0 - 0.5
        self.row_g = f / self.cos_phi  # (W,)
        with np.errstate(divide="ignore"):
            floor = np.where(self.slope < 0, camera.mount_height / -self.slope, np.inf)
        self.floor_r = floor  # (H, W)
        self.bottom = int(np.argmax(v < 0))  # first row looking below the horizon

        # Free cells hold nothing (the floor is analytic). A margin of "nothing" wide enough
        # that no crossing within reach of the camera indexes past the array.
        self.margin = int(np.ceil(self.r_lim.max() / self.res)) + 3
        h = np.asarray(heights, dtype=_F)
        h = np.where(h > 0, h, _F(-np.inf)).astype(_F)
        h = np.pad(h, self.margin, constant_values=_F(-np.inf))
        self.rows, self.cols = h.shape
        self.grid = h
        self.flat = h.ravel()
        finite = h[np.isfinite(h)]
        self.h_max = float(finite.max()) if finite.size else 0.0
        self.origin = (float(origin[0]) - self.margin * self.res, float(origin[1]) - self.margin * self.res)

    def render(
        self, xy: np.ndarray, theta: np.ndarray, others: np.ndarray | None = None, compiled: bool | None = None
    ) -> np.ndarray:
        """(N, H, W) float32 z-depth for cameras at ``xy`` (N, 2) facing ``theta`` (N,).

        ``others`` (M, 2) are robot centres drawn as cylinders; a camera never sees the robot it
        sits on (a centre equal to its own position is skipped). ``compiled``: use the numba
        loop (default: when numba is installed) or the numpy arrays (False); same result.
        """
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        theta = np.asarray(theta, dtype=np.float64).reshape(-1)
        if compiled is None:
            compiled = _march_columns_jit is not None
        if compiled:
            r = self._march(xy, theta)
        else:
            r = self._arrays(xy, theta)
        if others is not None and len(others):
            alpha = theta[:, None] + self.phi[None, :]
            centres = np.asarray(others, dtype=np.float64).reshape(-1, 2)
            if compiled and _cylinders_jit is not None:
                # (cameras x robots x columns) arrays and a Python loop over every pair that
                # meets cost ~0.4 s a step with 100 robots; the loop does the same float64 maths.
                _cylinders_jit(
                    r, xy, np.cos(alpha), np.sin(alpha), centres, self.slope, float(self.cam.mount_height),
                    self.robot_radius**2, self.robot_height,
                )
            else:
                self._cylinders(r, xy, np.cos(alpha), np.sin(alpha), centres)
        z = r * self.cos_phi[None, None, :]
        z[~((z >= self.cam.near) & (z <= self.cam.far))] = 0.0
        return z.astype(np.float32)

    def _march(self, xy: np.ndarray, theta: np.ndarray) -> np.ndarray:
        if _march_columns_jit is None:
            raise RuntimeError("numba is not installed")
        n = len(xy)
        out = np.empty((n, self.cam.width, self.cam.height))
        out[:] = self.floor_r.T[None]
        _march_columns_jit(
            self.grid, self.origin, self.res, xy, theta, self.phi, self.slope, self.row_c, self.row_g,
            self.r_lim, float(self.cam.mount_height), self.h_max, out,
        )
        return out.transpose(0, 2, 1)

    def _arrays(self, xy: np.ndarray, theta: np.ndarray) -> np.ndarray:
        alpha = theta[:, None] + self.phi[None, :]  # (N, W)
        dx = np.cos(alpha)
        dy = np.sin(alpha)
        dx = np.where(np.abs(dx) < _TINY, _TINY, dx)
        dy = np.where(np.abs(dy) < _TINY, _TINY, dy)
        gx = np.broadcast_to(((xy[:, 0] - self.origin[0]) / self.res)[:, None], dx.shape)
        gy = np.broadcast_to(((xy[:, 1] - self.origin[1]) / self.res)[:, None], dx.shape)

        seq_x = self._crossings(gx, gy, dx, dy, along_cols=True)
        seq_y = self._crossings(gy, gx, dy, dx, along_cols=False)
        r = np.minimum(self._first_hit(seq_x, seq_y), self._first_hit(seq_y, seq_x))
        np.minimum(r, self.floor_r[None], out=r)
        return r

    def _crossings(self, g, g_other, d, d_other, along_cols: bool) -> dict:
        """One sequence of line crossings for every (camera, column) ray: arrays (N*W, K)."""
        n, w = d.shape
        res = self.res
        pos = d > 0
        step = np.where(pos, 1, -1)
        # Strictly ahead of the camera, so that every t_k > 0.
        first = np.where(pos, np.floor(g) + 1.0, np.ceil(g) - 1.0)
        spacing = res / np.abs(d)
        t0 = (first - g) * res / d
        r_lim = self.r_lim[None, :]
        count = int(np.ceil(np.max((r_lim - t0) / spacing))) + 1
        count = max(count, 1)
        k = np.arange(count, dtype=_F)
        t = (t0.astype(_F).reshape(-1, 1) + spacing.astype(_F).reshape(-1, 1) * k)  # (NW, K)
        # Lines more than K cells away cannot be reached; the cross coordinate is evaluated
        # at most r_lim away so that it stays inside the margin.
        tc = np.minimum(t, np.broadcast_to(r_lim, (n, w)).astype(_F).reshape(-1, 1))
        cross = (g_other.astype(_F).reshape(-1, 1) + tc * (d_other / res).astype(_F).reshape(-1, 1)).astype(np.int64)
        after0 = (first + (step - 1) // 2).astype(np.int64).reshape(-1, 1)
        line = after0 + step.reshape(-1, 1) * np.arange(count, dtype=np.int64)
        if along_cols:
            idx_after = cross * self.cols + line
            idx_before = idx_after - step.reshape(-1, 1)
        else:
            idx_after = line * self.cols + cross
            idx_before = idx_after - (step * self.cols).reshape(-1, 1)
        h_before = self.flat[idx_before]
        h = np.maximum(self.flat[idx_after], h_before)
        # Rows blocked: i >= c - g * (h - cam_h) / t; crossings past reach block nothing.
        g_row = np.broadcast_to(self.row_g.astype(_F)[None, :], (n, w)).reshape(-1, 1)
        rowf = self.row_c - (h - _F(self.cam.mount_height)) * (g_row / t)
        rowf[t > np.broadcast_to(r_lim, (n, w)).astype(_F).reshape(-1, 1)] = np.inf
        hgt = self.cam.height
        np.clip(rowf, 0, hgt, out=rowf)
        rows = np.ceil(rowf).astype(np.int64)
        np.minimum.accumulate(rows, axis=1, out=rows)
        return {
            "t": t,
            "h_before": h_before,
            "rows": rows,
            "t0": t0.reshape(-1),
            "spacing": spacing.reshape(-1),
            "shape": (n, w, count),
        }

    def _first_hit(self, seq: dict, other: dict) -> np.ndarray:
        """(N, H, W) horizontal distance of the first hit along sequence ``seq``."""
        n, w, count = seq["shape"]
        hgt = self.cam.height
        nw = n * w
        bins = seq["rows"] + (np.arange(nw) * (hgt + 1))[:, None]
        hist = np.bincount(bins.ravel(), minlength=nw * (hgt + 1))
        cum = np.cumsum(hist).reshape(nw, hgt + 1)[:, :hgt]
        # Crossings of column q occupy flat sample indices [q*K, (q+1)*K); every column puts
        # exactly K entries in the histogram, so cum - q*K counts column q's crossings so far.
        q = np.arange(nw)[:, None]
        first = count - (cum - q * count)  # (NW, H): index of the first blocking crossing
        hit = first < count
        flat = q * count + np.minimum(first, count - 1)
        t_hit = seq["t"].ravel()[flat].astype(np.float64)
        r = t_hit.copy()
        b = self.bottom
        # Looking down, the hit may be the top of the cell left behind.
        tb = t_hit[:, b:]
        hb = seq["h_before"].ravel()[flat[:, b:]]
        s = np.broadcast_to(self.slope[b:].T[None], (n, w, hgt - b)).reshape(nw, hgt - b)
        r_top = (self.cam.mount_height - hb) / -s
        prev_same = tb - seq["spacing"][:, None]
        t0_o = other["t0"][:, None]
        sp_o = other["spacing"][:, None]
        prev_other = t0_o + np.floor((tb - t0_o) / sp_o) * sp_o
        start = np.maximum(np.maximum(prev_same, prev_other), 0.0)
        r[:, b:] = np.minimum(tb, np.maximum(r_top, start))
        r[~hit] = np.inf
        return r.reshape(n, w, hgt).transpose(0, 2, 1)

    def _cylinders(self, r: np.ndarray, xy, dx, dy, centres) -> None:
        """Lower ``r`` (N, H, W) where another robot's cylinder is nearer."""
        cam_h = self.cam.mount_height
        rel = xy[:, None, :] - centres[None, :, :]  # (N, M, 2) camera minus centre
        dist2 = (rel**2).sum(-1)
        own = dist2 < 1e-12
        b = rel[:, :, None, 0] * dx[:, None, :] + rel[:, :, None, 1] * dy[:, None, :]  # (N, M, W)
        disc = b * b - (dist2[:, :, None] - self.robot_radius**2)
        root = np.sqrt(np.maximum(disc, 0.0))
        t_in = -b - root
        t_out = -b + root
        meets = (disc > 0) & (t_out > 0) & ~own[:, :, None]
        for i, m in zip(*np.nonzero(meets.any(axis=2))):
            cols = np.nonzero(meets[i, m])[0]
            tin = np.maximum(t_in[i, m, cols], 0.0)[None, :]
            tout = t_out[i, m, cols][None, :]
            ss = self.slope[:, cols]
            z_in = cam_h + ss * tin
            side = (z_in >= 0.0) & (z_in <= self.robot_height)
            with np.errstate(divide="ignore", invalid="ignore"):
                r_top = (self.robot_height - cam_h) / ss
            top = (z_in > self.robot_height) & (ss < 0) & (r_top >= tin) & (r_top <= tout)
            hit = np.where(side, tin, np.where(top, r_top, np.inf))
            r[i][:, cols] = np.minimum(r[i][:, cols], hit)


def _march_columns(heights, origin, res, xy, theta, phi, slope, row_c, row_g, r_lim, cam_h, h_max, out):
    """Per column: walk the cells the ray crosses (DDA) and settle rows as they get blocked.

    ``out`` (N, W, H) holds the analytic floor distances on entry and the nearest hit on exit.
    Rows settle from the bottom up; a column ends at its reach, when every row is settled, or
    when no cell further away could block the rows still open (their slope exceeds what the
    tallest cell could reach from there).
    """
    n_cam = xy.shape[0]
    n_col = phi.shape[0]
    n_row = slope.shape[0]
    rows, cols = heights.shape
    for n in range(n_cam):
        gx = (xy[n, 0] - origin[0]) / res
        gy = (xy[n, 1] - origin[1]) / res
        for j in range(n_col):
            alpha = theta[n] + phi[j]
            dx = np.cos(alpha)
            dy = np.sin(alpha)
            col = int(np.floor(gx))
            row = int(np.floor(gy))
            if dx > 0:
                step_x = 1
                tdx = res / dx
                tmx = (col + 1 - gx) * tdx
            elif dx < 0:
                step_x = -1
                tdx = -res / dx
                tmx = (gx - col) * tdx
            else:
                step_x = 0
                tdx = np.inf
                tmx = np.inf
            if dy > 0:
                step_y = 1
                tdy = res / dy
                tmy = (row + 1 - gy) * tdy
            elif dy < 0:
                step_y = -1
                tdy = -res / dy
                tmy = (gy - row) * tdy
            else:
                step_y = 0
                tdy = np.inf
                tmy = np.inf
            lo = n_row  # rows lo.. are settled
            g = row_g[j]
            reach = r_lim[j]
            while lo > 0:
                if tmx < tmy:
                    t = tmx
                    col += step_x
                    tmx += tdx
                else:
                    t = tmy
                    row += step_y
                    tmy += tdy
                if t > reach or row < 0 or col < 0 or row >= rows or col >= cols:
                    break
                if t < 1e-9:  # the camera sits on a grid line
                    t = 1e-9
                h = heights[row, col]
                if h > 0.0:
                    if h >= cam_h:
                        a = (h - cam_h) / t
                    else:
                        a = (h - cam_h) / min(tmx, tmy)
                    new_lo = int(np.ceil(row_c - a * g))
                    if new_lo < 0:
                        new_lo = 0
                    if new_lo < lo:
                        for i in range(new_lo, lo):
                            s = slope[i, j]
                            r = t
                            if h < cam_h and s < 0.0:
                                r_top = (cam_h - h) / -s
                                if r_top > r:
                                    r = r_top
                            if r < out[n, j, i]:
                                out[n, j, i] = r
                        lo = new_lo
                # The floor settles every row whose floor point is nearer than t.
                floor_lo = int(np.ceil(row_c + cam_h * g / t))
                if floor_lo < lo:
                    lo = max(floor_lo, 0)
                if lo > 0 and h_max >= cam_h and slope[lo - 1, j] > (h_max - cam_h) / t:
                    break


def _cylinders_loop(r, xy, dx, dy, centres, slope, cam_h, radius2, robot_height):
    """``RayCaster._cylinders`` as a loop (compiled with numba), term for term the same
    expressions, so the depth images are bit-for-bit those of the array version."""
    n_cam = xy.shape[0]
    n_c = centres.shape[0]
    n_row, n_col = slope.shape
    for i in range(n_cam):
        for m in range(n_c):
            rx = xy[i, 0] - centres[m, 0]
            ry = xy[i, 1] - centres[m, 1]
            dist2 = rx**2 + ry**2
            if dist2 < 1e-12:
                continue  # the camera's own robot
            c_term = dist2 - radius2
            for j in range(n_col):
                b = rx * dx[i, j] + ry * dy[i, j]
                disc = b * b - c_term
                if not disc > 0:
                    continue
                root = np.sqrt(disc)
                t_out = -b + root
                if not t_out > 0:
                    continue
                tin = -b - root
                if tin < 0.0:
                    tin = 0.0
                for h in range(n_row):
                    ss = slope[h, j]
                    z_in = cam_h + ss * tin
                    if z_in >= 0.0 and z_in <= robot_height:
                        hit = tin
                    elif z_in > robot_height and ss < 0:
                        r_top = (robot_height - cam_h) / ss
                        if r_top >= tin and r_top <= t_out:
                            hit = r_top
                        else:
                            continue
                    else:
                        continue
                    if hit < r[i, h, j]:
                        r[i, h, j] = hit


if numba is not None:
    _march_columns_jit = numba.njit(cache=True, nogil=True, error_model="numpy")(_march_columns)
    _cylinders_jit = numba.njit(cache=True, nogil=True, error_model="numpy")(_cylinders_loop)
else:  # pragma: no cover
    _march_columns_jit = None
    _cylinders_jit = None
