"""Pictures of a logged episode: one frame as a PNG, or the whole exploration as a video.

A frame shows the latest logged map (free, occupied, frontier cells; the scene's walls faint
where still unknown), every robot's trajectory so far in its own colour with its start marker,
the robots' current poses, the frontier nodes and each robot's goal. The last step is drawn as
the trajectory figure of the paper (its Figure 3): the explored map and the full trajectories.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from ncm_cli.errors import NcmError
from ncm_cli.logs import schema as S
from ncm_cli.logs.reader import EpisodeLog

VIDEO_SUFFIXES = (".mp4", ".gif")
_VIEW_MARGIN_M = 0.5
_MACRO_BLOCK = 16  # libx264 frame sizes are padded to a multiple of this


class FrameRenderer:
    """Draws frames of one log on a single matplotlib figure, updating artists in place."""

    def __init__(self, log: EpisodeLog, render_cfg: DictConfig):
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        geometry = log.geometry
        if geometry is None or not log.maps or len(log.pose_steps) == 0:
            raise NcmError(f"{log.path}: nothing to render (no map or poses were logged before it ends)")
        self.log = log
        self.geometry = geometry
        self.shape = geometry.shape
        episode = log.episode or {}
        colors = episode.get("colors", {})
        self.robot_colors = list(colors.get("robots") or ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728"])
        cells = colors.get("cells", {})
        self.lut = np.zeros((len(S.STATE_NAMES), 4), dtype=np.float32)
        for code, name in enumerate(S.STATE_NAMES):
            self.lut[code] = np.asarray(cells.get(name, [0, 0, 0, 0]), dtype=np.float32) / 255.0
        self.lut[S.UNKNOWN] = (1.0, 1.0, 1.0, 0.0)
        self.map_steps = np.asarray([m.step for m in log.maps], dtype=np.int64)
        self.plan_steps = np.asarray([int(p["step"]) for p in log.plans], dtype=np.int64)
        self.n = log.poses.shape[1]

        res = geometry.resolution
        ox, oy = geometry.origin
        h, w = self.shape
        self.extent = (ox, ox + w * res, oy, oy + h * res)
        x0, x1, y0, y1 = self._view()
        aspect = (x1 - x0) / max(y1 - y0, 1e-6)
        longest = float(render_cfg.figure_inches)
        size = (longest, longest / aspect) if aspect >= 1 else (longest * aspect, longest)
        size = (max(size[0], 3.0), max(size[1] + 0.5, 3.0))
        self.fig, self.ax = plt.subplots(figsize=size, dpi=int(render_cfg.dpi))
        self.fig.subplots_adjust(left=0.02, right=0.98, bottom=0.02, top=0.93)
        ax = self.ax
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_facecolor("white")
        if log.ground_truth is not None and log.ground_truth_geometry is not None:
            gt = log.ground_truth_geometry
            walls = np.zeros(log.ground_truth.state.shape + (4,), dtype=np.float32)
            walls[log.ground_truth.state == S.OCCUPIED] = (0.75, 0.75, 0.75, 0.6)
            gx, gy = gt.origin
            ax.imshow(walls, origin="lower", interpolation="nearest", zorder=0,
                      extent=(gx, gx + gt.shape[1] * gt.resolution, gy, gy + gt.shape[0] * gt.resolution))
        self.map_image = ax.imshow(np.zeros(self.shape + (4,), np.float32), origin="lower",
                                   interpolation="nearest", extent=self.extent, zorder=1)
        self._map_index = -1
        colours = [self.robot_colors[i % len(self.robot_colors)] for i in range(self.n)]
        self.trails = [ax.plot([], [], "-", lw=1.6, color=c, zorder=3, label=f"robot {i}")[0]
                       for i, c in enumerate(colours)]
        first = log.poses[0]
        self.starts = ax.scatter(first[:, 0], first[:, 1], s=70, c=colours, marker="o", edgecolors="black",
                                 linewidths=0.8, zorder=5)
        self.heads = ax.scatter(first[:, 0], first[:, 1], s=90, c=colours, marker=(3, 0, 0), edgecolors="black",
                                linewidths=0.8, zorder=6)
        self.frontier_nodes = ax.scatter([], [], s=28, c=[self.lut[S.FRONTIER][:3]], marker="D",
                                         edgecolors="black", linewidths=0.4, zorder=4)
        self.goal_lines = [ax.plot([], [], ":", lw=1.2, color=c, zorder=4)[0] for c in colours]
        self.goal_marks = ax.scatter([], [], s=150, marker="*", edgecolors="black", linewidths=0.6, zorder=7)
        self.title = ax.set_title("", fontsize=10)
        if self.n <= 12:
            ax.legend(loc="upper right", fontsize=7, framealpha=0.8)

    def _view(self) -> tuple[float, float, float, float]:
        """The explored area of the final map and every pose, plus a margin: a stable framing."""
        geometry = self.geometry
        final = self.log.maps[-1]
        mask = final.state != S.UNKNOWN
        rows, cols = np.nonzero(mask)
        xs, ys = [], []
        if rows.size:
            res = geometry.resolution
            xs += [geometry.origin[0] + (final.c0 + cols.min()) * res, geometry.origin[0] + (final.c0 + cols.max() + 1) * res]
            ys += [geometry.origin[1] + (final.r0 + rows.min()) * res, geometry.origin[1] + (final.r0 + rows.max() + 1) * res]
        finite = self.log.poses[np.isfinite(self.log.poses[..., 0])]
        if len(finite):
            xs += [finite[:, 0].min(), finite[:, 0].max()]
            ys += [finite[:, 1].min(), finite[:, 1].max()]
        if not xs:
            return self.extent
        return (min(xs) - _VIEW_MARGIN_M, max(xs) + _VIEW_MARGIN_M, min(ys) - _VIEW_MARGIN_M, max(ys) + _VIEW_MARGIN_M)

    def draw(self, step: int, final: bool = False) -> None:
        log = self.log
        k = int(np.searchsorted(self.map_steps, step, side="right")) - 1
        k = max(k, 0)
        if k != self._map_index:
            state = log.maps[k].full(self.shape)
            self.map_image.set_data(self.lut[state])
            self._map_index = k
        upto = int(np.searchsorted(log.pose_steps, step, side="right"))
        upto = max(upto, 1)
        poses = log.poses[:upto]
        now = poses[-1]
        for i, trail in enumerate(self.trails):
            trail.set_data(poses[:, i, 0], poses[:, i, 1])
        self.heads.set_offsets(now[:, :2])
        markers = [_heading_marker(theta) for theta in now[:, 2]]
        self.heads.set_paths(markers)

        frontier_xy = np.zeros((0, 2))
        goals_xy: list = [None] * self.n
        if final and log.end is not None:
            frontier_xy = np.asarray(log.end["frontiers_left"].get("nodes_xy") or np.zeros((0, 2))).reshape(-1, 2)
        else:
            p = int(np.searchsorted(self.plan_steps, step, side="right")) - 1
            if p >= 0:
                plan = log.plans[p]
                nodes = np.asarray(plan["frontier_nodes"], dtype=np.int64).reshape(-1, 2)
                if len(nodes):
                    frontier_xy = self.geometry.cell_to_world(nodes)
                goals_xy = list(plan.get("goals_xy") or goals_xy)
        self.frontier_nodes.set_offsets(frontier_xy if len(frontier_xy) else np.zeros((0, 2)))
        goal_points, goal_colours = [], []
        for i in range(self.n):
            goal = goals_xy[i] if i < len(goals_xy) else None
            if final or goal is None:
                self.goal_lines[i].set_data([], [])
                continue
            self.goal_lines[i].set_data([now[i, 0], goal[0]], [now[i, 1], goal[1]])
            goal_points.append(goal)
            goal_colours.append(self.robot_colors[i % len(self.robot_colors)])
        self.goal_marks.set_offsets(np.asarray(goal_points).reshape(-1, 2))
        if goal_colours:
            self.goal_marks.set_facecolors(goal_colours)

        coverage = _coverage_at(log, step)
        head = f"{log.scene_name} · {log.info('planner', '?')} · {self.n} robots · step {step}"
        if coverage is not None:
            head += f" · coverage {coverage:.1%}"
        if final and log.end is not None:
            head += f" · {log.end['done_reason']}"
        self.title.set_text(head)

    def rgb(self) -> np.ndarray:
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def save_png(self, out: Path) -> None:
        self.fig.savefig(out, dpi=self.fig.dpi)

    def close(self) -> None:
        import matplotlib.pyplot as plt

        plt.close(self.fig)


def _heading_marker(theta: float):
    """A triangle pointing along ``theta`` (matplotlib marker angles are degrees from +y)."""
    from matplotlib.markers import MarkerStyle

    marker = MarkerStyle((3, 0, float(np.degrees(theta)) - 90.0))
    return marker.get_path().transformed(marker.get_transform())


def _coverage_at(log: EpisodeLog, step: int) -> float | None:
    if log.end is not None and step >= int(log.end["steps"]):
        return float(log.end["coverage"])
    best = None
    for m in log.metrics:
        if int(m["step"]) <= step:
            best = float(m["coverage"])
        else:
            break
    return best


def render_png(log: EpisodeLog, out: Path, step: int | None, render_cfg: DictConfig) -> int:
    """One frame at ``step`` (default: the last step, drawn as the trajectory figure); returns the step."""
    last = log.last_step
    step = last if step is None else int(step)
    renderer = FrameRenderer(log, render_cfg)
    try:
        renderer.draw(step, final=step >= last)
        out.parent.mkdir(parents=True, exist_ok=True)
        renderer.save_png(out)
    finally:
        renderer.close()
    return step


def video_steps(last: int, every: int, max_frames: int) -> list[int]:
    every = max(1, int(every))
    if max_frames > 1 and last // every + 1 > max_frames:
        every = int(np.ceil(last / (max_frames - 1)))
    steps = list(range(0, last + 1, every))
    if steps[-1] != last:
        steps.append(last)
    return steps


def render_video(log: EpisodeLog, out: Path, render_cfg: DictConfig, progress=None) -> int:
    """The exploration as an mp4 or gif; ``progress(done, total)`` is called after each frame."""
    import imageio.v2 as imageio

    suffix = out.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise NcmError(f"--video must end in {' or '.join(VIDEO_SUFFIXES)}, got {out.name!r}")
    steps = video_steps(log.last_step, int(render_cfg.frame_every_steps), int(render_cfg.max_frames))
    fps = float(render_cfg.fps)
    renderer = FrameRenderer(log, render_cfg)
    out.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".mp4":
        writer = imageio.get_writer(out, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                    pixelformat="yuv420p", macro_block_size=_MACRO_BLOCK)
    else:
        writer = imageio.get_writer(out, format="GIF", mode="I", duration=1000.0 / fps, loop=0)
    try:
        for k, step in enumerate(steps):
            renderer.draw(step, final=step == steps[-1])
            frame = renderer.rgb()
            if suffix == ".mp4":
                frame = _pad(frame, _MACRO_BLOCK)
            writer.append_data(frame)
            if progress is not None:
                progress(k + 1, len(steps))
    finally:
        writer.close()
        renderer.close()
    return len(steps)


def _pad(frame: np.ndarray, block: int) -> np.ndarray:
    h, w = frame.shape[:2]
    ph, pw = (-h) % block, (-w) % block
    if ph == 0 and pw == 0:
        return frame
    return np.pad(frame, ((0, ph), (0, pw), (0, 0)), constant_values=255)
