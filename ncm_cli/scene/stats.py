"""Scene summaries and preview images (`ncm scenes stats` / `ncm scenes show`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ncm_cli.errors import NcmError
from ncm_cli.scene.bins import explorable_area_m2, scene_bin
from ncm_cli.types import FREE, OUTSIDE, WALL, RobotSpec, Scene

# Preview colours (RGB 0-1).
_WALL_RGB = (0.13, 0.13, 0.15)
_FURNITURE_RGB = (0.55, 0.42, 0.30)  # obstacles lower than the walls
_FREE_RGB = (0.96, 0.96, 0.94)
_OUTSIDE_RGB = (0.62, 0.62, 0.64)
_ROBOT_RGB = ("#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22")
_PREVIEW_MAX_PX = 1600  # longest image side of a preview
_LOW_OBSTACLE = 0.6  # obstacles below this fraction of the wall height are drawn as furniture


def scene_stats(scene: Scene) -> dict:
    res = scene.geometry.resolution
    width, height = scene.geometry.extent
    return {
        "name": scene.name,
        "source": scene.source,
        "free_area_m2": round(explorable_area_m2(scene), 2),
        "free_area_total_m2": round(scene.free_area_m2, 2),
        "size_bin": scene_bin(scene),
        "width_m": round(width, 3),
        "height_m": round(height, 3),
        "grid_shape": [int(scene.occupancy.shape[0]), int(scene.occupancy.shape[1])],
        "resolution": res,
        "wall_height": scene.wall_height,
        "mesh_path": str(scene.mesh_path) if scene.mesh_path is not None else None,
    }


def scene_rgb(scene: Scene) -> np.ndarray:
    occ = scene.occupancy
    rgb = np.empty(occ.shape + (3,), dtype=np.float32)
    rgb[occ == FREE] = _FREE_RGB
    rgb[occ == OUTSIDE] = _OUTSIDE_RGB
    wall = occ == WALL
    rgb[wall] = _WALL_RGB
    rgb[wall & (scene.heights < _LOW_OBSTACLE * scene.wall_height)] = _FURNITURE_RGB
    return rgb


def render_preview(
    scene: Scene,
    start_poses: np.ndarray | None,
    out_path: str | Path,
    robot_radius: float = RobotSpec().radius,
) -> Path:
    """PNG of the scene in world metres: walls dark, furniture brown, free light, outside grey,
    start poses as numbered discs with heading arrows, and a scale bar."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, FancyArrow
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    out_path = Path(out_path)
    g = scene.geometry
    width, height = g.extent
    ox, oy = g.origin
    aspect = height / max(width, 1e-9)
    fig_w = 10.0
    fig = Figure(figsize=(fig_w, max(3.0, min(fig_w * aspect, 14.0)) + 0.8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.imshow(
        scene_rgb(scene),
        origin="lower",
        extent=(ox, ox + width, oy, oy + height),
        interpolation="nearest",
    )
    if start_poses is not None and len(start_poses):
        poses = np.asarray(start_poses, dtype=np.float64)
        arrow = max(2.5 * robot_radius, 0.3)
        for i, (x, y, th) in enumerate(poses):
            colour = _ROBOT_RGB[i % len(_ROBOT_RGB)]
            ax.add_patch(Circle((x, y), robot_radius, facecolor=colour, edgecolor="black", lw=0.6))
            ax.add_patch(
                FancyArrow(
                    x, y, arrow * np.cos(th), arrow * np.sin(th),
                    width=robot_radius * 0.25, head_width=robot_radius * 0.8,
                    head_length=robot_radius * 0.7, length_includes_head=True, color="black",
                )
            )
        if len(poses) <= 20:
            for i, (x, y, _) in enumerate(poses):
                ax.annotate(str(i), (x, y), xytext=(4, 4), textcoords="offset points", fontsize=8)
    bar = _nice_length(width / 5.0)
    ax.add_artist(
        AnchoredSizeBar(ax.transData, bar, f"{bar:g} m", "lower right", pad=0.4, color="black",
                        frameon=True, size_vertical=max(height, width) / 300.0)
    )
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{scene.name}: {explorable_area_m2(scene):.1f} m² free ({scene_bin(scene)}), "
                 f"{width:.1f} x {height:.1f} m", fontsize=10)
    longest = max(scene.occupancy.shape)
    dpi = int(np.clip(_PREVIEW_MAX_PX / fig_w, 60, 200)) if longest > 400 else 100
    try:
        out_path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out_path, dpi=dpi, bbox_inches="tight")
    except OSError as exc:
        raise NcmError(f"cannot write preview {out_path}: {exc.strerror or exc}") from None
    return out_path


def _nice_length(x: float) -> float:
    """1, 2 or 5 times a power of ten, at most ``x`` (scale-bar lengths)."""
    if x <= 0:
        return 1.0
    e = 10.0 ** np.floor(np.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * e <= x:
            return float(m * e)
    return float(e)
