"""``McapEpisodeLogger``: an episode observer that writes one MCAP file per episode.

The file opens in Foxglove with no plugin (Foxglove's protobuf schemas for the map, poses,
markers and paths; JSON channels with JSON schemas for metrics and metadata) and is what
``ncm replay`` reads. Timestamps are simulation time: step k is at ``k * sim.time_step_s``.

It is written incrementally in compressed chunks, and every finished chunk goes straight to
the operating system (no Python-side buffer), so a run killed mid-episode leaves a file that
is readable up to its last complete chunk.
"""

from __future__ import annotations

import functools
import json
import os
import platform
import re
from datetime import datetime, timezone
from importlib import metadata as importlib_metadata
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.ArrowPrimitive_pb2 import ArrowPrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Grid_pb2 import Grid
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
from foxglove_schemas_protobuf.Vector2_pb2 import Vector2
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.duration_pb2 import Duration
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_protobuf.schema import register_schema
from omegaconf import DictConfig, OmegaConf

from ncm_cli.logs import schema as S
from ncm_cli.planners.registry import planner_label
from ncm_cli.types import FREE as SCENE_FREE
from ncm_cli.types import WALL as SCENE_WALL
from ncm_cli.types import Assignment, FrontierSet, GridGeometry, Observation, OccupancyMap, Scene

VERSION_PACKAGES = (
    "ncm", "numpy", "scipy", "torch", "pybullet", "scikit-fmm", "hydra-core", "omegaconf",
    "mcap", "mcap-protobuf-support", "foxglove-schemas-protobuf", "protobuf",
)
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
# Display-only sizes of markers in Foxglove (metres).
_NODE_MIN_M, _NODE_MAX_M = 0.15, 0.6
_GOAL_M = 0.35
_ARROW_M = 0.35
_TRAJ_LATTICE = 64.0  # trajectory line points per metre


class _DirectFile:
    """A write-only file whose every write reaches the OS at once.

    The mcap writer writes one whole record (a finished chunk) per call; without Python-side
    buffering a SIGKILL cannot lose a chunk that the writer already emitted.
    """

    def __init__(self, path: Path):
        self._raw = open(path, "wb", buffering=0)
        self._pos = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            written = self._raw.write(view)
            view = view[written:]
            self._pos += written
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self._raw.close()


@functools.lru_cache(maxsize=1)
def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in VERSION_PACKAGES:
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            continue
    return out


def time_ns(step: int, time_step_s: float) -> int:
    return int(round(step * time_step_s * 1e9))


def _stamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _quat_yaw(theta: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=float(np.sin(theta / 2.0)), w=float(np.cos(theta / 2.0)))


def _pose(x: float, y: float, z: float = 0.0, theta: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=float(x), y=float(y), z=float(z)), orientation=_quat_yaw(theta))


def _hex_rgba(value: str, alpha: float = 1.0) -> tuple[float, float, float, float]:
    value = value.lstrip("#")
    return int(value[0:2], 16) / 255.0, int(value[2:4], 16) / 255.0, int(value[4:6], 16) / 255.0, alpha


def _color(rgba) -> Color:
    r, g, b, a = (float(v) for v in rgba)
    return Color(r=r, g=g, b=b, a=a)


def grid_state(occ: OccupancyMap, frontier_cells: np.ndarray | None = None) -> np.ndarray:
    """(H, W) uint8 map cell codes: unknown / free / occupied / frontier."""
    state = np.full(occ.geometry.shape, S.UNKNOWN, dtype=np.uint8)
    state[occ.explored] = S.FREE
    state[occ.occupied] = S.OCCUPIED
    if frontier_cells is not None and len(frontier_cells):
        cells = np.asarray(frontier_cells, dtype=np.int64)
        cells = cells[occ.geometry.inside(cells)]
        keep = state[cells[:, 0], cells[:, 1]] == S.FREE  # a cell the robots since found occupied stays so
        state[cells[keep, 0], cells[keep, 1]] = S.FRONTIER
    return state


