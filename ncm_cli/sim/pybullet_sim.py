"""PyBullet backend: static scene geometry, dynamic robot bodies, CPU depth rendering.

- The scene grid is extruded into merged faces (``geometry.extrude``) and loaded as static
  concave triangle meshes, one body per square tile; a scene with ``mesh_path`` loads that
  mesh instead (split into the same tiles), plus the frame around the grid.
- Robots are dynamic cylinders on a frictionless ground plane, driven by their base velocity,
  reset before every physics substep for the duration of one action: walls and other robots
  push back through contacts. Roll and pitch are kept out by a large roll/pitch inertia and by
  writing back an upright pose (z, roll, pitch) after each action, keeping x, y and yaw from
  the physics.
- Depth comes from ``getCameraImage`` with the TinyRenderer (CPU only). Before each robot's
  image, the tiles outside that camera's view footprint are made transparent (TinyRenderer
  skips them), since its cost grows with every triangle it is handed and every pixel it shades;
  for the same reason long faces are cut (``render_face_max_m``) and tops above the camera are
  left out. The floor is flat at z = 0, so its depth is exact in closed form
  (``mount_height / -v`` per row) and composited with the rendered image instead of rasterising
  a ground plane that fills half of it. The camera sits inside its own robot's cylinder, whose
  faces all point away from it and are culled. The projection is shifted by half a pixel so
  that TinyRenderer samples pixel centres (the camera model of ``base.py``).
- A scene stays loaded across ``reset`` calls with the same Scene object; only the robots are
  re-created, and an episode repeats exactly for the same seed.
"""

from __future__ import annotations

import logging
import os

import numpy as np
from omegaconf import DictConfig

from ncm_cli.errors import NcmError
from ncm_cli.sim.base import (
    MotionModel,
    Simulator,
    check_start_poses,
    padded_heights,
    wrap_angle,
)
from ncm_cli.sim.geometry import extrude
from ncm_cli.types import Observation, RobotSpec, Scene

log = logging.getLogger(__name__)

_WALL_RGBA = [0.75, 0.75, 0.72, 1.0]
_ROBOT_RGBA = [0.15, 0.35, 0.8, 1.0]
_HIDDEN = [1.0, 1.0, 1.0, 0.0]
_FLOOR_EPS_M = 0.01  # mesh triangles this close to z = 0 everywhere are floor


