"""ANS-DeCen / ANS-Cen: the policy's shapes, goal projection, per-robot maps, training, team size."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from ncm_cli.ans.io import save_model
from ncm_cli.ans.model import ANSNet, flat_side, in_channels
from ncm_cli.ans.obs import Trajectories, goal_cells, orientation_bins, pool_whole, robot_planes, team_planes
from ncm_cli.ans.planner import ANSCenPlanner, ANSDeCenPlanner, new_arch
from ncm_cli.ans.projection import Reachability, project_goal, uses_known_space
from ncm_cli.config import compose
from ncm_cli.errors import NcmError
from ncm_cli.mapping import Mapper
from ncm_cli.types import Action, GridGeometry, OccupancyMap

REPO = Path(__file__).resolve().parents[1]
SMALL_WINDOW = "planner.window_m=6.4"  # G = 64 on the 10 cm map: the same code at a fraction of the cost


def net_for(mode: str, robots: int = 3, overrides=()) -> ANSNet:
    cfg = compose([f"planner=ans_{mode}", *overrides])
    torch.manual_seed(0)
    return ANSNet(new_arch(cfg.planner, mode, robots, float(cfg.mapping.cell_m)))


@pytest.mark.parametrize("shape", [(37, 90), (240, 240), (613, 401)])
def test_planes_and_network_shapes_for_any_map_size(shape):
    g = 64
    geom = GridGeometry(shape=shape, resolution=0.1, origin=(0.0, 0.0))
    rng = np.random.default_rng(0)
    explored = rng.random(shape) < 0.5
    occupied = explored & (rng.random(shape) < 0.1)
    cells = np.array([[shape[0] // 2, shape[1] // 3], [0, 0], [shape[0] - 1, shape[1] - 1]])
    traj = Trajectories(geom, 3, radius=1)
    traj.add(cells)
    traj.add(cells[::-1])
    one = robot_planes(explored, occupied, cells[0], traj.masks[0], g, 1)
    assert one.shape == (8, g, g) and one.dtype == np.uint8 and set(np.unique(one)) <= {0, 1}
    assert one[2, g // 2, g // 2] == 1 and one[2].sum() == 9  # the robot's 3x3 mark at the window centre
    # The pooled whole-map planes keep every robot mark and every obstacle somewhere.
    assert one[6].sum() >= 1 and one[4].any() == occupied.any()
    team = team_planes(explored, occupied, cells, traj.masks, g, 1)
    assert team.shape == (in_channels("cen", 3), g, g) == (20, g, g)
    for mode, planes, k in (("decen", one[None].repeat(3, 0), 1), ("cen", team[None], 3)):
        net = net_for(mode, overrides=[SMALL_WINDOW])
        orient = orientation_bins(np.linspace(-np.pi, np.pi, planes.shape[0] * k), 72).reshape(-1, k)
        mean, value = net(torch.from_numpy(planes).float(), torch.from_numpy(orient))
        assert mean.shape == (planes.shape[0], 2 * k) and value.shape == (planes.shape[0],)
        action, logp, v = net.act(planes, orient, np.random.default_rng(1))
        assert action.shape == (planes.shape[0], 2 * k) and np.isfinite(logp) and np.isfinite(v)
        # PPO re-evaluates the recorded action to the same log-prob.
        again, _ = net.log_prob_entropy(mean, torch.from_numpy(action))
        assert abs(float(again.detach().sum()) - logp) < 1e-3
        goals = goal_cells(action, cells if mode == "cen" else np.repeat(cells[:1], 3, 0), g)
        assert goals.shape == (3, 2)


def test_the_default_network_is_the_release_global_policy():
    net = net_for("decen")
    assert net.arch.size == 240  # 24 m at 10 cm
    convs = [m for m in net.main if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [32, 64, 128, 64, 32] and convs[0].in_channels == 8
    assert sum(isinstance(m, torch.nn.MaxPool2d) for m in net.main) == 4 and flat_side(240, 3) == 15
    assert net.linear1.in_features == 32 * 15 * 15 + 8 and net.linear2.out_features == 256
    assert net.orientation_emb.num_embeddings == 72 and net.orientation_emb.embedding_dim == 8
    assert net.log_std.shape == (2,) and net.mean.out_features == 2
    cen = net_for("cen", robots=4)
    assert cen.main[1].in_channels == 4 * 4 + 2 + 2 * 4 and cen.mean.out_features == 8
    assert cen.linear1.in_features == 32 * 15 * 15 + 4 * 8
    with pytest.raises(NcmError, match="pooled away"):
        net_for("decen", overrides=["planner.window_m=1.0"])


def test_pooling_keeps_a_single_mark_of_a_large_map():
    planes = np.zeros((1, 1000, 700), dtype=bool)
    planes[0, 999, 699] = True
    pooled = pool_whole(planes, 240)
    assert pooled.shape == (1, 240, 240) and pooled.sum() == 1


def corridor_map():
    """Two rooms side by side, seen by the robot in the left one; a wall between them."""
    h, w = 40, 60
    geom = GridGeometry(shape=(h, w), resolution=0.1, origin=(0.0, 0.0))
    explored = np.zeros((h, w), bool)
    occupied = np.zeros((h, w), bool)
    explored[5:35, 5:55] = True
    occupied[5, 5:55] = occupied[34, 5:55] = occupied[5:35, 5] = occupied[5:35, 54] = True
    occupied[5:35, 30] = True  # the dividing wall: the right room is seen (through a window) but closed
    return OccupancyMap(geom, explored, occupied)


def brute_nearest(mask, goal):
    cells = np.argwhere(mask)
    return cells[np.argmin(((cells - goal) ** 2).sum(axis=1))]


@pytest.mark.parametrize("goal", [(20, 30), (2, 10), (20, 45), (39, 59), (-30, -30), (20, 15)])
def test_a_goal_is_projected_onto_the_nearest_cell_the_robot_can_reach(goal):
    from scipy import ndimage

    occ = corridor_map()
    robot = np.array([20, 15])
    # Reachable by hand: free, more than 2.3 cells from any obstacle, in the robot's (closed) room.
    clear = ~occ.occupied & (ndimage.distance_transform_edt(~occ.occupied) > 2.3)
    clear[:, 30:] = clear[:5] = clear[35:] = clear[:, :5] = False
    for method in ("reachable", "known", "frontier"):
        reach = Reachability(occ, inflate_cells=2.3, known=uses_known_space(method))
        out = project_goal(np.array(goal), robot, reach, method, occ.geometry.shape)
        assert clear[tuple(out)], (method, goal, out)
        if method != "frontier":
            assert ((out - goal) ** 2).sum() == ((brute_nearest(clear, np.array(goal)) - goal) ** 2).sum()
        inside = 0 <= goal[0] < 40 and 0 <= goal[1] < 60
        if inside and clear[goal] and method != "frontier":
            assert tuple(out) == goal  # a reachable goal stays where it is
    none = project_goal(np.array(goal), robot, None, "none", occ.geometry.shape)
    assert tuple(none) == tuple(np.clip(goal, 0, [39, 59]))


def test_unknown_space_is_reachable_unless_only_known_space_counts():
    occ = corridor_map()
    occ.occupied[5:35, 5] = False  # the left wall was never seen: unknown lies beyond column 5
    occ.explored[:, :5] = False
    robot, goal = np.array([20, 15]), np.array([20, 1])
    reachable = Reachability(occ, inflate_cells=2.3, known=False)
    assert tuple(project_goal(goal, robot, reachable, "reachable", occ.geometry.shape)) == (20, 1)  # stays in the unknown
    known = Reachability(occ, inflate_cells=2.3, known=True)
    assert tuple(project_goal(goal, robot, known, "known", occ.geometry.shape)) == (20, 5)  # the seen edge facing it
    # A goal in the walled-off right room (seen through a window) comes back into the robot's room.
    out = project_goal(np.array([20, 40]), robot, reachable, "reachable", occ.geometry.shape)
    assert tuple(out) == (20, 27)
    # frontier: the nearest known cell next to unknown space, here the open left edge.
    assert project_goal(np.array([20, 25]), robot, known, "frontier", occ.geometry.shape)[1] == 5


def test_a_boxed_in_robot_gets_no_goal():
    occ = corridor_map()
    robot = np.array([20, 15])
    occ.occupied[18:23, 13] = occ.occupied[18:23, 17] = occ.occupied[18, 13:18] = occ.occupied[22, 13:18] = True
    for known in (True, False):
        reach = Reachability(occ, inflate_cells=2.3, known=known)  # no cell of the box is 2.3 cells from its walls
        assert tuple(project_goal(np.array([20, 40]), robot, reach, "reachable", occ.geometry.shape)) == (-1, -1)
    wider = Reachability(occ, inflate_cells=1.5)  # with a smaller margin the robot keeps its own spot
    assert tuple(project_goal(np.array([20, 40]), robot, wider, "known", occ.geometry.shape)) == (20, 15)


def test_a_robot_is_not_left_standing_by_its_goal():
    """A goal at the robot's feet becomes the frontier nearest the regressed point; a goal the
    robot gave up on keeps later goals away from it for a while."""
    from ncm_cli.planners.base import PlanningContext
    from ncm_cli.types import Assignment

    occ = corridor_map()
    occ.occupied[5:35, 5] = False  # unknown beyond the left edge
    occ.explored[:, :5] = False
    planner = ANSDeCenPlanner(compose(["planner=ans_decen"]).planner, net=net_for("decen", overrides=[SMALL_WINDOW]))
    planner.reset(1)
    robot = np.array([[20, 15]])
    goals = planner.project(np.array([[20, 16]]), robot, [occ], occ.geometry.shape, 0.1)
    assert tuple(goals[0]) == (20, 5) and planner.fallbacks == 1  # the open edge, 1 m away

    def ctx(step, reached):
        return PlanningContext(step=step, map=occ, frontiers=None, robot_cells=robot, robot_poses=np.zeros((1, 3)),
                               geodesic=None, previous=Assignment.none(1), goal_reached=np.array([reached]), rng=None)

    planner._last_goals = np.array([[20, 25]])
    planner.remember_given_up(ctx(50, True), 0.1)  # left at 1 m from it: given up
    out = planner.project(np.array([[20, 26]]), robot, [occ], occ.geometry.shape, 0.1)[0]
    assert np.hypot(*(out - [20, 25])) > 10 and out[1] < 30
    planner._last_goals = out[None]
    planner.remember_given_up(ctx(50 + planner.given_up_memory, False), 0.1)  # the memory expired
    assert tuple(planner.project(np.array([[20, 26]]), robot, [occ], occ.geometry.shape, 0.1)[0]) == (20, 26)


def _grid_obs(n_steps: int, poses: np.ndarray, scene_spec: str = "procedural:middle:0"):
    from ncm_cli.scene import load_scene
    from ncm_cli.sim import make_simulator

    cfg = compose(["sim=grid"])
    scene = load_scene(scene_spec, cfg)
    sim = make_simulator(cfg)
    try:
        out = [sim.reset(scene, poses, 0)]
        for _ in range(n_steps):
            out.append(sim.step(np.full(len(poses), Action.LEFT)))
    finally:
        sim.close()
    return cfg, scene, out


def test_per_robot_maps_stay_separate_and_the_fused_map_is_unchanged():
    from ncm_cli.config import robot_spec
    from ncm_cli.episode import map_geometry

    cfg = compose(["sim=grid"])
    from ncm_cli.scene import load_scene, sample_start_poses

    scene = load_scene("procedural:middle:0", cfg)
    poses = sample_start_poses(scene, 2, np.random.default_rng(3), cfg)
    poses[:, 2] = [0.0, np.pi]  # back to back: they see different parts of the room
    cfg, scene, observations = _grid_obs(6, poses)
    geom = map_geometry(scene, float(cfg.mapping.cell_m))
    robot = robot_spec(cfg)
    plain, split = Mapper(geom, robot, cfg.mapping), Mapper(geom, robot, cfg.mapping, per_robot=True)
    for obs in observations:
        a, b = plain.update(obs), split.update(obs)
        assert np.array_equal(a.explored, b.explored) and np.array_equal(a.occupied, b.occupied)  # opt-in changes nothing
    own = split.robot_maps()
    assert np.array_equal(own[0].explored | own[1].explored, b.explored)  # the fused map explores their union
    assert (own[0].explored & ~own[1].explored).any() and (own[1].explored & ~own[0].explored).any()
    for i in range(2):
        # Robot i's map is what a mapper fed with robot i's depth images alone builds.
        alone = Mapper(geom, robot, cfg.mapping)
        for obs in observations:
            single = type(obs)(step=obs.step, poses=obs.poses[i : i + 1], depth=obs.depth[i : i + 1], bumped=obs.bumped[i : i + 1])
            ref = alone.update(single)
        assert np.array_equal(own[i].explored, ref.explored) and np.array_equal(own[i].occupied, ref.occupied)
    with pytest.raises(RuntimeError, match="per_robot=True"):
        plain.robot_maps()


def test_decen_plans_each_robot_from_its_own_map(tmp_path):
    from ncm_cli.episode import Episode

    path = tmp_path / "decen.pt"
    save_model("ans_decen", net_for("decen", overrides=[SMALL_WINDOW]), path)
    cfg = compose(["planner=ans_decen", "sim=grid", f"planner.checkpoint={path}", "planner.sample=true"])
    episode = Episode(cfg, "procedural:middle:0", 0)
    ctx = episode.start()
    for _ in range(3):
        ctx = episode.advance(episode.planner.plan(ctx))
    assert ctx.robot_maps is not None and len(ctx.robot_maps) == 3
    planner = episode.planner
    maps = planner.robot_views(ctx)
    planes, _ = planner.observe(ctx, maps)
    g = planner.arch.size
    for i, m in enumerate(maps):
        from ncm_cli.ans.obs import local_crop

        assert np.array_equal(planes[i, 1], local_crop(m.explored, ctx.robot_cells[i], g))  # its own explored
        assert not np.array_equal(m.explored, ctx.map.explored)  # and not the team's
    episode.close()
    # Other planners get no per-robot maps (and the loop keeps none for them).
    other = Episode(compose(["planner=greedy", "sim=grid"]), "procedural:small:0", 0)
    assert other.start().robot_maps is None
    other.close()


def test_a_short_episode_of_each_planner_runs_and_is_deterministic(tmp_path):
    from ncm_cli.episode import run_episode

    for mode in ("cen", "decen"):
        path = tmp_path / f"{mode}.pt"
        save_model(f"ans_{mode}", net_for(mode, overrides=[SMALL_WINDOW]), path)
        cfg = compose([f"planner=ans_{mode}", "sim=grid", f"planner.checkpoint={path}",
                       "episode.max_steps_base=120", "episode.max_steps_per_m2=0"])
        a = run_episode(cfg, "procedural:small:0", 1)
        b = run_episode(cfg, "procedural:small:0", 1)
        assert a.planner == f"ans-{mode}" and a.steps > 0 and a.plans >= 2 and a.coverage > 0.1
        assert (a.steps, a.coverage, a.path_length_m) == (b.steps, b.coverage, b.path_length_m)


def test_cen_refuses_another_team_size_and_decen_refuses_a_cen_model(tmp_path):
    path = tmp_path / "cen3.pt"
    save_model("ans_cen", net_for("cen", robots=3, overrides=[SMALL_WINDOW]), path)
    planner = ANSCenPlanner(compose(["planner=ans_cen", f"planner.checkpoint={path}"]).planner)
    planner.reset(3)
    with pytest.raises(NcmError, match="team of 3 robots, not 5"):
        planner.reset(5)
    with pytest.raises(NcmError, match="holds a ans_cen model, not ans_decen"):
        ANSDeCenPlanner(compose(["planner=ans_decen", f"planner.checkpoint={path}"]).planner)
    with pytest.raises(NcmError, match="no bundled ans_decen model|does not exist"):
        ANSDeCenPlanner(compose(["planner=ans_decen", f"planner.checkpoint={tmp_path / 'missing.pt'}"]).planner)


def test_an_ans_cen_checkpoint_with_the_wrong_team_is_one_line_exit_2(tmp_path):
    path = tmp_path / "cen3.pt"
    save_model("ans_cen", net_for("cen", robots=3, overrides=[SMALL_WINDOW]), path)
    proc = subprocess.run(
        [sys.executable, "-m", "ncm_cli.cli", "eval", "planner=ans_cen", f"planner.checkpoint={path}", "robots=2",
         "sim=grid", "scene=procedural:small:0", "log.mcap=false", f"out={tmp_path / 'run'}"],
        capture_output=True, text=True, timeout=300, cwd=REPO,
    )
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert str(path) in lines[0] and "3 robots, not 2" in lines[0]


ANS_TINY = [
    "planner=ans_decen",
    SMALL_WINDOW,
    "scene=procedural:small:0",
    "train.scenes=procedural:small:0-2",
    "train.episodes_per_update=1",
    "train.workers=1",
    "train.save_every=1",
    "train.minibatches=2",
    "train.epochs=1",
    "train.device=cpu",
    "episode.max_steps_base=60",
    "episode.max_steps_per_m2=0",
]


def test_a_short_ans_decen_training_run_saves_and_resumes(tmp_path):
    from ncm_cli.experiments import runio
    from ncm_cli.train.checkpoint import read_checkpoint
    from ncm_cli.train.trainer import train_cli, train_overrides

    run = tmp_path / "run"
    cfg = compose(train_overrides(ANS_TINY + ["train.updates=1", f"out={run}"]))
    # The ANS release's PPO settings come with the planner; the user's own still win.
    assert (cfg.train.lr_actor, cfg.train.ent_coef, cfg.train.vf_coef, cfg.train.epochs) == (2.5e-5, 0.001, 0.5, 1)
    assert train_cli(cfg) == run
    rows = runio.read_csv(run / "metrics.csv")
    assert [r["update"] for r in rows] == ["1"] and int(rows[0]["decisions"]) > 0
    first = read_checkpoint(run)
    assert first["policy"] == "ans_decen" and first["critic"] == {} and first["arch"]["size"] == 64
    assert [g["lr"] for g in first["optimizer"]["param_groups"]] == [2.5e-5]  # one group: the network's own critic

    train_cli(None, resume_dir=run, overrides=[f"resume={run}", "train.updates=2"])
    rows = runio.read_csv(run / "metrics.csv")
    assert [r["update"] for r in rows] == ["1", "2"] and int(rows[1]["env_steps"]) > int(rows[0]["env_steps"])
    second = read_checkpoint(run)
    assert second["counters"]["update"] == 2
    assert any(not torch.equal(first["actor"][k], second["actor"][k]) for k in first["actor"])
    # The run's model is a planner=ans_decen checkpoint.
    planner = ANSDeCenPlanner(compose(["planner=ans_decen", f"planner.checkpoint={run}"]).planner)
    assert all(torch.equal(planner.net.state_dict()[k], second["actor"][k]) for k in second["actor"])
    with pytest.raises(NcmError, match="holds a ans_decen model, not ans_cen"):
        ANSCenPlanner(compose(["planner=ans_cen", f"planner.checkpoint={run}"]).planner)


@pytest.mark.parametrize("mode", ["cen", "decen"])
def test_the_bundled_model_explores_a_scene_it_never_trained_on(mode):
    """`planner=ans_cen` / `ans_decen` with no checkpoint load the packaged model (a trained one:
    its file records the run that made it) and explore a held-out scene."""
    from ncm_cli.ans.io import default_model
    from ncm_cli.episode import run_episode

    path = default_model(f"ans_{mode}")
    assert path.is_file(), f"{path} is not bundled"
    payload = torch.load(path, map_location="cpu", weights_only=True)
    assert payload["policy"] == f"ans_{mode}" and payload["arch"]["size"] == 240
    result = run_episode(compose([f"planner=ans_{mode}", "sim=grid", "episode.max_steps_base=400",
                                  "episode.max_steps_per_m2=0"]), "procedural:small:5000", 0)
    assert result.planner == f"ans-{mode}" and result.coverage > 0.5


def test_the_bundled_ans_cen_model_refuses_another_team_size_in_one_line(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "ncm_cli.cli", "eval", "planner=ans_cen", "robots=5", "sim=grid",
         "scene=procedural:small:0", "log.mcap=false", f"out={tmp_path / 'run'}"],
        capture_output=True, text=True, timeout=300, cwd=REPO,
    )
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "ans_cen_default.pt" in lines[0] and "3 robots, not 5" in lines[0]
    assert not (tmp_path / "run").exists()
