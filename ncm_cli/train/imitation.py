"""Warm start for PPO: DAgger from a teacher planner (``ncm train train.warmstart=coscan``).

PPO samples are dear here (a whole episode per dozen decisions), while a teacher planner can
label every decision for the price of one plan. So before the first PPO update the actor learns
to imitate the teacher (Ross et al., "A reduction of imitation learning to no-regret online
learning", AISTATS 2011, in its simplest form):

1. Each iteration runs ``warmstart_episodes`` episodes on freshly drawn training scenes, in
   pairs on the same scene and seed: one driven by the teacher, one by the current student
   (the actor's deterministic choice, as ``ncm eval`` runs it). At every plan of both, the
   teacher plans on the same ``PlanningContext`` and its goals become the labels of the
   student's graph. The student-driven half is what makes it DAgger rather than plain
   behaviour cloning: the student is taught on the states its own mistakes lead to.
2. The actor is trained ``warmstart_epochs`` passes over the last ``warmstart_buffer``
   iterations' decisions, to maximise the log-probability of each robot's teacher goal in its
   Sinkhorn row (the same row PPO samples from). The privileged critic regresses the
   discounted returns of the same episodes, so PPO starts with a value function that already
   knows the reward's scale.
3. ``warmstart.csv`` records per iteration the teacher's and the student's mean steps and
   coverage on the same scenes, the label loss and how often the student's choice agreed with
   the teacher's. The student's steps against the teacher's is the curve to watch.

A checkpoint is saved after every iteration, with the iteration count, so ``resume=`` goes on
with the next one; ``warmstart_state.pt`` beside it holds the decision buffer and the imitation
optimizer, so that the resumed run fits what the uninterrupted one would have.

Teachers: any planner of ``conf/planner`` with its config group (``coscan``, ``greedy``,
``voronoi``, ``mtsp``, or ``custom`` with ``train.warmstart_planner.target``), and the privileged
``coscan_oracle``, which plans with the ground truth (the wrapper below is as privileged as its
teacher, so the loop hands the truth through; the student's graph never holds it). Its goals must be
frontier nodes of the context (every built-in classical planner's are); a goal that is not, or
that the robot cannot reach in the student's graph, is left unlabelled.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, fields

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from ncm_cli import stop
from ncm_cli.errors import NcmError
from ncm_cli.ncm.graph import GraphInput, build_graph, collate
from ncm_cli.ncm.model import Actor
from ncm_cli.ncm.planner import NeuralCoMappingPlanner, hold_goal_order
from ncm_cli.planners.base import GlobalPlanner, PlanningContext
from ncm_cli.planners.classical import ClassicalPlanner
from ncm_cli.train.batching import chunks, graph_cost, padded_actions
from ncm_cli.train.critic import Critic
from ncm_cli.train.ppo import cycle_discounts

WARMSTART_FILE = "warmstart.csv"
WARMSTART_COLUMNS = [
    "iteration", "episodes", "decisions", "buffer_decisions", "label_loss", "agreement", "v_loss",
    "teacher_steps_mean", "student_steps_mean", "student_vs_teacher", "teacher_coverage_mean",
    "student_coverage_mean", "student_complete_frac", "rollout_s", "update_s", "wall_s",
]


def node_indices(nodes: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(N,) index of each goal among ``nodes``; -1 for no goal or a goal that is not a node."""
    out = np.full(len(goals), -1, dtype=np.int64)
    if len(nodes) == 0:
        return out
    lookup = {tuple(cell): j for j, cell in enumerate(np.asarray(nodes, dtype=np.int64).tolist())}
    for i, goal in enumerate(np.asarray(goals, dtype=np.int64).tolist()):
        if goal[0] >= 0:
            out[i] = lookup.get(tuple(goal), -1)
    return out