class PyBulletSimulator(Simulator):
    def __init__(self, robot: RobotSpec, cfg: DictConfig):
        import pybullet

        self.p = pybullet
        self.robot = robot
        self.cfg = cfg
        self.render_depth = bool(cfg.render_depth)
        self.physics_hz = float(cfg.physics_hz)
        self.time_step_s = float(cfg.time_step_s)
        self.substeps = max(1, int(round(self.time_step_s * self.physics_hz)))
        self.tile_m = float(cfg.render_tile_m)
        self.merge = bool(cfg.wall_merge)
        self.face_max_m = float(cfg.render_face_max_m)
        self.gui = bool(cfg.gui)
        if self.gui and not os.environ.get("DISPLAY"):
            log.warning("sim.gui=true but no display is available; running PyBullet headless (DIRECT)")
            self.gui = False
        self.client = self.p.connect(self.p.GUI if self.gui else self.p.DIRECT)
        if self.client < 0:
            raise NcmError("cannot start PyBullet (p.connect failed)")
        self._scene_key = None
        self._tiles: list[tuple[int, np.ndarray, np.ndarray]] = []  # (body, lo, hi)
        self._tile_visible = np.zeros(0, dtype=bool)
        self._bodies: list[int] = []
        self.poses = np.zeros((0, 3))
        self.motion: MotionModel | None = None
        self.step_count = 0
        self.load_s = 0.0
        self._camera_setup()

    # -- setup ---------------------------------------------------------------------------------

    def _camera_setup(self) -> None:
        cam = self.robot.camera
        f = cam.focal_px
        v = (cam.height / 2.0 - (np.arange(cam.height) + 0.5)) / f
        with np.errstate(divide="ignore"):
            floor = np.where(v < 0, cam.mount_height / -v, np.inf)
        self._floor_z = np.where(floor <= cam.far, floor, np.inf).astype(np.float32)[:, None]  # (H, 1)
        self._vfov_deg = float(np.rad2deg(2.0 * np.arctan(cam.height / 2.0 / f)))
        projection = list(
            self.p.computeProjectionMatrixFOV(
                fov=self._vfov_deg, aspect=cam.width / cam.height, nearVal=cam.near, farVal=cam.far
            )
        )
        # TinyRenderer samples pixel (i, j) at integer image coordinates; shifting the frustum
        # by half a pixel in x and y (column-major entries (0, 2) and (1, 2)) makes it sample
        # pixel centres, the camera model of base.py (checked against the ray caster in tests).
        projection[8] += 1.0 / cam.width
        projection[9] += 1.0 / cam.height
        self._projection = projection
        # The 2D footprint of the view frustum: the camera and the two far corners.
        self._half_w = float(np.tan(np.deg2rad(cam.hfov_deg) / 2.0)) * cam.far

    def _load_scene(self, scene: Scene) -> None:
        import time

        p, cid = self.p, self.client
        t0 = time.perf_counter()
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        p.setTimeStep(1.0 / self.physics_hz, physicsClientId=cid)
        p.setPhysicsEngineParameter(numSolverIterations=int(self.cfg.solver_iterations), physicsClientId=cid)
        if self.gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=cid)
        ground = p.createMultiBody(
            0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid), -1, physicsClientId=cid
        )
        # Wheels are not modelled: the base slides on the ground without friction, so the
        # commanded velocity is what the body does until something pushes back.
        p.changeDynamics(ground, -1, lateralFriction=0.0, physicsClientId=cid)
        if not self.gui:
            p.changeVisualShape(ground, -1, rgbaColor=_HIDDEN, physicsClientId=cid)

        heights, origin = padded_heights(scene)
        res = scene.geometry.resolution
        tops_below = np.inf if self.gui else self.robot.camera.mount_height
        if scene.mesh_path is not None:
            frame = np.zeros_like(heights)
            frame[0, :] = frame[-1, :] = heights[0, 0]
            frame[:, 0] = frame[:, -1] = heights[0, 0]
            faces = extrude(frame, origin, res, self.tile_m, tops_below, self.merge, self.face_max_m)
            tiles = list(faces.tiles()) + _mesh_tiles(scene.mesh_path, self.tile_m)
        else:
            faces = extrude(heights, origin, res, self.tile_m, tops_below, self.merge, self.face_max_m)
            tiles = list(faces.tiles())
        self._tiles = []
        friction = float(self.cfg.friction)
        for _, vertices, indices, lo, hi in tiles:
            verts = vertices.tolist()
            idx = indices.astype(int).tolist()
            col = p.createCollisionShape(
                p.GEOM_MESH, vertices=verts, indices=idx, flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=cid
            )
            vis = p.createVisualShape(p.GEOM_MESH, vertices=verts, indices=idx, rgbaColor=_WALL_RGBA, physicsClientId=cid)
            body = p.createMultiBody(0, col, vis, physicsClientId=cid)
            p.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=cid)
            self._tiles.append((body, lo, hi))
        self._tile_visible = np.ones(len(self._tiles), dtype=bool)
        if self._tiles:
            self._tile_lo = np.array([t[1] for t in self._tiles])
            self._tile_hi = np.array([t[2] for t in self._tiles])
        self._bodies = []
        self.load_s = time.perf_counter() - t0

    def _spawn_robots(self, poses: np.ndarray) -> None:
        p, cid = self.p, self.client
        for body in self._bodies:
            p.removeBody(body, physicsClientId=cid)
        self._bodies = []
        r, h = self.robot.radius, self.robot.height
        mass = float(self.cfg.robot_mass_kg)
        # Roll/pitch inertia far above a cylinder's so that contacts cannot tip the base.
        izz = 0.5 * mass * r * r
        upright = 1e3 * mass * (r * r + h * h)
        for x, y, th in poses:
            col = self.p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=h, physicsClientId=cid)
            vis = self.p.createVisualShape(p.GEOM_CYLINDER, radius=r, length=h, rgbaColor=_ROBOT_RGBA, physicsClientId=cid)
            body = p.createMultiBody(
                mass, col, vis, basePosition=[x, y, h / 2.0],
                baseOrientation=p.getQuaternionFromEuler([0, 0, th]), physicsClientId=cid,
            )
            p.changeDynamics(
                body, -1, lateralFriction=float(self.cfg.friction), linearDamping=0.0, angularDamping=0.0,
                localInertiaDiagonal=[upright, upright, izz], physicsClientId=cid,
            )
            self._bodies.append(body)

    # -- Simulator -----------------------------------------------------------------------------

    def reset(self, scene: Scene, start_poses: np.ndarray, seed: int) -> Observation:
        poses = check_start_poses(start_poses)
        from ncm_cli.sim.grid import check_clearance

        check_clearance(scene, poses, self.robot.radius)
        key = (id(scene), scene.name, scene.source, scene.occupancy.shape)
        if key != self._scene_key:
            self._load_scene(scene)
            self._scene_key = key
            self._scene = scene  # keeps id(scene) from being reused while cached
        else:
            self.load_s = 0.0
        self._spawn_robots(poses)
        return self._start_episode(poses, seed)

    def step(self, actions: np.ndarray) -> Observation:
        p, cid = self.p, self.client
        dist, dtheta = self._commanded_motion(actions)
        duration = self.substeps / self.physics_hz
        start = self.poses.copy()
        heading = start[:, 2]
        lin = np.stack([dist * np.cos(heading), dist * np.sin(heading), np.zeros_like(dist)], 1) / duration
        ang = dtheta / duration
        bodies = self._bodies
        lin_l = lin.tolist()
        for _ in range(self.substeps):
            for i, body in enumerate(bodies):
                p.resetBaseVelocity(body, lin_l[i], [0.0, 0.0, ang[i]], physicsClientId=cid)
            p.stepSimulation(physicsClientId=cid)
        z = self.robot.height / 2.0
        poses = np.empty_like(start)
        for i, body in enumerate(bodies):
            pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
            yaw = p.getEulerFromQuaternion(orn)[2]
            poses[i] = (pos[0], pos[1], yaw)
            p.resetBasePositionAndOrientation(
                body, [pos[0], pos[1], z], p.getQuaternionFromEuler([0.0, 0.0, yaw]), physicsClientId=cid
            )
            p.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=cid)
        poses[:, 2] = wrap_angle(poses[:, 2])
        commanded = start[:, :2] + lin[:, :2] * duration
        bumped = np.hypot(*(poses[:, :2] - commanded).T) > float(self.cfg.bump_tolerance_m)
        self.poses = poses
        self.step_count += 1
        return self._observe(bumped)

    def close(self) -> None:
        if self.client is not None and self.client >= 0:
            try:
                self.p.disconnect(physicsClientId=self.client)
            except self.p.error:  # already gone
                pass
        self.client = None

    # -- observation ---------------------------------------------------------------------------

    def _observe(self, bumped: np.ndarray) -> Observation:
        depth = self._render(self.poses) if self.render_depth else None
        return Observation(step=self.step_count, poses=self.poses.copy(), depth=depth, bumped=bumped)

    def _cull(self, poses: np.ndarray) -> None:
        """Show exactly the tiles that the view footprint of one of ``poses`` overlaps."""
        if not self._tiles:
            return
        need = np.zeros(len(self._tiles), dtype=bool)
        far = self.robot.camera.far
        for x, y, th in poses:
            f = np.array([np.cos(th), np.sin(th)])
            left = np.array([-f[1], f[0]])
            tri = np.array([[x, y], [x, y] + far * f + self._half_w * left, [x, y] + far * f - self._half_w * left])
            need |= _boxes_meet_triangle(self._tile_lo, self._tile_hi, tri)
        p, cid = self.p, self.client
        for i in np.nonzero(need != self._tile_visible)[0]:
            p.changeVisualShape(self._tiles[i][0], -1, rgbaColor=_WALL_RGBA if need[i] else _HIDDEN, physicsClientId=cid)
        self._tile_visible = need

    def _render(self, poses: np.ndarray) -> np.ndarray:
        p, cid = self.p, self.client
        cam = self.robot.camera
        out = np.zeros((len(poses), cam.height, cam.width), dtype=np.float32)
        near, far = cam.near, cam.far
        clear = np.float32(1.0) - np.float32(1e-6)
        for n, (x, y, th) in enumerate(poses):
            if not self.gui:
                self._cull(poses[n : n + 1])
            eye = [x, y, cam.mount_height]
            target = [x + np.cos(th), y + np.sin(th), cam.mount_height]
            view = p.computeViewMatrix(eye, target, [0.0, 0.0, 1.0], physicsClientId=cid)
            img = p.getCameraImage(
                cam.width, cam.height, view, self._projection, renderer=p.ER_TINY_RENDERER,
                flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=cid,
            )
            buf = np.asarray(img[3], dtype=np.float32).reshape(cam.height, cam.width)
            z = far * near / (far - (far - near) * buf)
            z = np.where(buf < clear, z, np.inf)
            z = np.minimum(z, self._floor_z)
            z[~((z >= near) & (z <= far))] = 0.0
            out[n] = z
        return out