def crop_box(mask: np.ndarray, margin: int) -> tuple[int, int, int, int]:
    """(r0, r1, c0, c1) of the set cells plus ``margin``; one cell when none is set."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return 0, 1, 0, 1
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    return (
        max(0, int(rows[0]) - margin), min(h, int(rows[-1]) + 1 + margin),
        max(0, int(cols[0]) - margin), min(w, int(cols[-1]) + 1 + margin),
    )


def make_grid(
    state: np.ndarray, geometry: GridGeometry, lut: np.ndarray, ns: int, box: tuple[int, int, int, int] | None = None
) -> Grid:
    """A foxglove.Grid with red/green/blue/alpha (what Foxglove draws) and the cell code."""
    r0, r1, c0, c1 = box if box is not None else (0, state.shape[0], 0, state.shape[1])
    sub = state[r0:r1, c0:c1]
    cells = np.empty(sub.shape + (len(S.GRID_FIELDS),), dtype=np.uint8)
    cells[..., :4] = lut[sub]
    cells[..., 4] = sub
    res = float(geometry.resolution)
    ox, oy = geometry.origin
    fields = [
        PackedElementField(name=name, offset=k, type=PackedElementField.UINT8) for k, name in enumerate(S.GRID_FIELDS)
    ]
    return Grid(
        timestamp=_stamp(ns),
        frame_id=S.MAP_FRAME,
        pose=_pose(ox + c0 * res, oy + r0 * res),
        column_count=int(sub.shape[1]),
        cell_size=Vector2(x=res, y=res),
        row_stride=int(sub.shape[1] * len(S.GRID_FIELDS)),
        cell_stride=len(S.GRID_FIELDS),
        fields=fields,
        data=cells.tobytes(),
    )


class McapEpisodeLogger:
    """Episode observer writing ``path`` (an .mcap). ``seed`` and ``scene_spec`` are recorded in
    the metadata (the observer protocol does not pass them); the end message has the seed too.

    Use it as a context manager, or call ``close()`` in a ``finally``: an episode that raised
    still leaves a complete, readable file (replay then reports that the episode did not end).
    """

    def __init__(self, path: str | Path, cfg: DictConfig, *, seed: int | None = None, scene_spec: str | None = None):
        self.path = Path(path)
        self.cfg = cfg
        self.lc = cfg.log
        self.seed = seed
        self.scene_spec = scene_spec
        self.dt = float(cfg.sim.time_step_s)
        compression = str(self.lc.compression).lower()
        if compression not in _COMPRESSION:
            raise ValueError(f"log.compression must be one of {', '.join(_COMPRESSION)}, got {compression!r}")
        self._compression = _COMPRESSION[compression]
        self._chunk_bytes = int(float(self.lc.chunk_size_kb) * 1024)
        every = self.lc.map_every_steps
        self._map_every = int(every) if every is not None else 0
        self._margin = int(self.lc.crop_margin_cells)
        self._map_min_interval = int(self.lc.map_min_interval_steps)
        self._crop = bool(self.lc.crop_to_explored)
        self._traj_min = float(self.lc.trajectory_min_step_m)
        colors = self.lc.colors
        self._lut = np.zeros((len(S.STATE_NAMES), 4), dtype=np.uint8)
        for code, name in enumerate(S.STATE_NAMES):
            self._lut[code] = np.asarray(list(colors[name]), dtype=np.uint8)
        self._robot_colors = [str(c) for c in self.lc.robot_colors]
        self.radius = float(cfg.robot.radius)
        self.height = float(cfg.robot.height)

        self._file: _DirectFile | None = None
        self._writer: McapWriter | None = None
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._finished = False
        self._geometry: GridGeometry | None = None
        self._occ: OccupancyMap | None = None
        self._n = 0
        self._goals: np.ndarray | None = None
        self._trajectories: list[list[tuple[float, float]]] = []
        self._map_sent_step: int | None = None
        self._full_paths: tuple[int, list[np.ndarray]] | None = None
        self._path_stride = max(1, int(self.lc.path_stride_cells))
        self.wants_paths = bool(self.lc.full_paths)  # the loop calls on_paths only when this is set
        self.message_counts: dict[str, int] = {}

    # -- observer protocol ------------------------------------------------------------------

    def on_reset(self, scene: Scene, cfg: DictConfig, obs: Observation, occ: OccupancyMap) -> None:
        self._open()
        self._geometry = occ.geometry
        self._occ = occ
        self._n = int(obs.poses.shape[0])
        self._goals = np.full((self._n, 2), -1, dtype=np.int64)
        self._trajectories = [[(float(p[0]), float(p[1]))] for p in obs.poses]
        step = int(obs.step)
        ns = time_ns(step, self.dt)
        info = self._episode_info(scene, cfg, occ)
        assert self._writer is not None
        self._writer.add_metadata(S.METADATA_NAME, {
            "format": S.FORMAT, "format_version": str(S.FORMAT_VERSION), "scene": scene.name,
            "scene_spec": str(self.scene_spec or ""), "seed": "" if self.seed is None else str(self.seed),
            "planner": info["planner"], "robots": str(self._n), "sim": info["sim"], "time_step_s": repr(self.dt),
        })
        self._json(S.TOPIC_EPISODE, info, ns)
        if bool(self.lc.ground_truth):
            self._proto(S.TOPIC_GROUND_TRUTH, self._ground_truth_grid(scene, ns), ns)
        self._proto(S.TOPIC_ROBOTS, self._robot_bodies(ns), ns)
        self._poses(step, obs)  # the map follows with the first planning cycle, at this same step
        if bool(self.lc.depth):
            self._depth(step, obs)

    def on_plan(self, step: int, frontiers: FrontierSet, assignment: Assignment) -> None:
        if self._writer is None:
            return
        ns = time_ns(step, self.dt)
        geometry = self._geometry
        assert geometry is not None
        self._goals = np.asarray(assignment.goals, dtype=np.int64).copy()
        nodes = np.asarray(frontiers.nodes, dtype=np.int64).reshape(-1, 2)
        has_goal = self._goals[:, 0] >= 0
        goals_xy = geometry.cell_to_world(self._goals)
        self._json(S.TOPIC_PLAN, {
            "step": int(step),
            "frontier_cells": int(len(frontiers.cells)),
            "frontier_nodes": nodes.tolist(),
            "node_sizes": np.asarray(frontiers.node_sizes, dtype=np.int64).tolist(),
            "goals": self._goals.tolist(),
            "goals_xy": [[round(float(x), 4), round(float(y), 4)] if ok else None
                         for (x, y), ok in zip(goals_xy, has_goal)],
        }, ns)
        self._proto(S.TOPIC_FRONTIERS, self._frontier_update(frontiers, ns), ns)
        self._proto(S.TOPIC_GOALS, self._goal_update(ns), ns)
        self._map(step, frontier_cells=frontiers.cells, planning=True)

    def on_step(self, step: int, obs: Observation, occ: OccupancyMap, waypoints: np.ndarray, metrics: dict) -> None:
        if self._writer is None:
            return
        self._occ = occ
        ns = time_ns(step, self.dt)
        self._poses(step, obs)
        for i, pose in enumerate(obs.poses):
            traj = self._trajectories[i]
            if np.hypot(pose[0] - traj[-1][0], pose[1] - traj[-1][1]) >= self._traj_min:
                traj.append((float(pose[0]), float(pose[1])))
        full = self._full_paths[1] if self._full_paths is not None and self._full_paths[0] == step - 1 else None
        self._paths(step, obs.poses, waypoints, full)
        self._full_paths = None
        cell_area = float(occ.geometry.resolution) ** 2
        self._json(S.TOPIC_METRICS, {
            "step": int(step),
            "time_s": round(step * self.dt, 6),
            "coverage": float(metrics.get("coverage", float("nan"))),
            "explored_m2": round(occ.open_cells() * cell_area, 4),
            "collisions": int(metrics.get("collisions", 0)),
            "bumped": [bool(b) for b in obs.bumped],
        }, ns)
        if self._map_every and step % self._map_every == 0:
            self._map(step, frontier_cells=None)
        if bool(self.lc.depth):
            self._depth(step, obs)

    def on_paths(self, step: int, paths: list[np.ndarray]) -> None:
        """Optional hook: each robot's full local-planner path ((K, 2) map cells, robot first) as
        planned at ``step``; the next ``on_step`` logs it instead of robot -> waypoint -> goal."""
        self._full_paths = (int(step), [np.asarray(p, dtype=np.int64).reshape(-1, 2) for p in paths])

    def on_end(self, result, occ: OccupancyMap, frontiers: FrontierSet) -> None:
        if self._writer is None:
            return
        self._occ = occ
        step = int(result.steps)
        ns = time_ns(step, self.dt)
        geometry = occ.geometry
        nodes = np.asarray(frontiers.nodes, dtype=np.int64).reshape(-1, 2)
        row = result.row() if hasattr(result, "row") else dict(result)
        self._proto(S.TOPIC_FRONTIERS, self._frontier_update(frontiers, ns), ns)
        self._map(step, frontier_cells=frontiers.cells, force=True)
        self._json(S.TOPIC_END, {
            "done_reason": str(row["done_reason"]),
            "steps": step,
            "coverage": float(row["coverage"]),
            "result": row,
            "frontiers_left": {
                "cells": int(len(frontiers.cells)),
                "nodes": nodes.tolist(),
                "nodes_xy": np.round(geometry.cell_to_world(nodes), 4).tolist() if len(nodes) else [],
                "node_sizes": np.asarray(frontiers.node_sizes, dtype=np.int64).tolist(),
            },
        }, ns)
        self.close()

    # -- file ---------------------------------------------------------------------------------

    def close(self) -> None:
        """Finish the file (index + summary); safe to call twice or before any episode data."""
        if self._writer is not None and not self._finished:
            self._finished = True
            try:
                self._writer.finish()
            finally:
                assert self._file is not None
                self._file.close()

    def __enter__(self) -> "McapEpisodeLogger":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _open(self) -> None:
        if self._writer is not None:
            raise RuntimeError("McapEpisodeLogger logs one episode; make a new one per episode")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = _DirectFile(self.path)
        self._writer = McapWriter(self._file, chunk_size=self._chunk_bytes, compression=self._compression)
        self._writer.start(profile=S.PROFILE, library=f"ncm {package_versions().get('ncm', '')}".strip())

    def _channel(self, topic: str, message_class=None) -> int:
        channel = self._channels.get(topic)
        if channel is not None:
            return channel
        assert self._writer is not None
        if message_class is None:
            name, data = S.json_schema_bytes(topic)
            schema_id = self._writer.register_schema(name=name, encoding="jsonschema", data=data)
            channel = self._writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_id)
        else:
            key = message_class.DESCRIPTOR.full_name
            if key not in self._schemas:
                self._schemas[key] = register_schema(self._writer, message_class)
            channel = self._writer.register_channel(topic=topic, message_encoding="protobuf", schema_id=self._schemas[key])
        self._channels[topic] = channel
        return channel

    def _write(self, topic: str, channel: int, data: bytes, ns: int) -> None:
        assert self._writer is not None
        count = self.message_counts.get(topic, 0)
        self._writer.add_message(channel_id=channel, log_time=ns, publish_time=ns, data=data, sequence=count)
        self.message_counts[topic] = count + 1

    def _proto(self, topic: str, message, ns: int) -> None:
        self._write(topic, self._channel(topic, type(message)), message.SerializeToString(), ns)

    def _json(self, topic: str, payload: dict, ns: int) -> None:
        data = json.dumps(payload, separators=(",", ":"), default=_json_default, allow_nan=True).encode()
        self._write(topic, self._channel(topic), data, ns)

    # -- messages -----------------------------------------------------------------------------

    def _episode_info(self, scene: Scene, cfg: DictConfig, occ: OccupancyMap) -> dict:
        g = scene.geometry
        m = occ.geometry
        return {
            "format": S.FORMAT,
            "format_version": S.FORMAT_VERSION,
            "scene": {
                "name": scene.name, "source": scene.source, "resolution": float(g.resolution),
                "shape": list(g.shape), "origin": [float(v) for v in g.origin], "wall_height": float(scene.wall_height),
                "free_area_m2": round(scene.free_area_m2, 3),
                "mesh_path": str(scene.mesh_path) if scene.mesh_path else None,
            },
            "scene_spec": self.scene_spec,
            "seed": self.seed,
            "planner": planner_label(cfg.planner),
            "robots": self._n,
            "sim": str(cfg.sim.name),
            "time_step_s": self.dt,
            "map": {"resolution": float(m.resolution), "shape": list(m.shape), "origin": [float(v) for v in m.origin]},
            "robot": {"radius": self.radius, "height": self.height},
            "colors": {"robots": self._robot_colors, "cells": {n: self._lut[k].tolist() for k, n in enumerate(S.STATE_NAMES)}},
            "config": OmegaConf.to_container(cfg, resolve=True),
            "versions": dict(package_versions()),
            "started_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        }

    def _ground_truth_grid(self, scene: Scene, ns: int) -> Grid:
        """The scene's walls, faint, so Foxglove shows what is still to be found."""
        state = np.where(scene.occupancy == SCENE_WALL, S.OCCUPIED, S.UNKNOWN).astype(np.uint8)
        state[scene.occupancy == SCENE_FREE] = S.FREE
        lut = np.zeros((len(S.STATE_NAMES), 4), dtype=np.uint8)
        lut[S.OCCUPIED] = np.asarray(list(self.lc.colors.ground_truth_wall), dtype=np.uint8)
        return make_grid(state, scene.geometry, lut, ns)

    def _map(self, step: int, frontier_cells: np.ndarray | None, force: bool = False, planning: bool = False) -> None:
        """The fused map at ``step`` (with the trajectory lines, which change at the same pace).

        A planning cycle sends it unless one was sent less than ``map_min_interval_steps`` ago:
        the loop also replans whenever a robot is idle, which can be every step.
        """
        occ = self._occ
        if occ is None:
            return
        last = self._map_sent_step
        if not force and last is not None:
            if planning and step - last < self._map_min_interval:
                return
            if not planning and step == last:
                return
        state = grid_state(occ, frontier_cells)
        box = crop_box(state != S.UNKNOWN, self._margin) if self._crop else None
        ns = time_ns(step, self.dt)
        self._proto(S.TOPIC_MAP, make_grid(state, occ.geometry, self._lut, ns, box), ns)
        self._proto(S.TOPIC_TRAJECTORIES, self._trajectory_update(ns), ns)
        self._map_sent_step = step

    def _poses(self, step: int, obs: Observation) -> None:
        ns = time_ns(step, self.dt)
        stamp = _stamp(ns)
        transforms = [
            FrameTransform(
                timestamp=stamp, parent_frame_id=S.MAP_FRAME, child_frame_id=S.robot_frame(i),
                translation=Vector3(x=float(p[0]), y=float(p[1]), z=0.0), rotation=_quat_yaw(float(p[2])),
            )
            for i, p in enumerate(obs.poses)
        ]
        self._proto(S.TOPIC_TF, FrameTransforms(transforms=transforms), ns)

    def _paths(self, step: int, poses: np.ndarray, waypoints: np.ndarray, full: list[np.ndarray] | None) -> None:
        """Robot -> current waypoint (or the full planned path) -> goal, each pose facing along its leg."""
        ns = time_ns(step, self.dt)
        geometry = self._geometry
        assert geometry is not None and self._goals is not None
        stamp = _stamp(ns)
        for i, pose in enumerate(poses):
            points = [(float(pose[0]), float(pose[1]))]
            wp = np.asarray(waypoints[i], dtype=np.float64) if waypoints is not None and i < len(waypoints) else None
            if wp is not None and np.all(np.isfinite(wp)):
                cells = full[i] if full is not None and i < len(full) and len(full[i]) > 1 else None
                if cells is not None:
                    keep = np.unique(np.r_[np.arange(self._path_stride, len(cells), self._path_stride), len(cells) - 1])
                    points += [(float(x), float(y)) for x, y in geometry.cell_to_world(cells[keep])]
                else:
                    points.append((float(wp[0]), float(wp[1])))
                if self._goals[i, 0] >= 0:
                    gx, gy = geometry.cell_to_world(self._goals[i])
                    if (float(gx), float(gy)) != points[-1]:
                        points.append((float(gx), float(gy)))
            headings = [float(pose[2])]
            for (x0, y0), (x1, y1) in zip(points[:-1], points[1:]):
                headings.append(float(np.arctan2(y1 - y0, x1 - x0)) if (x1, y1) != (x0, y0) else headings[-1])
            msg = PosesInFrame(
                timestamp=stamp, frame_id=S.MAP_FRAME,
                poses=[_pose(x, y, 0.0, h) for (x, y), h in zip(points, headings)],
            )
            self._proto(S.topic_path(i), msg, ns)

    def _depth(self, step: int, obs: Observation) -> None:
        if obs.depth is None:
            return
        ns = time_ns(step, self.dt)
        for i, image in enumerate(np.asarray(obs.depth, dtype=np.float32)):
            h, w = image.shape
            msg = RawImage(
                timestamp=_stamp(ns), frame_id=S.robot_frame(i), width=int(w), height=int(h),
                encoding="32FC1", step=int(w * 4), data=np.ascontiguousarray(image, dtype="<f4").tobytes(),
            )
            self._proto(S.topic_depth(i), msg, ns)

    def _robot_rgba(self, i: int, alpha: float = 1.0):
        return _hex_rgba(self._robot_colors[i % len(self._robot_colors)], alpha)

    def _robot_bodies(self, ns: int) -> SceneUpdate:
        """Cylinders in each robot's own frame: the transforms move them, so they are sent once."""
        entities = []
        for i in range(self._n):
            color = _color(self._robot_rgba(i, 0.85))
            entities.append(SceneEntity(
                timestamp=_stamp(ns), frame_id=S.robot_frame(i), id=f"robot_{i}", frame_locked=True,
                lifetime=Duration(seconds=0),
                cylinders=[CylinderPrimitive(
                    pose=_pose(0.0, 0.0, self.height / 2.0),
                    size=Vector3(x=2 * self.radius, y=2 * self.radius, z=self.height),
                    bottom_scale=1.0, top_scale=1.0, color=color,
                )],
                arrows=[ArrowPrimitive(
                    pose=_pose(0.0, 0.0, self.height + 0.02), shaft_length=_ARROW_M * 0.7, shaft_diameter=0.04,
                    head_length=_ARROW_M * 0.3, head_diameter=0.1, color=color,
                )],
                texts=[TextPrimitive(
                    pose=_pose(0.0, 0.0, self.height + 0.25), billboard=True, font_size=14.0, scale_invariant=True,
                    color=_color((1, 1, 1, 1)), text=f"robot {i}",
                )],
            ))
        return SceneUpdate(entities=entities)

    def _frontier_update(self, frontiers: FrontierSet, ns: int) -> SceneUpdate:
        geometry = self._geometry
        assert geometry is not None
        nodes = np.asarray(frontiers.nodes, dtype=np.int64).reshape(-1, 2)
        sizes = np.asarray(frontiers.node_sizes, dtype=np.float64)
        spheres = []
        if len(nodes):
            xy = geometry.cell_to_world(nodes)
            diam = np.clip(np.sqrt(np.maximum(sizes, 1.0)) * geometry.resolution, _NODE_MIN_M, _NODE_MAX_M)
            color = _color(self._lut[S.FRONTIER] / 255.0)
            spheres = [
                SpherePrimitive(pose=_pose(x, y, d / 2.0), size=Vector3(x=d, y=d, z=d), color=color)
                for (x, y), d in zip(xy, diam)
            ]
        entity = SceneEntity(
            timestamp=_stamp(ns), frame_id=S.MAP_FRAME, id="frontier_nodes", lifetime=Duration(seconds=0),
            spheres=spheres,
        )
        deletion = SceneEntityDeletion(timestamp=_stamp(ns), type=SceneEntityDeletion.ALL)
        return SceneUpdate(deletions=[deletion], entities=[entity])

    def _goal_update(self, ns: int) -> SceneUpdate:
        geometry = self._geometry
        assert geometry is not None and self._goals is not None
        entities = []
        for i, goal in enumerate(self._goals):
            if goal[0] < 0:
                continue
            x, y = geometry.cell_to_world(goal)
            color = _color(self._robot_rgba(i))
            entities.append(SceneEntity(
                timestamp=_stamp(ns), frame_id=S.MAP_FRAME, id=f"goal_{i}", lifetime=Duration(seconds=0),
                cylinders=[CylinderPrimitive(
                    pose=_pose(x, y, _GOAL_M), size=Vector3(x=_GOAL_M, y=_GOAL_M, z=2 * _GOAL_M),
                    bottom_scale=0.0, top_scale=1.0, color=color,  # a cone pointing at the goal cell
                )],
                texts=[TextPrimitive(
                    pose=_pose(x, y, 2.2 * _GOAL_M), billboard=True, font_size=12.0, scale_invariant=True,
                    color=color, text=f"goal {i}",
                )],
            ))
        deletion = SceneEntityDeletion(timestamp=_stamp(ns), type=SceneEntityDeletion.ALL)
        return SceneUpdate(deletions=[deletion], entities=entities)

    def _trajectory_update(self, ns: int) -> SceneUpdate:
        entities = []
        for i, traj in enumerate(self._trajectories):
            entities.append(SceneEntity(
                timestamp=_stamp(ns), frame_id=S.MAP_FRAME, id=f"trajectory_{i}", lifetime=Duration(seconds=0),
                lines=[LinePrimitive(
                    type=LinePrimitive.LINE_STRIP, pose=_pose(0.0, 0.0, 0.02), thickness=0.05, scale_invariant=False,
                    points=[Point3(x=x, y=y, z=0.0) for x, y in _quantised(traj)], color=_color(self._robot_rgba(i)),
                )],
            ))
        return SceneUpdate(entities=entities)


