"""Rollouts: whole episodes with the learned planner sampling and recording.

A worker gets the current policy weights and runs one episode with ``Policy.rollout``
(``ncm_cli.train.policy``): inside its training session the planner the episode builds uses those
weights, samples, and records each decision (NeuralCoMapping: graph, action and log-prob; ANS:
input planes, raw action and log-prob). It returns an ``EpisodeRollout``: per decision the
policy's record, the critic's observation and the reward of the planning cycle it started,

    r_k = reward_step * (steps in the cycle) + reward_area * (new ground-truth open m2 in it),

one decision per planning cycle. The observer rebuilds the ground-truth open mask exactly as the
loop does (``ground_truth_open`` from the start poses, resampled to the map grid), so that its
coverage equals the loop's and the critic can see the ground truth.
"""

from __future__ import annotations

import io
import os
import time
from dataclasses import dataclass

import numpy as np
import torch
from omegaconf import OmegaConf

from ncm_cli.episode import cycle_rewards
from ncm_cli.ncm.model import Actor, Arch
from ncm_cli.train.critic import critic_obs
from ncm_cli.train.policy import NCMPolicy, Policy


@dataclass
class EpisodeRollout:
    scene: str
    seed: int
    records: list  # the policy's decision records (NeuralCoMapping: graph + (Nr,) action, -1 = no goal)
    log_probs: np.ndarray  # (K,) float64, at sampling time
    maps: np.ndarray  # (K, C, S, S) uint8 critic maps at each decision
    scalars: np.ndarray  # (K, F) float32
    rewards: np.ndarray  # (K,) float64
    final_map: np.ndarray  # (C, S, S): the state after the last cycle (bootstrap when truncated)
    final_scalars: np.ndarray
    terminal: bool  # the map was completed (no bootstrap)
    result: dict  # EpisodeResult.row()
    wall_s: float
    final_record: object | None = None  # a policy with its own critic: the end state, for the bootstrap
    cycle_steps: np.ndarray | None = None  # (K,) steps from each decision to the next (the last: to the end)

    @property
    def decisions(self) -> int:
        return len(self.records)


class RolloutObserver:
    """EpisodeObserver hooks: the map, poses and coverage at every decision and at the end."""

    def __init__(self, size: int):
        self.size = size
        self.steps: list[int] = []
        self.coverage_at: list[float] = []
        self.maps: list[np.ndarray] = []
        self.scalars: list[np.ndarray] = []

    def _cells(self, poses: np.ndarray) -> np.ndarray:
        return self.geometry.world_to_cell(np.asarray(poses)[:, :2])

    def on_reset(self, scene, cfg, obs, occ) -> None:
        from ncm_cli.episode import resample_mask
        from ncm_cli.scene import ground_truth_open

        self.geometry = occ.geometry
        self.truth = resample_mask(ground_truth_open(scene, obs.poses), scene.geometry, occ.geometry)
        self.truth_cells = max(1, int(self.truth.sum()))
        self.area_m2 = self.truth_cells * occ.geometry.resolution**2
        self._scratch = np.empty(self.truth.shape, dtype=bool)
        self._snapshot(occ, obs.poses)

    def _snapshot(self, occ, poses) -> None:
        # The loop hands over a new map each step (the mapper copies), so the coverage can wait
        # until a decision or the end asks for it: counted once a cycle instead of every step.
        self.occ, self.poses = occ, poses

    def _coverage(self) -> float:
        return self.occ.open_cells(within=self.truth, out=self._scratch) / self.truth_cells

    def on_step(self, step, obs, occ, waypoints, metrics) -> None:
        self._snapshot(occ, obs.poses)

    def on_plan(self, step, frontiers, assignment) -> None:
        maps, scalars = critic_obs(self.occ, self.truth, self._cells(self.poses), self.size)
        self.steps.append(int(step))
        self.coverage_at.append(self._coverage())
        self.maps.append(maps)
        self.scalars.append(scalars)

    def cycle_steps(self, final_step: int) -> np.ndarray:
        """(K,) steps from each decision to the next, the last one to ``final_step``."""
        return np.diff(np.array([*self.steps, int(final_step)], dtype=np.int64))

    def on_end(self, result, occ, frontiers) -> None:
        self._snapshot(occ, self.poses)
        self.coverage = self._coverage()
        self.final = critic_obs(occ, self.truth, self._cells(self.poses), self.size)


# One actor per worker process, rebuilt only when the architecture changes.
_WORKER_ACTOR: tuple[dict, Actor] | None = None


def _worker_init() -> None:
    torch.set_num_threads(1)


def weights_as_bytes(payload: dict) -> dict:
    """``payload`` with its actor weights as ``torch.save`` bytes, the one form ``actor_for``
    reads. Tensors pickled as they are travel to a worker process as shared-memory file
    descriptors that it fetches from a server thread in this process; a worker killed mid-fetch
    (out of memory) makes that thread print a traceback over the one-line error."""
    buffer = io.BytesIO()
    torch.save(payload["actor"], buffer)
    return {**payload, "actor": buffer.getvalue()}