def _boxes_meet_triangle(lo: np.ndarray, hi: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Separating-axis test of axis-aligned boxes (K, 2) against one triangle (3, 2)."""
    meet = (tri[:, 0].max() >= lo[:, 0]) & (tri[:, 0].min() <= hi[:, 0])
    meet &= (tri[:, 1].max() >= lo[:, 1]) & (tri[:, 1].min() <= hi[:, 1])
    centre = (lo + hi) / 2.0
    half = (hi - lo) / 2.0
    for a in range(3):
        e = tri[(a + 1) % 3] - tri[a]
        normal = np.array([-e[1], e[0]])
        proj = tri @ normal
        c = centre @ normal
        rad = half @ np.abs(normal)
        meet &= (c + rad >= proj.min()) & (c - rad <= proj.max())
    return meet


def _mesh_tiles(mesh_path, tile_m: float) -> list:
    """A mesh file split into square tiles by triangle centroid (same tuple form as FaceSet.tiles)."""
    import trimesh

    try:
        mesh = trimesh.load(str(mesh_path), force="mesh")
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise NcmError(f"cannot load scene mesh {mesh_path}: {exc}") from None
    faces = np.asarray(mesh.faces, dtype=np.int64)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    if len(faces) == 0:
        raise NcmError(f"scene mesh {mesh_path} has no triangles")
    tri = vertices[faces]  # (F, 3, 3)
    # The floor (z = 0 in a scene mesh) is the ground plane's job and is composited analytically
    # in the depth images; in the mesh it would only add contacts and rasterising.
    tri = tri[~np.all(np.abs(tri[:, :, 2]) < _FLOOR_EPS_M, axis=1)]
    if len(tri) == 0:
        raise NcmError(f"scene mesh {mesh_path} has nothing above the floor")
    cell = np.floor(tri.mean(axis=1)[:, :2] / tile_m).astype(np.int64)
    _, tile = np.unique(cell, axis=0, return_inverse=True)
    out = []
    for t in np.unique(tile):
        tris = tri[tile == t]
        verts = tris.reshape(-1, 3)
        idx = np.arange(len(verts))
        out.append((int(t), verts, idx, verts[:, :2].min(0), verts[:, :2].max(0)))
    return out