class TeacherLabelledPlanner(ClassicalPlanner):
    """The student's graph at every plan, labelled with the teacher's goals; the teacher or the
    student drives. The history sets get the goals actually driven to, as in ``planner=ncm``."""

    name = "ncm-warmstart"

    def __init__(self, cfg_planner: DictConfig, actor: Actor, teacher: GlobalPlanner, teacher_drives: bool):
        super().__init__(cfg_planner)
        self.student = NeuralCoMappingPlanner(cfg_planner, actor=actor)
        if self.student.sample:
            raise NcmError("train.warmstart runs the student deterministically; drop planner.sample=true")
        self.teacher = teacher
        self.privileged = bool(getattr(teacher, "privileged", False))  # the loop passes the truth on to it
        self.teacher_drives = teacher_drives
        self.graphs: list[GraphInput] = []
        self.labels: list[np.ndarray] = []
        self.steps: list[int] = []
        self.agreed = 0
        self.labelled = 0

    def reset(self, n_robots: int) -> None:
        super().reset(n_robots)
        self.student.reset(n_robots)
        self.teacher.reset(n_robots)

    def assign(self, ctx: PlanningContext) -> np.ndarray:
        student = self.student
        graph, d_rf = build_graph(ctx, student.history, student.settings)
        label = node_indices(ctx.frontiers.nodes, self.teacher.plan(ctx).goals)
        label[(label >= 0) & ~graph.reach_rf[np.arange(len(label)), np.maximum(label, 0)]] = -1
        mine, _, _ = student.decide(graph, ctx.rng, d_rf)
        if student.hold_goal_order:
            mine = hold_goal_order(ctx.frontiers.nodes, mine, ctx.previous.goals)
        labelled = label >= 0
        self.agreed += int((mine[labelled] == label[labelled]).sum())
        self.labelled += int(labelled.sum())
        self.graphs.append(graph)
        self.labels.append(label)
        self.steps.append(int(ctx.step))
        idx = label if self.teacher_drives else mine
        res = ctx.map.geometry.resolution
        student.history.add_robots(ctx.robot_cells, res)
        student.history.add_goals(ctx.frontiers.nodes[idx[idx >= 0]], res)
        return idx

    def needs_replan(self, events) -> bool:
        # The driver's triggers: a teacher-driven episode is the teacher's own episode, and a
        # student-driven one replans as planner=ncm does (this class has its planner config).
        return self.teacher.needs_replan(events) if self.teacher_drives else super().needs_replan(events)


@dataclass
class LabelledEpisode:
    scene: str
    seed: int
    teacher_drives: bool
    graphs: list[GraphInput]
    labels: list[np.ndarray]
    maps: np.ndarray
    scalars: np.ndarray
    rewards: np.ndarray
    final_map: np.ndarray
    final_scalars: np.ndarray
    terminal: bool
    agreed: int
    labelled: int
    result: dict
    wall_s: float
    cycle_steps: np.ndarray | None = None  # (K,) steps from each decision to the next (the last: to the end)


def labelled_episode(cfg_container: dict, actor_payload: dict, teacher_container: dict, scene: str, seed: int,
                     teacher_drives: bool) -> LabelledEpisode:
    """One episode (worker process or in-process) with its decisions labelled by the teacher."""
    from ncm_cli.episode import Episode, cycle_rewards
    from ncm_cli.planners import make_planner
    from ncm_cli.train.rollout import RolloutObserver, actor_for

    t0 = time.perf_counter()
    cfg = OmegaConf.create(cfg_container)
    tcfg = cfg.train
    planner = TeacherLabelledPlanner(
        cfg.planner, actor_for(actor_payload), make_planner(OmegaConf.create(teacher_container)), teacher_drives
    )
    observer = RolloutObserver(int(tcfg.critic_size))
    result = Episode(cfg, scene, int(seed), observer, planner=planner).run()
    if planner.steps != observer.steps:
        raise RuntimeError(f"labelled decisions ({len(planner.steps)}) and the loop's plans ({len(observer.steps)}) disagree")
    rewards = cycle_rewards(
        observer.steps, observer.coverage_at, int(result.steps), observer.coverage,
        observer.area_m2, float(tcfg.reward_step), float(tcfg.reward_area),
    )
    final_map, final_scalars = observer.final
    size = int(tcfg.critic_size)
    k = len(planner.graphs)
    return LabelledEpisode(
        scene=scene, seed=int(seed), teacher_drives=teacher_drives, graphs=planner.graphs, labels=planner.labels,
        maps=np.stack(observer.maps) if k else np.zeros((0, final_map.shape[0], size, size), np.uint8),
        scalars=np.stack(observer.scalars) if k else np.zeros((0, final_scalars.shape[0]), np.float32),
        rewards=rewards, final_map=final_map, final_scalars=final_scalars,
        terminal=result.done_reason == "complete", agreed=planner.agreed, labelled=planner.labelled,
        result=result.row(), wall_s=time.perf_counter() - t0,
        cycle_steps=observer.cycle_steps(int(result.steps)),
    )


