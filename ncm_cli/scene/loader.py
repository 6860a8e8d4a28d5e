"""``load_scene(spec, cfg)``: one spec string -> a ground-truth Scene."""

from __future__ import annotations

from pathlib import Path

from ncm_cli.errors import NcmError
from ncm_cli.scene._common import section
from ncm_cli.scene.mesh import MESH_SUFFIXES, load_mesh_scene
from ncm_cli.scene.procedural import bin_table, generate
from ncm_cli.scene.rosmap import load_ros_map
from ncm_cli.scene.sets import MAP_SUFFIXES
from ncm_cli.types import Scene


def load_scene(spec: str, cfg) -> Scene:
    """``procedural:<bin>:<seed>``, a ROS map_server ``.yaml``, or a mesh file.

    ``cfg`` is the full composed config (``ncm_cli.config.compose``); ``cfg.scene_loading`` and
    ``cfg.procedural`` are read.
    """
    spec = str(spec).strip()
    slcfg = section(cfg, "scene_loading")
    if spec.startswith("procedural:") or spec == "procedural":
        return generate(spec, section(cfg, "procedural"), float(slcfg.wall_height))
    path = Path(spec).expanduser()
    suffix = path.suffix.lower()
    if suffix in MAP_SUFFIXES:
        return load_ros_map(path, slcfg)
    if suffix in MESH_SUFFIXES:
        return load_mesh_scene(path, slcfg)
    if path.is_dir():
        raise NcmError(f"scene '{spec}' is a directory: pass it as a scene set (scenes={spec}) or name one file in it")
    bins = ", ".join(bin_table(section(cfg, "procedural")))
    raise NcmError(
        f"unknown scene '{spec}': use procedural:<bin>:<seed> (bins: {bins}), a ROS map .yaml, "
        f"or a mesh ({', '.join(MESH_SUFFIXES)})"
    )
