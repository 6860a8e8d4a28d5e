"""``planner=ncm``: NeuralCoMapping's global planner behind the common planner interface.

Per planning cycle: build the graph of the snapshot (robots, frontier nodes, history robots and
goals), run the actor (mGNN + Sinkhorn) once, then

- ``sample: false`` (evaluation default): the most probable one-to-one assignment, i.e. the
  Hungarian solution maximising the summed log Sinkhorn output, when there are at least as many
  frontier nodes as robots; otherwise every robot takes its row's argmax. Robots never get a node
  they cannot reach.
- ``sample: true``: each robot samples a node from its Sinkhorn row (renormalised over the
  nodes it can reach), with ``ctx.rng``; two robots may pick the same node (the authors' PPO
  action, log-prob = sum over robots).

Afterwards the robots' cells and the chosen goals join the history (de-duplicated on 40 cm
cells, kept until ``reset``); the graph gets at most ``history_max_nodes`` of each set
(``History.cells``), the cap the model was trained with.

Training: inside ``with training_session(actor) as session:`` every NeuralCoMappingPlanner built
(e.g. by ``run_episode`` in a rollout worker) uses that in-memory actor instead of a checkpoint,
always samples, and appends a ``Decision`` (graph, action, log-prob) per plan to
``session.decisions``, so PPO can re-evaluate the exact inputs later.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
import torch
from omegaconf import DictConfig
from scipy.optimize import linear_sum_assignment

from ncm_cli.errors import NcmError
from ncm_cli.ncm.graph import GraphInput, GraphSettings, History, build_graph, collate
from ncm_cli.ncm.io import load_actor, resolve_model_path
from ncm_cli.ncm.model import Actor, Arch
from ncm_cli.planners.base import PlanningContext
from ncm_cli.planners.training import SessionSlot
from ncm_cli.planners.classical import ClassicalPlanner


GRAPH_INPUT_FIELDS = {f.name for f in fields(Arch)} & {f.name for f in fields(GraphSettings)}


@dataclass
class Decision:
    step: int
    graph: GraphInput
    action: np.ndarray  # (Nr,) node index per robot, -1 = none
    log_prob: float


_SESSIONS = SessionSlot()


def training_session(actor: Actor):
    """Planners built inside the block use ``actor``, sample, and record their decisions."""
    return _SESSIONS.open(actor)


def new_model_arch(cfg: DictConfig) -> Arch:
    """The architecture of a model built from ``cfg`` (``ncm train``): ``history_max_nodes`` null
    means ``new_model_history_max_nodes``, so that new models learn on the bounded graph while
    the config keeps running loaded models (the bundled one: unbounded) with their own value."""
    arch = Arch.from_cfg(cfg)
    if arch.history_max_nodes is None:
        cap = int(cfg.get("new_model_history_max_nodes", 0))
        if cap < 0:
            raise NcmError(f"planner.new_model_history_max_nodes must be >= 0 (0: no cap), got {cap}")
        arch = replace(arch, history_max_nodes=cap)
    return arch


def actor_from_cfg(cfg: DictConfig) -> Actor:
    """A fresh (untrained) actor of the configured architecture."""
    return Actor(new_model_arch(cfg), int(cfg.sinkhorn_iters), float(cfg.dustbin_init))


def sample_rows(row_probs: np.ndarray, reach: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One node per robot from its categorical row (inverse CDF on ``rng``); -1 without any."""
    out = np.full(len(row_probs), -1, dtype=np.int64)
    for i, (p, ok) in enumerate(zip(row_probs, reach)):
        p = np.where(ok, p, 0.0)
        if not p.sum() > 0:
            continue
        cdf = np.cumsum(p)
        # The first index whose CDF exceeds the draw has p > 0, so it is reachable.
        j = int(np.searchsorted(cdf, rng.random() * cdf[-1], side="right"))
        out[i] = min(j, int(np.flatnonzero(p > 0)[-1]))
    return out


