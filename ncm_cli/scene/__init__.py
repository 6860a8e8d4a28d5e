"""Scenes: the ground truth a team of robots explores.

One spec string selects a scene (:func:`load_scene`): ``procedural:<bin>:<seed>`` (the built-in
floor-plan generator), a ROS map_server ``.yaml``, or a 3D mesh (``.obj``, ``.ply``, ``.glb`` ...).
:func:`resolve_scene_set` expands directories, globs, comma lists and
``procedural:<bins>:<seeds>`` for sweeps. :func:`sample_start_poses` gives the paper's
spatially-close start poses and :func:`ground_truth_open` the area coverage is measured against.
"""

from ncm_cli.scene.bins import PAPER_BINS, explorable_area_m2, scene_bin, size_bin
from ncm_cli.scene.loader import load_scene
from ncm_cli.scene.mesh import MESH_SUFFIXES, extrude_to_mesh
from ncm_cli.scene.sets import resolve_scene_set
from ncm_cli.scene.starts import ground_truth_open, sample_start_poses
from ncm_cli.scene.stats import render_preview, scene_stats

__all__ = [
    "MESH_SUFFIXES",
    "PAPER_BINS",
    "explorable_area_m2",
    "extrude_to_mesh",
    "ground_truth_open",
    "load_scene",
    "render_preview",
    "resolve_scene_set",
    "sample_start_poses",
    "scene_bin",
    "scene_stats",
    "size_bin",
]