def _quantised(points: list[tuple[float, float]]) -> np.ndarray:
    """Display coordinates on a 1/64 m lattice: exact binary fractions, whose doubles compress well."""
    return np.round(np.asarray(points, dtype=np.float64) * _TRAJ_LATTICE) / _TRAJ_LATTICE


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (Path, os.PathLike)):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def episode_log_path(run_dir: str | Path, scene_spec: str, planner: str, seed: int) -> Path:
    """``<run>/episodes/<scene>_<planner>_s<seed>.mcap``: one file per (scene, planner, seed) job."""
    spec = str(scene_spec)
    stem = Path(spec).stem if ("/" in spec or Path(spec).suffix) else spec
    safe = re.sub(r"[^A-Za-z0-9._-]+", "-", stem).strip("-") or "scene"
    return Path(run_dir) / "episodes" / f"{safe}_{planner}_s{int(seed)}.mcap"


def run_logged_episode(cfg: DictConfig, scene_spec: str, seed: int, path: str | Path):
    """``run_episode`` with an MCAP log at ``path``; the file is finished even when the episode raises."""
    from ncm_cli.episode import run_episode

    logger = McapEpisodeLogger(path, cfg, seed=seed, scene_spec=scene_spec)
    with logger:
        return run_episode(cfg, scene_spec, seed, observer=logger)