def deterministic_assignment(log_p: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """Hungarian on the log Sinkhorn output when nodes >= robots, else row argmax; reachable only."""
    n, m = log_p.shape
    out = np.full(n, -1, dtype=np.int64)
    robots = np.flatnonzero(reach.any(axis=1))
    if len(robots) == 0:
        return out
    score = np.where(reach, log_p, -np.inf)
    if m >= len(robots):
        finite = score[robots]
        floor = float(finite[np.isfinite(finite)].min()) if np.isfinite(finite).any() else 0.0
        # An unreachable pair costs more than any assignment made of reachable ones.
        big = (abs(floor) + 1.0) * (len(robots) + 1)
        cost = np.where(np.isfinite(finite), -finite, big)
        rows, cols = linear_sum_assignment(cost)
        for r, c in zip(rows, cols):
            out[robots[r]] = c if reach[robots[r], c] else -1
    for i in robots[out[robots] < 0]:
        out[i] = int(np.argmax(score[i]))
    return out


def hold_goal_order(nodes: np.ndarray, idx: np.ndarray, previous_goals: np.ndarray) -> np.ndarray:
    """``idx`` (node per robot), unless it only reorders the robots' previous goals among them:
    then the node indices that keep every robot on its previous goal."""
    previous_goals = np.asarray(previous_goals, dtype=np.int64).reshape(-1, 2)
    if len(previous_goals) != len(idx) or (idx < 0).any() or (previous_goals[:, 0] < 0).any():
        return idx
    new_goals = nodes[idx]
    if (new_goals == previous_goals).all() or sorted(map(tuple, new_goals)) != sorted(map(tuple, previous_goals)):
        return idx
    node_of = {tuple(cell): j for j, cell in zip(idx.tolist(), new_goals.tolist())}
    return np.array([node_of[tuple(cell)] for cell in previous_goals.tolist()], dtype=np.int64)


class NeuralCoMappingPlanner(ClassicalPlanner):
    name = "ncm"

    def __init__(self, cfg: DictConfig, actor: Actor | None = None):
        """``actor``: use this one (e.g. untrained, for benchmarks) instead of ``cfg.checkpoint``."""
        super().__init__(cfg)
        self.settings = GraphSettings.from_cfg(cfg)
        self.sample = bool(cfg.sample)
        # Run configs stored before the key existed (training resumes) mean 0: the network alone.
        self.distance_tiebreak = float(cfg.get("distance_tiebreak", 0.0))
        if self.distance_tiebreak < 0:
            raise NcmError(f"planner.distance_tiebreak must be >= 0, got {self.distance_tiebreak}")
        self.hold_goal_order = bool(cfg.get("hold_goal_order", True))  # as conf/planner/ncm.yaml
        threads = int(cfg.threads)
        if threads > 0 and torch.get_num_threads() != threads:
            torch.set_num_threads(threads)
        self.session = _SESSIONS.current
        if self.session is not None:
            self.actor = self.session.policy
            self.sample = True
        elif actor is not None:
            self.actor = actor
        else:
            wanted = Arch.from_cfg(cfg)
            if wanted.affinity == "geodesic":
                self.actor = actor_from_cfg(cfg)  # nothing learnt: no checkpoint needed
            else:
                self.actor = load_actor(
                    resolve_model_path(cfg.checkpoint), wanted, int(cfg.sinkhorn_iters), float(cfg.dustbin_init)
                )
        self.actor.eval()
        if self.settings.history_max_nodes is None:  # null: the graph the model was trained on
            self.settings = replace(self.settings, history_max_nodes=self.actor.arch.history_max_nodes)
        # An actor handed in (training, benchmarks) skips the checkpoint's arch check, so the graph
        # inputs it was built for (the fields both records share) are checked here.
        for key in sorted(GRAPH_INPUT_FIELDS):
            theirs, mine = getattr(self.actor.arch, key), getattr(self.settings, key)
            if theirs != mine:
                raise NcmError(f"the actor was built with planner.{key}={theirs}, but the config has planner.{key}={mine}")
        self.history = History(self.settings.history_cell_m)
        self.last_log_assignment = np.zeros((0, 0))

    def reset(self, n_robots: int) -> None:
        super().reset(n_robots)
        self.history.reset()

    def assign(self, ctx: PlanningContext) -> np.ndarray:
        graph, d_rf = build_graph(ctx, self.history, self.settings)
        idx, log_prob, log_p = self.decide(graph, ctx.rng, d_rf)
        if self.hold_goal_order and not self.sample:
            idx = hold_goal_order(ctx.frontiers.nodes, idx, ctx.previous.goals)
        self.last_log_assignment = log_p
        if self.session is not None:
            self.session.decisions.append(Decision(int(ctx.step), graph, idx.copy(), log_prob))
        res = ctx.map.geometry.resolution
        self.history.add_robots(ctx.robot_cells, res)
        self.history.add_goals(ctx.frontiers.nodes[idx[idx >= 0]], res)
        return idx

    def decide(self, graph: GraphInput, rng: np.random.Generator, d_rf: np.ndarray | None = None
               ) -> tuple[np.ndarray, float, np.ndarray]:
        """(node index per robot, joint log-prob of that action, (Nr, Nf) log Sinkhorn output).

        ``d_rf``: (Nr, Nf) robot-frontier geodesic metres, for ``planner.distance_tiebreak``."""
        with torch.inference_mode():
            batch = collate([graph])
            log_p = self.actor.log_assignment(batch)
            row_logp = self.actor.row_log_probs(batch, log_p)[0].double().numpy()
        reach = graph.reach_rf
        if self.sample:
            idx = sample_rows(np.exp(row_logp), reach, rng)
        else:
            score = log_p[0].double().numpy()
            if self.distance_tiebreak > 0 and d_rf is not None:
                # Unreachable pairs are masked by ``reach``; keep their (infinite) distance out of the sum.
                metres = np.where(reach, np.asarray(d_rf, dtype=np.float64), 0.0)
                score = score - self.distance_tiebreak * metres / self.settings.dist_scale_m
            idx = deterministic_assignment(score, reach)
        acting = idx >= 0
        log_prob = float(row_logp[np.flatnonzero(acting), idx[acting]].sum())
        return idx, log_prob, log_p[0].numpy()
