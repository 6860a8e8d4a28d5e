"""ROS ``map_server`` maps: a YAML file naming an image (PGM/PNG) plus its geometry.

Pixel value v gives occupancy p = (255 - v) / 255 (negate: 0) or v / 255 (negate: 1), averaged
over colour channels and ignoring alpha, as map_server's trinary mode does; p > occupied_thresh
is WALL, p < free_thresh FREE, anything between unknown (OUTSIDE, i.e. solid, unless
``scene_loading.unknown_is_solid`` is false, then FREE). ``mode: raw`` maps store p * 100.

Image rows are flipped so that row 0 is the lowest y; ``origin`` [x, y, yaw] places the lower-left
pixel (map_server's convention). A rotated origin (yaw != 0) cannot be represented by an
axis-aligned grid; like most ROS consumers, ncm ignores it (with a warning). Free pixels on the image border become OUTSIDE so that free
space never touches the grid edge (SLAM maps leak free streaks out to the border).

Free space that does not connect to the rest (specks behind windows, the far ends of laser
streaks) stays FREE here; the explorable region of a map is the free space connected to where
the robots start (see :func:`ncm_cli.scene.starts.ground_truth_open`).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from ncm_cli.errors import NcmError, first_line
from ncm_cli.scene._common import clear_border, heights_from_occupancy, seal_diagonal_gaps
from ncm_cli.types import FREE, OUTSIDE, WALL, GridGeometry, Scene

# Pillow refuses images beyond ~179 Mpx by default as a decompression-bomb guard; a floor plan at
# 5 cm of 1 km x 1 km is 400 Mpx, so the guard is raised to that.
_MAX_PIXELS = 400_000_000


def read_map_yaml(path: Path) -> dict:
    if not path.is_file():
        raise NcmError(f"map file not found: {path}")
    try:
        meta = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise NcmError(f"cannot parse map YAML {path}: {first_line(exc)}") from None
    if not isinstance(meta, dict):
        raise NcmError(f"map YAML {path} is not a mapping of keys (image, resolution, origin, ...)")
    return meta


def load_ros_map(path: Path, slcfg) -> Scene:
    path = Path(path)
    meta = read_map_yaml(path)
    if "image" not in meta or not meta["image"]:
        raise NcmError(f"map YAML {path} has no 'image' key")
    if "resolution" not in meta or meta["resolution"] is None:
        raise NcmError(f"map YAML {path} has no 'resolution' key (metres per pixel)")
    try:
        res = float(meta["resolution"])
        origin = [float(v) for v in (meta.get("origin") or [0.0, 0.0, 0.0])]
        negate = int(meta.get("negate", 0))
        occ_t = float(meta.get("occupied_thresh", slcfg.ros_occupied_thresh))
        free_t = float(meta.get("free_thresh", slcfg.ros_free_thresh))
    except (TypeError, ValueError):
        raise NcmError(f"map YAML {path}: resolution, origin, negate and thresholds must be numbers") from None
    if not res > 0:
        raise NcmError(f"map YAML {path}: resolution must be positive, got {meta['resolution']}")
    if len(origin) < 2:
        raise NcmError(f"map YAML {path}: origin must be [x, y, yaw], got {meta.get('origin')}")
    if len(origin) > 2 and abs(origin[2]) > 1e-9:
        warnings.warn(f"map {path}: origin yaw {origin[2]} ignored (as most ROS consumers do)", stacklevel=2)
    mode = str(meta.get("mode", "trinary")).lower()
    if mode not in ("trinary", "scale", "raw"):
        raise NcmError(f"map YAML {path}: unknown mode '{mode}' (trinary, scale or raw)")

    image_path = Path(str(meta["image"]))
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    values = _read_grey(image_path)

    if mode == "raw":
        p = values / 100.0
        unknown_raw = values > 100
    else:
        p = values / 255.0 if negate else (255.0 - values) / 255.0
        unknown_raw = None
    occupancy = np.full(p.shape, OUTSIDE, dtype=np.uint8)
    occupancy[p > occ_t] = WALL
    occupancy[p < free_t] = FREE
    if unknown_raw is not None:
        occupancy[unknown_raw] = OUTSIDE
    if not bool(slcfg.unknown_is_solid):
        occupancy[occupancy == OUTSIDE] = FREE
    occupancy = np.ascontiguousarray(occupancy[::-1])
    clear_border(occupancy)
    seal_diagonal_gaps(occupancy, WALL)
    if not (occupancy == FREE).any():
        raise NcmError(f"map {path} has no free space (free_thresh {free_t}, negate {negate})")
    wall_height = float(slcfg.wall_height)
    return Scene(
        name=path.stem,
        occupancy=occupancy,
        heights=heights_from_occupancy(occupancy, wall_height),
        geometry=GridGeometry(occupancy.shape, res, (origin[0], origin[1])),
        wall_height=wall_height,
        source=str(path),
    )


def _read_grey(image_path: Path) -> np.ndarray:
    """Pixel values 0-255 as float32, colour channels averaged, alpha dropped."""
    if not image_path.is_file():
        raise NcmError(f"map image not found: {image_path}")
    Image.MAX_IMAGE_PIXELS = max(Image.MAX_IMAGE_PIXELS or 0, _MAX_PIXELS)
    try:
        with Image.open(image_path) as im:
            im.load()
            if im.mode in ("L", "P", "1"):
                arr = np.asarray(im.convert("L"))
            elif im.mode in ("LA", "La"):
                arr = np.asarray(im)[..., 0]
            elif im.mode in ("I", "I;16", "I;16B", "F"):
                raise NcmError(f"map image {image_path} is {im.mode} (16/32-bit); save it as 8-bit greyscale")
            else:
                rgb = np.asarray(im.convert("RGB"), dtype=np.float32)
                return rgb.mean(axis=2)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise NcmError(f"cannot read map image {image_path}: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}".rstrip(": ")) from None
    return arr.astype(np.float32)