def actor_for(payload: dict) -> Actor:
    """The worker's actor with ``payload``'s weights (``weights_as_bytes`` form)."""
    global _WORKER_ACTOR
    if _WORKER_ACTOR is None or _WORKER_ACTOR[0] != payload["arch"]:
        actor = Actor(Arch.from_dict(payload["arch"]), payload["sinkhorn_iters"], 0.0)
        _WORKER_ACTOR = (payload["arch"], actor)
    actor = _WORKER_ACTOR[1]
    actor.load_state_dict(torch.load(io.BytesIO(payload["actor"]), map_location="cpu", weights_only=True))
    actor.eval()
    return actor


def policy_for_worker(payload: dict) -> Policy:
    """A rollout worker's policy with ``payload``'s weights (bytes, see ``weights_as_bytes``)."""
    kind = payload.get("policy", "ncm")
    if kind == "ncm":
        return NCMPolicy(actor_for(payload))
    from ncm_cli.ans.policy import ANSPolicy

    return ANSPolicy.for_worker(payload)


def rollout_episode(cfg_container: dict, actor_payload: dict, scene: str, seed: int) -> EpisodeRollout:
    """One whole episode with the sampling policy (runs in a worker process or in-process)."""
    t0 = time.perf_counter()
    cfg = OmegaConf.create(cfg_container)
    tcfg = cfg.train
    policy = policy_for_worker(actor_payload)
    observer = RolloutObserver(int(tcfg.critic_size))
    result, decisions, final_record = policy.rollout(cfg, scene, int(seed), observer)
    if len(decisions) != len(observer.steps) or any(d.step != s for d, s in zip(decisions, observer.steps)):
        raise RuntimeError(
            f"planner decisions ({len(decisions)}) and the loop's on_plan calls ({len(observer.steps)}) disagree"
        )
    rewards = cycle_rewards(
        observer.steps, observer.coverage_at, int(result.steps), observer.coverage,
        observer.area_m2, float(tcfg.reward_step), float(tcfg.reward_area),
    )
    k = len(decisions)
    size = int(tcfg.critic_size)
    final_map, final_scalars = observer.final
    return EpisodeRollout(
        scene=scene,
        seed=int(seed),
        records=list(decisions),
        log_probs=np.array([d.log_prob for d in decisions], dtype=np.float64),
        maps=np.stack(observer.maps) if k else np.zeros((0, final_map.shape[0], size, size), np.uint8),
        scalars=np.stack(observer.scalars) if k else np.zeros((0, final_scalars.shape[0]), np.float32),
        rewards=rewards,
        final_map=final_map,
        final_scalars=final_scalars,
        terminal=result.done_reason == "complete",
        result=result.row(),
        wall_s=time.perf_counter() - t0,
        final_record=final_record,
        cycle_steps=observer.cycle_steps(int(result.steps)),
    )


class RolloutPool:
    """``workers`` episodes at once, kept for the whole run, on ``executor`` (``cfg.executor``;
    None: processes): spawned processes or Ray tasks (ncm_cli/experiments/executors.py), one
    thread each; 1 process = in-process."""

    def __init__(self, workers: int, executor=None):
        from ncm_cli.experiments.executors import open_executor

        self.workers = max(1, int(workers))
        settings = executor if executor is not None else {"name": "process"}
        self._pool = None
        if self.workers > 1 or str(settings.get("name")) != "process":
            self._pool = open_executor(settings, self.workers, initializer=_worker_init)

    def run(self, cfg_container: dict, actor_payload: dict, jobs: list[tuple[str, int]], on_done=None) -> list[EpisodeRollout]:
        """Episodes for ``jobs`` [(scene, seed)], in job order; ``on_done(rollout)`` as each ends."""
        actor_payload = weights_as_bytes(actor_payload)
        return self.map(rollout_episode, [(cfg_container, actor_payload, s, seed) for s, seed in jobs], on_done)

    def map(self, fn, arg_tuples: list[tuple], on_done=None) -> list:
        """``fn(*args)`` for each tuple on the workers, results in order; ``on_done(result)`` as
        each ends. ``fn`` must be a module-level function (the workers import it)."""
        if self._pool is None:
            threads = torch.get_num_threads()
            out = []
            try:
                torch.set_num_threads(1)
                for args in arg_tuples:
                    out.append(fn(*args))
                    if on_done is not None:
                        on_done(out[-1])
            finally:
                torch.set_num_threads(threads)
            return out
        results: list = [None] * len(arg_tuples)
        for index, result in self._pool.imap_unordered(fn, arg_tuples):
            results[index] = result
            if on_done is not None:
                on_done(result)
        return results

    def close(self, now: bool = False) -> None:
        """Shut the workers down; ``now`` (an interrupt): end running episodes instead of waiting."""
        if self._pool is not None:
            self._pool.close(now=now)
            self._pool = None


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)
