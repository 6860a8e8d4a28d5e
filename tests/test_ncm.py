"""NeuralCoMapping planner: the mGNN, the Sinkhorn layer, the planner and model files,
on synthetic graphs and hand-built map snapshots (10 cm cells, origin 0)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from ncm_cli.config import compose
from ncm_cli.errors import NcmError
from ncm_cli.geodesic import GeodesicOracle, GeodesicSettings
from ncm_cli.ncm import io as ncm_io
from ncm_cli.ncm.graph import GraphInput, GraphSettings, History, build_graph, collate, frontier_goal_metres
from ncm_cli.ncm.model import DistanceEmbedding, EdgeLogits, log_sinkhorn
from ncm_cli.ncm.planner import (
    NeuralCoMappingPlanner,
    actor_from_cfg,
    deterministic_assignment,
    hold_goal_order,
    sample_rows,
    training_session,
)
from ncm_cli.planners import PlanningContext, make_planner
from ncm_cli.types import Assignment, FrontierSet, GridGeometry, OccupancyMap

RES = 0.1


@pytest.fixture(scope="module")
def base_cfg():
    return compose(["planner=ncm"])


def planner_cfg(base_cfg, **overrides):
    cfg = base_cfg.planner.copy()
    for key, value in overrides.items():
        cfg[key] = value
    return cfg


def actor(base_cfg, seed=0, **overrides):
    torch.manual_seed(seed)
    return actor_from_cfg(planner_cfg(base_cfg, **overrides))


def random_graph(rng, nr, nf, nw, ng, unreachable=0.2) -> GraphInput:
    def xy(n):
        return rng.uniform(-1, 1, (n, 2)).astype(np.float32)

    reach = rng.random((nr, nf)) > unreachable
    reach[np.arange(nr), rng.integers(nf, size=nr)] = True  # every robot reaches something
    return GraphInput(
        xy(nr), xy(nf), xy(nw), xy(ng),
        rng.uniform(0, 3, (nr, nf)).astype(np.float32), reach,
        rng.uniform(0, 3, (nr, nw)).astype(np.float32), rng.uniform(0, 3, (nf, ng)).astype(np.float32),
    )


# --------------------------------------------------------------------------- model


@pytest.mark.parametrize("sizes", [(1, 1, 0, 0), (2, 5, 3, 0), (3, 40, 7, 9), (9, 3, 0, 4), (5, 120, 30, 30)])
def test_shapes_for_any_robot_and_frontier_count(base_cfg, sizes):
    model = actor(base_cfg)
    g = random_graph(np.random.default_rng(1), *sizes)
    with torch.no_grad():
        log_p = model.log_assignment(collate([g]))
        logp, ent = model.evaluate(collate([g]), torch.zeros(1, sizes[0], dtype=torch.long))
    assert log_p.shape == (1, sizes[0], sizes[1])
    assert torch.isfinite(log_p).all() and torch.isfinite(logp).all() and torch.isfinite(ent).all()


@pytest.mark.parametrize("affinity", ["neural", "correlation", "geodesic"])
@pytest.mark.parametrize("history", [True, False])
def test_padded_batch_equals_unbatched(base_cfg, affinity, history):
    model = actor(base_cfg, affinity=affinity, history=history)
    rng = np.random.default_rng(2)
    graphs = [random_graph(rng, *s) for s in [(3, 10, 4, 0), (1, 2, 0, 0), (5, 7, 3, 6), (2, 1, 0, 2)]]
    graphs[2].reach_rf[1] = False  # a robot that reaches nothing
    actions = torch.tensor([[0, 3, 1, -1, -1], [1, -1, -1, -1, -1], [2, -1, 0, 6, 4], [0, 0, -1, -1, -1]])
    with torch.no_grad():
        batch = collate(graphs)
        log_p = model.log_assignment(batch)
        logp, ent = model.evaluate(batch, actions)
        for b, g in enumerate(graphs):
            one = collate([g])
            nr, nf = g.sizes()[:2]
            single = model.log_assignment(one)[0]
            reach = torch.from_numpy(g.reach_rf)
            torch.testing.assert_close(log_p[b, :nr, :nf][reach], single[reach], rtol=1e-4, atol=1e-4)
            lp1, ent1 = model.evaluate(one, actions[b : b + 1, :nr])
            torch.testing.assert_close(logp[b], lp1[0], rtol=1e-4, atol=1e-4)
            torch.testing.assert_close(ent[b], ent1[0], rtol=1e-4, atol=1e-4)


def test_gradients_are_finite_through_padding(base_cfg):
    model = actor(base_cfg)
    rng = np.random.default_rng(3)
    graphs = [random_graph(rng, 3, 12, 5, 4), random_graph(rng, 2, 3, 0, 0)]
    graphs[0].reach_rf[2] = False
    logp, ent = model.evaluate(collate(graphs), torch.tensor([[1, 2, -1], [0, 2, -1]]))
    (logp.sum() + ent.sum()).backward()
    grads = [p.grad for p in model.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    assert model.dustbin.grad is not None and model.dustbin.grad.abs() > 0


def test_reduced_distance_embedding_is_the_mlp_on_the_distance_range():
    """The reduced form (only the units that switch inside [0, clip] get a ReLU) must be the plain
    1-32-32 MLP there, value and gradients, whatever the kinks: inside, outside, w1 = 0."""
    torch.manual_seed(0)
    clip = 3.0
    emb = DistanceEmbedding(32, clip)
    with torch.no_grad():
        emb.l1.weight[:4, 0] = 0.0  # constant units, on (b > 0) or off
        emb.l1.bias[:4] = torch.tensor([0.5, -0.5, 0.0, 2.0])
        emb.l1.bias[4:8] = -emb.l1.weight[4:8, 0] * torch.tensor([0.0, clip, 1.0, -2.0])  # kinks at the ends
    d = torch.cat([torch.tensor([0.0, clip]), torch.rand(500) * clip]).reshape(1, 2, 251)

    coeffs = emb.coefficients()
    features = DistanceEmbedding.features(d, coeffs)
    got = torch.einsum("ij,bnmj->bnmi", coeffs.weight, features) + coeffs.bias
    want = emb.l2(torch.relu(emb.l1(d[..., None])))
    assert 0 < features.shape[-1] - 1 < 32
    assert torch.allclose(got, want, atol=1e-5)

    probe = torch.randn_like(want)
    grads_got = torch.autograd.grad((got * probe).sum(), list(emb.parameters()))
    grads_want = torch.autograd.grad((want * probe).sum(), list(emb.parameters()))
    for g, w in zip(grads_got, grads_want):
        assert torch.allclose(g, w, atol=1e-4, rtol=1e-4)


def test_fused_edge_logits_are_the_edge_mlp_with_its_gradients():
    """The hand-written edge MLP (in-place passes, its own backward) must be w . relu(a_i + b_j +
    f_ij @ P) + c, value and every gradient, also on transposed (non-contiguous) features as the
    frontier -> robot direction passes them."""
    torch.manual_seed(0)

    def plain(a, b, f, p, w, c):
        return torch.relu(a[:, :, None, :] + b[:, None, :, :] + f @ p) @ w + c

    shapes = [(2, 5, 8), (2, 7, 8), (2, 5, 7, 4), (4, 8), (8,), ()]
    for transposed in (False, True):
        args = [torch.randn(s, dtype=torch.float64) for s in shapes]
        if transposed:
            args[2] = torch.randn(2, 7, 5, 4, dtype=torch.float64).transpose(1, 2)
        args = [x.requires_grad_() for x in args]
        got, want = EdgeLogits.apply(*args), plain(*args)
        torch.testing.assert_close(got, want)
        probe = torch.randn_like(want)
        for g, w in zip(torch.autograd.grad((got * probe).sum(), args), torch.autograd.grad((want * probe).sum(), args)):
            torch.testing.assert_close(g, w)
        with torch.inference_mode():
            torch.testing.assert_close(EdgeLogits.apply(*[x.detach() for x in args]), want.detach())


def test_inference_weight_terms_follow_every_weight_change(base_cfg):
    """Inference keeps the weight-only edge terms between forwards; after any in-place change of
    any parameter (an optimizer step, load_state_dict) its output must equal a forward that
    rebuilds them (autograd on), bit for bit."""
    model = actor(base_cfg)
    batch = collate([random_graph(np.random.default_rng(4), 3, 30, 6, 8)])

    def cached():
        with torch.inference_mode():
            return model.log_assignment(batch)

    def rebuilt():
        with torch.enable_grad():
            return model.log_assignment(batch).detach()

    assert torch.equal(cached(), rebuilt())
    gen = torch.Generator().manual_seed(5)
    for name, param in model.named_parameters():
        with torch.no_grad():
            param.add_(0.3 * torch.randn(param.shape, generator=gen))
        assert torch.equal(cached(), rebuilt()), name
    other = actor(base_cfg, seed=1).state_dict()
    model.load_state_dict(other)
    assert torch.equal(cached(), rebuilt())


def test_planner_refuses_an_actor_built_for_other_graph_inputs(base_cfg):
    for key, value in (("history", False), ("dist_clip", 5.0)):
        with pytest.raises(NcmError, match=f"planner.{key}"):
            NeuralCoMappingPlanner(planner_cfg(base_cfg), actor=actor(base_cfg, **{key: value}))
    # history_max_nodes null takes the actor's cap; a number must be it.
    capped = actor(base_cfg, history_max_nodes=32)
    assert NeuralCoMappingPlanner(planner_cfg(base_cfg), actor=capped).settings.history_max_nodes == 32
    with pytest.raises(NcmError, match="planner.history_max_nodes=32, but the config has planner.history_max_nodes=0"):
        NeuralCoMappingPlanner(planner_cfg(base_cfg, history_max_nodes=0), actor=capped)


def test_a_model_may_be_run_with_a_wider_distance_clip_but_not_a_narrower_one(base_cfg):
    """planner.dist_clip above the trained value widens the distance inputs (same weights, the
    embedding's MLP past the trained range); below it would cut into what the model learnt on."""
    trained = make_planner(base_cfg.planner).actor
    wider = make_planner(planner_cfg(base_cfg, dist_clip=2 * base_cfg.planner.dist_clip)).actor
    assert wider.arch.dist_clip == 2 * trained.arch.dist_clip
    assert wider.mgnn.emb_rf.clip == wider.arch.dist_clip
    for (name, a), (_, b) in zip(trained.state_dict().items(), wider.state_dict().items()):
        assert torch.equal(a, b), name
    with pytest.raises(NcmError, match=r"trained with planner.dist_clip=3.0, but the config has planner.dist_clip=2.0"):
        make_planner(planner_cfg(base_cfg, dist_clip=2.0))


def test_sinkhorn_rows_and_columns_normalised_with_dustbin():
    torch.manual_seed(0)
    b, n, m = 3, 4, 9
    scores = torch.randn(b, n, m) * 3
    row_mask = torch.tensor([[1, 1, 1, 1], [1, 1, 0, 0], [1, 1, 1, 0]], dtype=torch.bool)
    col_mask = torch.ones(b, m, dtype=torch.bool)
    col_mask[1, 5:] = False
    pair = row_mask[:, :, None] & col_mask[:, None, :]
    pair[2, 0, :4] = False  # masked pairs: no mass there
    out = log_sinkhorn(scores, pair, row_mask, col_mask, torch.tensor(0.5), iters=200).exp()
    for k in range(b):
        nr, nc = int(row_mask[k].sum()), int(col_mask[k].sum())
        p = out[k][: n + 1][:, : m + 1]
        rows = p[:n][row_mask[k]].sum(dim=1)
        cols = p[:, :m][:, col_mask[k]].sum(dim=0)
        torch.testing.assert_close(rows, torch.ones_like(rows), atol=1e-4, rtol=0)
        torch.testing.assert_close(cols, torch.ones_like(cols), atol=1e-4, rtol=0)
        assert abs(float(p[n, :m][col_mask[k]].sum() + p[n, m]) - nc) < 1e-3  # dustbin row: one per frontier
        assert abs(float(p[:n, m][row_mask[k]].sum() + p[n, m]) - nr) < 1e-3  # dustbin column: one per robot
        assert float(p[:n][~row_mask[k]].sum()) == 0.0 and float(p[:, :m][:, ~col_mask[k]].sum()) == 0.0
    assert float(out[2, 0, :4].max()) < 1e-30
    # 5 iterations (the default) end on a column update: columns exact, rows close.
    few = log_sinkhorn(scores[:1], pair[:1], row_mask[:1], col_mask[:1], torch.tensor(0.5), iters=5).exp()[0]
    torch.testing.assert_close(few[:, :m].sum(dim=0), torch.ones(m), atol=1e-5, rtol=0)


def test_permutation_equivariance_over_frontier_order(base_cfg):
    for history in (True, False):
        model = actor(base_cfg, history=history)
        g = random_graph(np.random.default_rng(4), 3, 25, 6, 8)
        perm = np.random.default_rng(5).permutation(25)
        gp = GraphInput(g.xy_r, g.xy_f[perm], g.xy_w, g.xy_g, g.d_rf[:, perm], g.reach_rf[:, perm], g.d_rw, g.d_fg[perm])
        with torch.no_grad():
            a = model.log_assignment(collate([g]))[0]
            b = model.log_assignment(collate([gp]))[0]
        reach = torch.from_numpy(g.reach_rf[:, perm])
        torch.testing.assert_close(a[:, perm][reach], b[reach], rtol=1e-4, atol=1e-4)


def test_history_nodes_matter_only_with_history(base_cfg):
    rng = np.random.default_rng(6)
    g = random_graph(rng, 3, 15, 5, 5)
    g2 = GraphInput(g.xy_r, g.xy_f, -g.xy_w, g.xy_g[::-1].copy(), g.d_rf, g.reach_rf, g.d_rw * 0.5, g.d_fg[:, ::-1].copy())
    with torch.no_grad():
        on = actor(base_cfg, history=True)
        assert not torch.allclose(on.log_assignment(collate([g])), on.log_assignment(collate([g2])))
        off = actor(base_cfg, history=False)
        torch.testing.assert_close(off.log_assignment(collate([g])), off.log_assignment(collate([g2])))


def test_ablation_affinities(base_cfg):
    g = random_graph(np.random.default_rng(7), 3, 20, 4, 4, unreachable=0.0)
    geo = actor(base_cfg, affinity="geodesic")
    assert geo.mgnn is None and [n for n, _ in geo.named_parameters()] == ["dustbin"]
    with torch.no_grad():
        torch.testing.assert_close(geo.affinity(collate([g])), -torch.from_numpy(g.d_rf)[None])
        neural = actor(base_cfg, affinity="neural").affinity(collate([g]))
        corr = actor(base_cfg, affinity="correlation").affinity(collate([g]))
    assert neural.shape == corr.shape == (1, 3, 20)
    assert not torch.allclose(neural, corr)
    with pytest.raises(NcmError, match="affinity"):
        actor(base_cfg, affinity="euclidean")


# --------------------------------------------------------------------------- decisions


def test_deterministic_assignment_is_one_to_one_and_reachable():
    rng = np.random.default_rng(8)
    for _ in range(50):
        n, m = int(rng.integers(1, 6)), int(rng.integers(1, 12))
        log_p = rng.normal(size=(n, m))
        reach = rng.random((n, m)) > 0.3
        idx = deterministic_assignment(log_p, reach)
        for i in range(n):
            assert (idx[i] == -1) == (not reach[i].any())
            if idx[i] >= 0:
                assert reach[i, idx[i]]
        if m >= n and reach.all():
            assert len(set(idx.tolist())) == n
    # Everybody prefers node 0; the Hungarian still hands out distinct nodes.
    log_p = np.log(np.array([[0.9, 0.05, 0.05], [0.8, 0.15, 0.05], [0.7, 0.1, 0.2]]))
    assert sorted(deterministic_assignment(log_p, np.ones((3, 3), bool)).tolist()) == [0, 1, 2]
    # More robots than nodes: row argmax, shared.
    assert deterministic_assignment(np.log(np.array([[0.9, 0.1], [0.6, 0.4], [0.3, 0.7]])), np.ones((3, 2), bool)).tolist() == [0, 0, 1]


def test_masked_frontiers_never_chosen(base_cfg):
    model = actor(base_cfg)
    rng = np.random.default_rng(9)
    planner = NeuralCoMappingPlanner(planner_cfg(base_cfg, sample=True), actor=model)
    det = NeuralCoMappingPlanner(planner_cfg(base_cfg), actor=model)
    for _ in range(20):
        g = random_graph(rng, 3, 8, 2, 2, unreachable=0.7)
        g.reach_rf[0] = False
        for p in (planner, det):
            idx, logp, _ = p.decide(g, rng)
            assert idx[0] == -1 and np.isfinite(logp)
            for i in (1, 2):
                assert g.reach_rf[i, idx[i]]
    probs = np.array([[0.0, 0.5, 0.5], [0.5, 0.25, 0.25]])
    reach = np.array([[True, False, True], [False, True, True]])
    draws = np.array([sample_rows(probs, reach, np.random.default_rng(s)) for s in range(200)])
    assert set(draws[:, 0].tolist()) == {2} and set(draws[:, 1].tolist()) == {1, 2}


def test_distance_tiebreak_decides_only_near_ties(base_cfg, monkeypatch):
    model = actor(base_cfg)
    g = random_graph(np.random.default_rng(3), 3, 3, 0, 0, unreachable=0.0)
    metres = np.array([[30.0, 20.0, 10.0], [20.0, 10.0, 30.0], [10.0, 30.0, 20.0]])  # nearest: 2, 1, 0
    flat = torch.full((1, 3, 3), -float(np.log(3.0)))
    sure = torch.tensor([[[0.0, -10.0, -10.0], [-10.0, 0.0, -10.0], [-10.0, -10.0, 0.0]]])
    rng = np.random.default_rng(0)
    for log_p, plain, with_tiebreak in ((flat, [0, 1, 2], [2, 1, 0]), (sure, [0, 1, 2], [0, 1, 2])):
        monkeypatch.setattr(model, "log_assignment", lambda batch, log_p=log_p: log_p)
        network_alone = NeuralCoMappingPlanner(planner_cfg(base_cfg), actor=model)
        tiebreak = NeuralCoMappingPlanner(planner_cfg(base_cfg, distance_tiebreak=0.1), actor=model)
        assert network_alone.decide(g, rng, metres)[0].tolist() == plain
        assert tiebreak.decide(g, rng, metres)[0].tolist() == with_tiebreak
    with pytest.raises(NcmError, match="distance_tiebreak"):
        NeuralCoMappingPlanner(planner_cfg(base_cfg, distance_tiebreak=-1.0), actor=model)


def test_hold_goal_order_stops_pure_swaps_only():
    nodes = np.array([[5, 5], [9, 9], [1, 7], [3, 3]])
    previous = np.array([[9, 9], [5, 5], [1, 7]])
    assert hold_goal_order(nodes, np.array([0, 1, 2]), previous).tolist() == [1, 0, 2]  # a swap: held
    assert hold_goal_order(nodes, np.array([1, 0, 2]), previous).tolist() == [1, 0, 2]  # unchanged
    assert hold_goal_order(nodes, np.array([0, 1, 3]), previous).tolist() == [0, 1, 3]  # a new goal: taken
    assert hold_goal_order(nodes, np.array([0, 1, -1]), previous).tolist() == [0, 1, -1]
    assert hold_goal_order(nodes, np.array([0, 1, 2]), np.full((3, 2), -1)).tolist() == [0, 1, 2]  # first plan


class GoalSwapCounter:
    """Episode observer: plans that hand the robots the goals they already had, in a new order."""

    def __init__(self):
        self.previous, self.swaps = None, 0

    def on_plan(self, step, frontiers, assignment):
        goals = [tuple(g) for g in assignment.goals.tolist()]
        if self.previous is not None and goals != self.previous and sorted(goals) == sorted(self.previous):
            self.swaps += 1
        self.previous = goals


@pytest.mark.slow
def test_the_default_planner_does_not_swap_far_goals_back_and_forth():
    """procedural:mp3d-large:2015 (a selection scene) ends with far goals that the network alone
    reorders plan after plan (22 times); planner.hold_goal_order, the default, keeps them."""
    from ncm_cli.episode import run_episode

    counts = {}
    for hold in (False, True):
        counter = GoalSwapCounter()
        cfg = compose(["planner=ncm", "sim=grid", "log.mcap=false", f"planner.hold_goal_order={str(hold).lower()}"])
        result = run_episode(cfg, "procedural:mp3d-large:2015", 0, counter)
        assert result.done_reason == "complete"
        counts[hold] = counter.swaps
    assert counts[False] > 10 and counts[True] == 0, counts
    assert compose(["planner=ncm"]).planner.hold_goal_order is True


# --------------------------------------------------------------------------- planner on a map


def box_snapshot(h=40, w=120, explored_cols=60):
    walls = np.zeros((h, w), dtype=bool)
    walls[[0, -1], :] = True
    walls[:, [0, -1]] = True
    walls[: h // 2 + 5, w // 2] = True  # a wall half across, with a gap below
    explored = np.zeros((h, w), dtype=bool)
    explored[:, :explored_cols] = True
    geometry = GridGeometry((h, w), RES, (0.0, 0.0))
    return OccupancyMap(geometry, explored, walls & explored)


def context(occ, nodes, robots, cfg, seed=0) -> PlanningContext:
    nodes = np.asarray(nodes, dtype=np.int64)
    robots = np.asarray(robots, dtype=np.int64)
    xy = occ.geometry.cell_to_world(robots)
    return PlanningContext(
        step=0, map=occ, frontiers=FrontierSet(nodes.copy(), nodes, np.ones(len(nodes), np.int64)),
        robot_cells=robots, robot_poses=np.concatenate([xy, np.zeros((len(robots), 1))], axis=1),
        geodesic=GeodesicOracle(occ, GeodesicSettings.from_cfg(cfg.geodesic)),
        previous=Assignment.none(len(robots)), goal_reached=np.zeros(len(robots), bool),
        rng=np.random.default_rng(seed),
    )


def test_graph_distances_and_history(base_cfg):
    occ = box_snapshot()
    nodes = [[5, 59], [20, 59], [35, 59], [35, 30]]
    robots = [[10, 10], [30, 10]]
    ctx = context(occ, nodes, robots, base_cfg)
    settings = GraphSettings.from_cfg(planner_cfg(base_cfg, history_max_nodes=0))
    history = History(settings.history_cell_m)
    history.add_robots(np.array([[10, 10], [10, 11], [30, 40]]), RES)  # (10, 11) shares a 40 cm cell
    history.add_goals(np.array([[35, 30], [-1, -1]]), RES)
    assert len(history.cells("w")) == 2 and len(history.cells("g")) == 1
    g, d_rf = build_graph(ctx, history, settings)
    assert g.sizes() == (2, 4, 2, 1)
    assert np.all((g.xy_f >= -1) & (g.xy_f <= 1))
    np.testing.assert_allclose(g.d_rf, np.minimum(d_rf / settings.dist_scale_m, settings.dist_clip), rtol=1e-5)
    assert d_rf[0, 3] > np.hypot(25, 20) * RES * 0.95  # geodesic, at least the straight line
    assert g.reach_rf.all() and g.d_fg.shape == (4, 1) and g.d_fg[3, 0] < 0.1  # node 3 is the goal itself
    # Pooling the sources: each member = its representative's distance + the line between them.
    cells = np.array([[5, 10], [6, 10], [30, 50], [31, 50]])
    exact = frontier_goal_metres(ctx.geodesic, np.array(nodes), cells)
    pooled = frontier_goal_metres(ctx.geodesic, np.array(nodes), cells, max_fields=2)
    assert pooled.shape == exact.shape == (4, 4)
    assert np.all(pooled >= exact - 0.25) and np.all(pooled <= exact + 0.5)


# --------------------------------------------------------------------------- the bounded history


def long_history(rng, cycles, side_cells, kinds=("w", "g")) -> History:
    history = History(0.4)
    for _ in range(cycles):
        if "w" in kinds:
            history.add_robots(rng.integers(0, side_cells, (3, 2)), RES)
        if "g" in kinds:
            history.add_goals(rng.integers(0, side_cells, (3, 2)), RES)
    return history


def test_history_cap_bounds_a_long_history_and_keeps_every_region():
    """Past the cap the graph gets the history de-duplicated on coarser cells: never more than
    the cap, most of it used, and every stored node near a kept one (a recency window of the
    same size forgets most of the map)."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(5)
    cap = 64
    history = History(0.4)
    robots = np.full((3, 2), 450)
    for cycle in range(1500):  # 3 robots on random walks, 1.6 m per cycle, in a 90 m x 90 m map
        robots = np.clip(robots + rng.integers(-16, 17, (3, 2)), 0, 899)
        history.add_robots(robots, RES)
        if cycle % 100 == 0 or cycle == 1499:
            assert len(history.cells("w", cap)) <= cap
    stored, kept = history.cells("w"), history.cells("w", cap)
    assert len(stored) > 20 * cap and 0.7 * cap <= len(kept) <= cap
    assert {tuple(c) for c in kept.tolist()} <= {tuple(c) for c in stored.tolist()}
    gap = cKDTree(kept * RES).query(stored * RES)[0]
    recent = cKDTree(stored[-cap:] * RES).query(stored * RES)[0]
    assert gap.max() < 20.0 and gap.mean() < 6.0
    assert recent.max() > 2 * gap.max() and recent.mean() > 2 * gap.mean()
    # Incremental reads (the level search resumes where the last one stopped) = one fresh read.
    fresh = History(0.4)
    fresh.add_robots(stored, RES)
    np.testing.assert_array_equal(fresh.cells("w", cap), kept)
    np.testing.assert_array_equal(history.copy().cells("w", cap), kept)
    # At or under the cap, or with no cap: every stored node, in order.
    np.testing.assert_array_equal(history.cells("w", 0), stored)
    np.testing.assert_array_equal(history.cells("w", len(stored)), stored)


def test_the_graph_holds_at_most_the_cap_of_each_history_set(base_cfg):
    occ = box_snapshot()
    nodes = [[5, 59], [20, 59], [35, 59], [35, 30]]
    ctx = context(occ, nodes, [[10, 10], [30, 10]], base_cfg)
    history = long_history(np.random.default_rng(6), 200, 40)  # the box is 4 m x 6 m
    assert len(history.cells("w")) > 40 and len(history.cells("g")) > 40
    for cap, expect_all in ((16, False), (0, True)):
        settings = GraphSettings.from_cfg(planner_cfg(base_cfg, history_max_nodes=cap))
        g, _ = build_graph(ctx, history, settings)
        if expect_all:
            assert g.sizes()[2:] == (len(history.cells("w")), len(history.cells("g")))
        else:
            assert 0 < g.sizes()[2] <= cap and 0 < g.sizes()[3] <= cap
            assert g.d_rw.shape == (2, g.sizes()[2]) and g.d_fg.shape == (4, g.sizes()[3])
    # A planner on a new model (ncm train's) plans on the bounded graph.
    planner = NeuralCoMappingPlanner(planner_cfg(base_cfg), actor=actor(base_cfg))
    cap = base_cfg.planner.new_model_history_max_nodes
    assert planner.actor.arch.history_max_nodes == planner.settings.history_max_nodes == cap > 0
    planner.reset(2)
    planner.history = history.copy()
    planner.plan(ctx)
    assert len(planner.history.cells("w", cap)) <= cap


def test_narrow_history_fields_give_the_same_graph(base_cfg):
    """The frontier <-> history-goal fields march only to the distance clip: the graph is the
    one the whole fields give."""
    from ncm_cli.ncm import graph as graph_module

    occ = box_snapshot()
    nodes = [[5, 59], [20, 59], [35, 59], [35, 30], [3, 40]]
    settings = GraphSettings.from_cfg(planner_cfg(base_cfg, history_max_nodes=0, dist_clip=0.3))  # 1.5 m
    history = long_history(np.random.default_rng(7), 30, 60, kinds=("g",))
    ctx = context(occ, nodes, [[10, 10], [30, 10]], base_cfg)
    narrow, _ = build_graph(ctx, history, settings)
    whole = graph_module.frontier_goal_metres(
        graph_module.coarser_oracle(context(occ, nodes, [[10, 10], [30, 10]], base_cfg), settings.history_downsample),
        np.asarray(nodes), history.cells("g"), settings.history_fields_max)
    assert (whole > 1.5).any() and (whole < 1.5).any()  # the clip cuts through the distances
    np.testing.assert_array_equal(narrow.d_fg, graph_module.normalise_distance(whole, settings))


def test_planner_plans_and_keeps_history(base_cfg):
    occ = box_snapshot()
    nodes = [[5, 59], [20, 59], [35, 59], [35, 30], [3, 40]]
    cfg = planner_cfg(base_cfg)
    planner = NeuralCoMappingPlanner(cfg, actor=actor(base_cfg))
    planner.reset(3)
    ctx = context(occ, nodes, [[10, 10], [30, 10], [20, 20]], base_cfg)
    goals = planner.plan(ctx).goals
    assert goals.shape == (3, 2) and len({tuple(x) for x in goals.tolist()}) == 3
    assert all(tuple(x) in {tuple(n) for n in nodes} for x in goals.tolist())
    assert len(planner.history.cells("w")) == 3 and len(planner.history.cells("g")) == 3
    planner.plan(context(occ, nodes, [[10, 10], [30, 10], [20, 20]], base_cfg))
    assert len(planner.history.cells("w")) == 3  # same cells: de-duplicated
    planner.reset(3)
    assert len(planner.history.cells("w")) == 0 and len(planner.history.cells("g")) == 0


def test_sampling_is_reproducible_per_seed(base_cfg):
    occ = box_snapshot()
    nodes = [[r, 59] for r in range(3, 38, 4)] + [[3, c] for c in range(30, 58, 4)]
    model = actor(base_cfg)
    runs = []
    for seed in (1, 1, 2):
        planner = NeuralCoMappingPlanner(planner_cfg(base_cfg, sample=True), actor=model)
        planner.reset(3)
        draws = [planner.plan(context(occ, nodes, [[10, 10], [30, 10], [20, 20]], base_cfg, seed=seed + 10 * k)).goals
                 for k in range(5)]
        runs.append(np.stack(draws))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_geodesic_affinity_goes_to_the_near_frontiers(base_cfg):
    occ = box_snapshot()
    nodes = [[5, 45], [35, 45], [20, 59]]
    robots = [[6, 40], [34, 40]]
    planner = make_planner(planner_cfg(base_cfg, affinity="geodesic"))  # no checkpoint needed
    assert isinstance(planner, NeuralCoMappingPlanner)
    planner.reset(2)
    goals = planner.plan(context(occ, nodes, robots, base_cfg)).goals
    assert goals.tolist() == [[5, 45], [35, 45]]


def test_training_session_records_decisions(base_cfg):
    occ = box_snapshot()
    nodes = [[5, 59], [20, 59], [35, 59]]
    model = actor(base_cfg)
    with training_session(model) as session:
        planner = make_planner(planner_cfg(base_cfg))
        planner.reset(2)
        assert planner.sample and planner.actor is model
        planner.plan(context(occ, nodes, [[10, 10], [30, 10]], base_cfg))
    assert len(session.decisions) == 1
    d = session.decisions[0]
    assert d.graph.sizes() == (2, 3, 0, 0) and d.action.shape == (2,) and d.log_prob <= 0
    with torch.no_grad():
        lp, _ = model.evaluate(collate([d.graph]), torch.from_numpy(d.action)[None])
    assert abs(float(lp[0]) - d.log_prob) < 1e-4


# --------------------------------------------------------------------------- model files


def test_checkpoint_round_trip_and_errors(base_cfg, tmp_path, monkeypatch):
    model = actor(base_cfg, seed=3)
    with torch.no_grad():
        model.dustbin.fill_(0.3)
    path = tmp_path / "m.pt"
    ncm_io.save_model(model, path)
    planner = make_planner(planner_cfg(base_cfg, checkpoint=str(path)))
    g = random_graph(np.random.default_rng(10), 3, 9, 2, 3)
    with torch.no_grad():
        torch.testing.assert_close(planner.actor.log_assignment(collate([g])), model.log_assignment(collate([g])))
    # A run directory works too (its model.pt).
    (tmp_path / "run").mkdir()
    ncm_io.save_model(model, tmp_path / "run" / ncm_io.MODEL_FILE)
    assert make_planner(planner_cfg(base_cfg, checkpoint=str(tmp_path / "run"))).actor.arch == model.arch

    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(path.read_bytes()[:1000])
    for bad in (corrupt, tmp_path / "missing.pt"):
        with pytest.raises(NcmError) as err:
            make_planner(planner_cfg(base_cfg, checkpoint=str(bad)))
        assert "\n" not in str(err.value)
    junk = tmp_path / "junk.pt"
    torch.save({"hello": 1}, junk)
    with pytest.raises(NcmError, match="not an ncm model"):
        make_planner(planner_cfg(base_cfg, checkpoint=str(junk)))
    with pytest.raises(NcmError, match="planner.blocks=3.*planner.blocks=2"):
        make_planner(planner_cfg(base_cfg, checkpoint=str(path), blocks=2))
    with pytest.raises(NcmError, match="planner.history"):
        make_planner(planner_cfg(base_cfg, checkpoint=str(path), history=False))
    broken = ncm_io.model_payload(model)
    broken["actor"] = {k: v[..., :1] if v.ndim else v for k, v in broken["actor"].items()}
    torch.save(broken, tmp_path / "shapes.pt")
    with pytest.raises(NcmError, match="does not fit"):
        make_planner(planner_cfg(base_cfg, checkpoint=str(tmp_path / "shapes.pt")))

    monkeypatch.setattr(ncm_io, "DEFAULT_MODEL", tmp_path / "nope" / "ncm_default.pt")
    with pytest.raises(NcmError, match="no bundled NeuralCoMapping model"):
        make_planner(planner_cfg(base_cfg))


def test_an_average_of_models_is_their_mean_and_runs_as_a_planner(base_cfg, tmp_path, capsys):
    import hashlib

    from ncm_cli.cli import main
    from ncm_cli.ncm.average import average_models

    models = [actor(base_cfg, seed=s) for s in (1, 2, 3)]
    paths = [tmp_path / f"m{s}.pt" for s in (1, 2, 3)]
    for model, path in zip(models, paths):
        ncm_io.save_model(model, path)
    out = tmp_path / "soup" / "mean.pt"
    payload = average_models(paths, out)
    assert payload["averaged_from"] == [{"path": str(p), "sha256": hashlib.sha256(p.read_bytes()).hexdigest()} for p in paths]
    assert all(value.dtype == torch.float32 for value in payload["actor"].values())
    planner = make_planner(planner_cfg(base_cfg, checkpoint=str(out)))
    states = [m.state_dict() for m in models]
    for name, value in planner.actor.state_dict().items():
        torch.testing.assert_close(value, (states[0][name] + states[1][name] + states[2][name]) / 3)
    # The mean is not one of its models in disguise: it decides otherwise than the first.
    g = random_graph(np.random.default_rng(4), 3, 9, 2, 3)
    with torch.no_grad():
        assert not torch.allclose(planner.actor.log_assignment(collate([g])), models[0].log_assignment(collate([g])))

    # The command line writes the same bytes, so an average is reproducible from its command.
    with pytest.raises(SystemExit) as done:
        main(["average", *map(str, paths), "--out", str(tmp_path / "cli.pt")])
    assert done.value.code == 0
    assert (tmp_path / "cli.pt").read_bytes() == out.read_bytes()
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(["average", *map(str, paths), "--parent", str(paths[0]), "--out", str(tmp_path / "cli2.pt")])
    printed = capsys.readouterr().out
    assert f"[0] {paths[0]}: step 0.000" in printed and "wrote" in printed


def test_steps_from_the_parent_give_their_lengths_and_directions(base_cfg, tmp_path):
    from ncm_cli.ncm.average import steps_from_parent

    parent = actor(base_cfg, seed=1)
    direction = {k: torch.randn_like(v) for k, v in parent.state_dict().items()}
    paths = []
    for i, scale in enumerate((1.0, 2.0, -1.0)):
        child = actor(base_cfg, seed=1)
        child.load_state_dict({k: v + scale * direction[k] for k, v in parent.state_dict().items()})
        paths.append(tmp_path / f"c{i}.pt")
        ncm_io.save_model(child, paths[-1])
    ncm_io.save_model(parent, tmp_path / "parent.pt")
    spread = steps_from_parent(paths, tmp_path / "parent.pt")
    length = float(torch.cat([d.flatten() for d in direction.values()]).norm())
    np.testing.assert_allclose(spread["step_norm"], [length, 2 * length, length], rtol=1e-4)
    np.testing.assert_allclose(spread["cosine"], [[1, 1, -1], [1, 1, -1], [-1, -1, 1]], atol=1e-4)
    assert spread["parent_norm"] > 0


def test_models_that_cannot_be_averaged_are_one_line_errors(base_cfg, tmp_path):
    from ncm_cli.ncm.average import average_models, steps_from_parent

    a, b = tmp_path / "a.pt", tmp_path / "b.pt"
    ncm_io.save_model(actor(base_cfg, seed=1), a)
    ncm_io.save_model(actor(base_cfg, seed=2, blocks=2), b)
    copy = tmp_path / "copy.pt"
    copy.write_bytes(a.read_bytes())
    ans = tmp_path / "ans.pt"
    torch.save({**ncm_io.read_payload(a), "policy": "ans_cen"}, ans)
    out = tmp_path / "out.pt"
    cases = [
        ([a], out, None, "at least two"),
        ([a, a], out, None, "hold the same bytes"),
        ([a, copy], out, None, "hold the same bytes"),
        ([a, b], out, None, "planner.blocks"),
        ([a, tmp_path / "missing.pt"], out, None, "does not exist"),
        ([a, tmp_path], out, None, "is a folder"),
        ([a, ans], out, None, "holds a ans_cen model"),
        ([a, out], out, None, "one of the models"),
        ([a, copy], tmp_path, None, "is a folder"),
    ]
    for paths, target, parent, needle in cases:
        with pytest.raises(NcmError, match=needle) as err:
            average_models(paths, target, parent)
        assert "\n" not in str(err.value)
    assert not out.exists()
    with pytest.raises(NcmError, match="not of the architecture of --parent"):
        steps_from_parent([b], a)
    # The parent is the file every branch came from: the average must not overwrite it.
    c, d = tmp_path / "c.pt", tmp_path / "d.pt"
    ncm_io.save_model(actor(base_cfg, seed=3), c)
    ncm_io.save_model(actor(base_cfg, seed=4), d)
    before = a.read_bytes()
    with pytest.raises(NcmError, match="is the --parent"):
        average_models([c, d], a, parent=a)
    assert a.read_bytes() == before
    with pytest.raises(NcmError, match="cannot write"):  # a file where the folder of --out belongs
        average_models([c, d], a / "x.pt")


def test_network_decides_on_a_graph_of_the_benchmark_size(base_cfg):
    """A graph of `ncm bench plan`'s size (3 robots, 300 frontier nodes, 40 + 40 history nodes):
    each robot gets a node of its own that it reaches, the same on every call. How fast is
    `ncm bench plan`'s to measure (plan_ms.ncm_network, the README's 10 ms target), not a test's."""
    model = actor(base_cfg)
    planner = NeuralCoMappingPlanner(planner_cfg(base_cfg), actor=model)
    g = random_graph(np.random.default_rng(11), 3, 300, 40, 40, unreachable=0.0)
    rng = np.random.default_rng(0)
    idx, log_prob, log_p = planner.decide(g, rng)
    assert log_p.shape == (3, 300) and np.isfinite(log_p).all() and np.isfinite(log_prob)
    assert idx.shape == (3,) and len(set(idx.tolist())) == 3 and g.reach_rf[np.arange(3), idx].all()
    for _ in range(5):
        assert planner.decide(g, rng)[0].tolist() == idx.tolist()


SMALL_BENCH = ["planner.bench.scene=procedural:small:0", "planner.bench.frontiers=20",
               "planner.bench.history_cycles=3", "planner.bench.repeats=1", "planner.bench.explore_radius_m=1.0"]


def test_bench_plan_json_reports_both_cases():
    """`ncm bench plan --json`: the five figures on the 300-frontier snapshot and on the large
    map, here shrunk to a procedural scene (the slow test below runs the real one)."""
    import json
    import subprocess
    import sys

    large = ["planner.bench.large_map.scene=procedural:middle:0", "planner.bench.large_map.frontiers=12",
             "planner.bench.large_map.explored_frac=0.5", "planner.bench.large_map.history_cycles=60",
             "planner.bench.large_map.repeats=1"]
    proc = subprocess.run([sys.executable, "-m", "ncm_cli.cli", "bench", "plan", "--json", *SMALL_BENCH, *large,
                           "planner.history_max_nodes=16"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    for case in (out, out["large_map"]):
        assert set(case["plan_ms"]) == set(case["plan_cpu_ms"]) == {"ncm_network", "ncm_total", "coscan", "ans_cen", "ans_decen"}
        assert all(v > 0 for v in case["plan_ms"].values())
        assert case["snapshot"]["robots"] == 3 and case["snapshot"]["history_max_nodes"] == 16
    assert out["snapshot"]["frontier_nodes"] == 20
    snap = out["large_map"]["snapshot"]
    assert snap["frontier_nodes"] == 12 and snap["history_goals"] > 16
    assert 0 < snap["graph_history_robots"] <= 16 and 0 < snap["graph_history_goals"] <= 16


@pytest.mark.slow
def test_bench_plan_large_map_is_office_g_and_the_cap_bounds_its_graph():
    """The real large case (office_g, thousands of history nodes): the bundled model on its
    unbounded graph against the same weights capped at 64. What the cap saves in time is
    `ncm bench plan`'s to measure (the README's office_g row), not a test's."""
    from ncm_cli.ncm.bench import bench_plan

    cheap = ["planner.bench.large_map.repeats=1", *SMALL_BENCH]
    full = bench_plan(compose(["planner=ncm", *cheap]))["large_map"]
    capped = bench_plan(compose(["planner=ncm", "planner.history_max_nodes=64", *cheap]))["large_map"]
    assert full["snapshot"]["scene"].endswith("office_g.yaml") and full["snapshot"]["explored_m2"] > 2000
    assert full["snapshot"]["graph_history_goals"] > 2000 and capped["snapshot"]["graph_history_goals"] <= 64
    assert 0 < capped["snapshot"]["graph_history_robots"] <= 64 < full["snapshot"]["graph_history_robots"]
    assert all(v > 0 for case in (full, capped) for v in case["plan_cpu_ms"].values())


def test_bench_learn_times_the_actor_update_and_leaves_no_gradients():
    from ncm_cli.train.bench import bench_learn

    cfg = compose(["planner=ncm", "planner.bench.scene=procedural:small:0", "planner.bench.explore_radius_m=1.0",
                   "train.bench.frontiers=10", "train.bench.history_cycles=4", "train.bench.decisions=3",
                   "train.bench.repeats=1", "train.chunk_elements=1"])  # one decision per chunk
    out = bench_learn(cfg)
    assert out["learn_ms"]["actor_fwd_bwd_per_decision"] > 0
    snap = out["snapshot"]
    assert snap["decisions"] == 3 and snap["chunks"] == 3 and snap["frontier_nodes"] == 10
    assert snap["history_goals_max"] > 0
    with pytest.raises(NcmError, match="train.bench.decisions"):
        bench_learn(compose(["planner=ncm", "train.bench.decisions=0"]))


# --------------------------------------------------------------------------- the bundled model


def test_bundled_model_is_the_default_and_fits_the_default_config(base_cfg):
    """`planner=ncm` loads ncm_default.pt; the training config shipped beside it has the same
    planner settings as conf/planner/ncm.yaml (the graph inputs a model must be used with)."""
    import yaml

    planner = make_planner(base_cfg.planner)
    assert ncm_io.DEFAULT_MODEL.is_file() and planner.actor.mgnn is not None
    models = ncm_io.DEFAULT_MODEL.parent
    trained = yaml.safe_load((models / "ncm_default.config.yaml").read_text())
    assert trained["planner"]["name"] == "ncm"
    for key in ("affinity", "history", "type_encoding", "hidden", "init_dims", "blocks", "heads", "edge_hidden",
                "dist_embed", "norm", "sinkhorn_iters", "sinkhorn_scale", "history_cell_m", "dist_scale_m",
                "dist_clip", "history_downsample", "history_fields_max", "plan_every", "replan_on_events"):
        assert trained["planner"][key] == base_cfg.planner[key], key
    for scene in trained["train"]["scenes"].split(";"):
        assert "shared" not in scene  # trained on procedural scenes only
    doc = (models / "ncm_default.md").read_text()
    for line in yaml.safe_load((models / "ncm_default.commands.yaml").read_text()):
        assert line["command"] in doc  # the doc names every command of the run


def test_bundled_model_runs_unbounded_and_decides_as_before(base_cfg):
    """The bundled model file predates planner.history_max_nodes: it loads with the unbounded
    history it was trained on, and on a snapshot with more history than a new model's cap it
    takes the decision the code before the cap took (figures from git commit 95d0a00)."""
    from ncm_cli.ncm.bench import bench_snapshot, snapshot_context

    assert "history_max_nodes" not in ncm_io.read_payload(ncm_io.DEFAULT_MODEL)["arch"]
    planner = make_planner(base_cfg.planner)
    assert planner.actor.arch.history_max_nodes == planner.settings.history_max_nodes == 0
    cfg = compose(["planner=ncm"])
    occ, frontiers, robots, history = bench_snapshot(cfg, "procedural:middle:0", 3, 40, 100, 0, 2.0)
    ctx = snapshot_context(occ, frontiers, robots, GeodesicSettings.from_cfg(cfg.geodesic), 0)
    graph, d_rf = build_graph(ctx, history, planner.settings)
    assert graph.sizes() == (3, 40, 148, 151)  # above the new models' cap of 64: nothing dropped
    idx, log_prob, _ = planner.decide(graph, np.random.default_rng(0), d_rf)
    assert idx.tolist() == [24, 19, 18] and log_prob == pytest.approx(-6.67755723, abs=1e-4)
    planner.reset(3)
    planner.history = history.copy()
    assert planner.plan(ctx).goals.tolist() == [[34, 49], [31, 41], [31, 37]]
    # The same file run with a cap is refused (a model runs on the graph it was trained on).
    with pytest.raises(NcmError, match="trained with planner.history_max_nodes=0, but the config has planner.history_max_nodes=64"):
        make_planner(planner_cfg(base_cfg, history_max_nodes=64))


def test_new_model_files_record_their_cap(base_cfg, tmp_path):
    model = actor(base_cfg)
    path = tmp_path / "m.pt"
    ncm_io.save_model(model, path)
    assert ncm_io.read_payload(path)["arch"]["history_max_nodes"] == base_cfg.planner.new_model_history_max_nodes
    loaded = make_planner(planner_cfg(base_cfg, checkpoint=str(path)))
    assert loaded.settings.history_max_nodes == model.arch.history_max_nodes
    with pytest.raises(NcmError, match="planner.history_max_nodes"):
        make_planner(planner_cfg(base_cfg, checkpoint=str(path), history_max_nodes=0))
    # A file saved before the key existed reads as unbounded.
    old = ncm_io.model_payload(model)
    del old["arch"]["history_max_nodes"]
    torch.save(old, tmp_path / "old.pt")
    assert make_planner(planner_cfg(base_cfg, checkpoint=str(tmp_path / "old.pt"))).settings.history_max_nodes == 0
    # A config stored before the key (a training resume) means unbounded; a new model's default
    # applies only while the key is null.
    stored = OmegaConf.create(OmegaConf.to_container(base_cfg.planner))
    del stored["history_max_nodes"]
    assert actor_from_cfg(stored).arch.history_max_nodes == 0
    assert actor_from_cfg(planner_cfg(base_cfg, new_model_history_max_nodes=8)).arch.history_max_nodes == 8
    with pytest.raises(NcmError, match="planner.history_max_nodes must be >= 0"):
        actor_from_cfg(planner_cfg(base_cfg, history_max_nodes=-1))


def test_bundled_model_completes_an_episode():
    from ncm_cli.episode import run_episode

    result = run_episode(compose(["sim=grid", "planner=ncm"]), "procedural:small:3", seed=0)
    assert result.done_reason == "complete" and result.coverage >= 0.95, result


def test_local_radius_limits_each_robots_choices_and_keeps_a_robot_with_none_near_going(base_cfg):
    occ = box_snapshot()
    nodes = [[5, 12], [20, 59], [35, 30]]  # node 0 is 1-2 m from robot 0; the others are 3-5 m from both
    robots = [[6, 10], [30, 50]]
    ctx = context(occ, nodes, robots, base_cfg)
    plain = GraphSettings.from_cfg(planner_cfg(base_cfg, history=False, history_max_nodes=0))
    local = GraphSettings.from_cfg(planner_cfg(base_cfg, history=False, history_max_nodes=0, local_radius_m=1.0))
    g_all, d_rf = build_graph(ctx, History(0.4), plain)
    g_near, _ = build_graph(ctx, History(0.4), local)
    assert g_all.reach_rf.all()
    assert d_rf[0, 0] <= 1.0 and (d_rf[1] > 1.0).all()
    # Robot 0 has a node within 1 m: only that one; robot 1 has none: all of its own stay.
    assert g_near.reach_rf.tolist() == [[True, False, False], [True, True, True]]
    np.testing.assert_array_equal(g_near.d_rf, g_all.d_rf)  # only the choices change, not the inputs
    planner = make_planner(planner_cfg(base_cfg, affinity="geodesic", local_radius_m=1.0))
    planner.reset(2)
    assert planner.plan(ctx).goals[0].tolist() == [5, 12]
    with pytest.raises(NcmError, match="local_radius_m"):
        GraphSettings.from_cfg(planner_cfg(base_cfg, local_radius_m=0))