@dataclass
class Buffer:
    """The decisions of the last few iterations, with their labels and value targets."""

    graphs: list[GraphInput]
    labels: list[np.ndarray]
    maps: list[np.ndarray]
    scalars: list[np.ndarray]
    returns: list[np.ndarray]
    sizes: list[int]  # decisions per iteration, oldest first

    @staticmethod
    def empty() -> "Buffer":
        return Buffer([], [], [], [], [], [])

    def __len__(self) -> int:
        return len(self.graphs)

    def add(self, episodes: list[LabelledEpisode], critic: Critic, gamma: float, keep: int,
            gamma_steps: float | None = None) -> None:
        added = 0
        for ep in episodes:
            if not ep.graphs:
                continue
            self.graphs += ep.graphs
            self.labels += ep.labels
            self.maps.append(ep.maps)
            self.scalars.append(ep.scalars)
            self.returns.append(discounted_returns(ep, critic, gamma, gamma_steps))
            added += len(ep.graphs)
        self.sizes.append(added)
        while len(self.sizes) > keep:
            drop = self.sizes.pop(0)
            del self.graphs[:drop], self.labels[:drop]
            self._drop_arrays(drop)

    def _drop_arrays(self, drop: int) -> None:
        maps = np.concatenate(self.maps)[drop:]
        scalars = np.concatenate(self.scalars)[drop:]
        returns = np.concatenate(self.returns)[drop:]
        self.maps, self.scalars, self.returns = [maps], [scalars], [returns]

    def tensors(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return (torch.from_numpy(np.concatenate(self.maps)), torch.from_numpy(np.concatenate(self.scalars)),
                torch.from_numpy(np.concatenate(self.returns)).float())

    def payload(self) -> dict:
        """Tensors only (``torch.load(weights_only=True)`` reads them back): each graph field and
        the labels as one flat tensor with a row of shape per decision."""
        out: dict = {"sizes": torch.tensor(self.sizes, dtype=torch.int64)}
        for name in GRAPH_FIELDS:
            arrays = [getattr(g, name) for g in self.graphs]
            out[name] = _flat(arrays)
        out["labels"] = _flat(self.labels)
        if self.graphs:
            maps, scalars, returns = (np.concatenate(a) for a in (self.maps, self.scalars, self.returns))
        else:
            maps, scalars, returns = np.zeros((0,), np.uint8), np.zeros((0,), np.float32), np.zeros((0,))
        out.update(maps=torch.from_numpy(maps), scalars=torch.from_numpy(scalars), returns=torch.from_numpy(returns))
        return out

    @staticmethod
    def from_payload(data: dict) -> "Buffer":
        n = int(data["sizes"].sum())
        columns = {name: _unflat(data[name]) for name in GRAPH_FIELDS}
        labels = _unflat(data["labels"])
        if any(len(column) != n for column in columns.values()) or len(labels) != n:
            raise ValueError("the buffer's parts disagree on its number of decisions")
        graphs = [GraphInput(**{name: columns[name][i] for name in GRAPH_FIELDS}) for i in range(n)]
        buffer = Buffer(graphs, labels, [], [], [], [int(v) for v in data["sizes"]])
        if n:
            buffer.maps, buffer.scalars, buffer.returns = ([data[k].numpy()] for k in ("maps", "scalars", "returns"))
            if any(len(part[0]) != n for part in (buffer.maps, buffer.scalars, buffer.returns)):
                raise ValueError("the buffer's parts disagree on its number of decisions")
        return buffer


GRAPH_FIELDS = tuple(f.name for f in fields(GraphInput))


def _flat(arrays: list[np.ndarray]) -> dict:
    """Arrays of one dtype and rank as {"data": all their values in one row, "shapes": (n, rank)}."""
    if not arrays:
        return {"data": torch.zeros(0), "shapes": torch.zeros((0, 0), dtype=torch.int64)}
    if len({a.dtype for a in arrays}) > 1:  # concatenate would widen them, and the round trip would not be exact
        raise ValueError(f"a buffer field mixes dtypes {sorted({str(a.dtype) for a in arrays})}")
    return {"data": torch.from_numpy(np.concatenate([np.ascontiguousarray(a).ravel() for a in arrays])),
            "shapes": torch.tensor([a.shape for a in arrays], dtype=torch.int64)}


def _unflat(flat: dict) -> list[np.ndarray]:
    data, shapes = flat["data"].numpy(), flat["shapes"].numpy()
    ends = np.cumsum([int(np.prod(shape)) for shape in shapes]).tolist()
    if (ends[-1] if ends else 0) != len(data):
        raise ValueError("a buffer field's values do not fill its shapes")
    starts = [0] + ends[:-1]
    # Copies, not views: the buffer drops its oldest decisions iteration by iteration, and a view
    # would keep the whole loaded block alive until the last of them goes.
    return [data[a:b].reshape(tuple(int(v) for v in shape)).copy() for a, b, shape in zip(starts, ends, shapes)]


WARMSTART_STATE_FILE = "warmstart_state.pt"


def save_warmstart_state(run_dir, iteration: int, buffer: Buffer, optimizer: torch.optim.Optimizer,
                         teacher: str) -> None:
    """What DAgger carries from one iteration to the next besides the weights: the decision
    buffer and the imitation optimizer. Without them a resumed warm start would fit the next
    iteration's decisions alone, from fresh Adam moments, which is not the run it continues
    (and, measured, a worse one: the model card's candidates 5, 6 and 8)."""
    from pathlib import Path

    from ncm_cli.ncm.io import atomic_torch_save

    atomic_torch_save({"iteration": int(iteration), "teacher": str(teacher), "buffer": buffer.payload(),
                       "optimizer": optimizer.state_dict()}, Path(run_dir) / WARMSTART_STATE_FILE)


def load_warmstart_state(run_dir, iteration: int, teacher: str, optimizer: torch.optim.Optimizer
                         ) -> tuple[Buffer | None, str]:
    """(the buffer saved after ``iteration``, "") with ``optimizer`` restored, or (None, why not):
    the file missing, unreadable, from another iteration (a stop between the checkpoint and this
    file) or labelled by another teacher (``train.warmstart`` changed on resume)."""
    from pathlib import Path

    path = Path(run_dir) / WARMSTART_STATE_FILE
    if not path.is_file():
        return None, f"{path} is missing (a run from before it was saved, or a checkout without it)"
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
        if int(state["iteration"]) != int(iteration):
            return None, f"{path} holds iteration {int(state['iteration'])}, the checkpoint {iteration}"
        if str(state["teacher"]) != str(teacher):
            return None, f"{path} was labelled by {state['teacher']}, the run now imitates {teacher}"
        buffer = Buffer.from_payload(state["buffer"])
        kept = [{k: group[k] for k in ("lr", "eps")} for group in optimizer.param_groups]
        optimizer.load_state_dict(state["optimizer"])
        for group, settings in zip(optimizer.param_groups, kept):  # values given on resume win, as for PPO
            group.update(settings)
    except Exception as exc:  # whatever a damaged file raises (torch.load's unpickler, a wrong layout)
        return None, f"{path} could not be read ({type(exc).__name__}: {exc})"
    return buffer, ""


def discounted_returns(ep: LabelledEpisode, critic: Critic, gamma: float, gamma_steps: float | None = None
                       ) -> np.ndarray:
    """Each decision's discounted return; a truncated episode is bootstrapped with the critic.
    ``gamma_steps``: gamma applies per this many steps of each cycle, as in the PPO update."""
    discounts, _ = cycle_discounts(gamma, 1.0, ep.cycle_steps, gamma_steps)
    if ep.terminal:
        tail = 0.0
    else:
        with torch.no_grad():
            tail = float(critic(torch.from_numpy(ep.final_map[None]), torch.from_numpy(ep.final_scalars[None]))[0])
    out = np.zeros(len(ep.rewards), dtype=np.float64)
    running = tail
    for t in range(len(ep.rewards) - 1, -1, -1):
        running = ep.rewards[t] + discounts[t] * running
        out[t] = running
    return out


def label_losses(actor: Actor, graphs: list[GraphInput], labels: list[np.ndarray], idx: np.ndarray
                 ) -> tuple[torch.Tensor, torch.Tensor, int]:
    """(summed negative log-likelihood of the labels, summed agreements of the row argmax, labels)."""
    device = actor.dustbin.device
    batch = collate([graphs[i] for i in idx]).to(device)
    target = padded_actions([labels[i] for i in idx]).to(device)
    logp = actor.row_log_probs(batch)
    labelled = target >= 0
    chosen = logp.gather(2, target.clamp(min=0)[..., None]).squeeze(-1)
    nll = -(chosen * labelled).sum()
    agree = ((logp.argmax(dim=2) == target) & labelled).sum()
    return nll, agree, int(labelled.sum())


def fit(actor: Actor, critic: Critic, optimizer: torch.optim.Optimizer, buffer: Buffer, t: DictConfig,
        rng: np.random.Generator) -> dict:
    """``warmstart_epochs`` passes of mini-batches over the buffer: label NLL for the actor,
    squared return error for the critic (the PPO value coefficient weighs it)."""
    n = len(buffer)
    if n == 0:
        return {"label_loss": float("nan"), "v_loss": float("nan")}
    heads, edge_hidden = actor.arch.heads, actor.arch.edge_hidden
    costs = np.array([graph_cost(g, heads, edge_hidden) for g in buffer.graphs], dtype=np.int64)
    maps, scalars, returns = buffer.tensors()
    per_batch = max(1, int(t.warmstart_minibatch))
    params = [p for group in optimizer.param_groups for p in group["params"]]
    nll_sum, labels_sum, v_sum, v_n = 0.0, 0, 0.0, 0
    actor.train()
    critic.train()
    try:
        for _ in range(int(t.warmstart_epochs)):
            for mb in np.array_split(rng.permutation(n), max(1, -(-n // per_batch))):
                stop.raise_if_requested()  # a SIGTERM swallowed inside torch still stops the fit
                optimizer.zero_grad(set_to_none=True)
                labelled = sum(int((buffer.labels[i] >= 0).sum()) for i in mb)
                for chunk in chunks(mb, costs, int(t.chunk_elements)):
                    nll, _, count = label_losses(actor, buffer.graphs, buffer.labels, chunk)
                    (nll / max(1, labelled)).backward()
                    nll_sum += float(nll.detach())
                    labels_sum += count
                sel = torch.from_numpy(mb)
                v_loss = 0.5 * ((critic(maps[sel], scalars[sel]) - returns[sel]) ** 2)
                (float(t.vf_coef) * v_loss.mean()).backward()
                v_sum += float(v_loss.detach().sum())
                v_n += len(mb)
                torch.nn.utils.clip_grad_norm_(params, float(t.max_grad_norm))
                optimizer.step()
    finally:
        actor.eval()
        critic.eval()
    return {"label_loss": nll_sum / max(1, labels_sum), "v_loss": v_sum / max(1, v_n)}


def teacher_config(cfg: DictConfig) -> dict:
    """The teacher's composed ``planner`` group (``train.warmstart`` names it; overrides under
    ``train.warmstart_planner``), as a plain container for the workers."""
    from ncm_cli.config import compose
    from ncm_cli.planners import make_planner

    name = str(cfg.train.warmstart)
    if name == "ncm":
        raise NcmError("train.warmstart=ncm: the teacher must be another planner (coscan, greedy, voronoi, mtsp, custom)")
    extra = cfg.train.get("warmstart_planner")
    items = OmegaConf.to_container(extra).items() if OmegaConf.is_config(extra) else (extra or {}).items()
    overrides = [f"planner={name}"] + [f"planner.{k}={v}" for k, v in items]
    teacher = compose(overrides).planner
    make_planner(teacher)  # fail here, in one line, not in a worker
    return OmegaConf.to_container(teacher, resolve=True)


def check_warmstart(t: DictConfig) -> None:
    if t.get("warmstart") is None:
        return
    for key in ("warmstart_iterations", "warmstart_episodes", "warmstart_epochs", "warmstart_buffer", "warmstart_minibatch"):
        if int(t[key]) < 1:
            raise NcmError(f"train.{key} must be >= 1, got {t[key]}")
    if int(t.warmstart_episodes) % 2:
        raise NcmError(f"train.warmstart_episodes={t.warmstart_episodes} must be even: teacher and student run in pairs")
    if not float(t.warmstart_lr) > 0:
        raise NcmError(f"train.warmstart_lr must be > 0, got {t.warmstart_lr}")
