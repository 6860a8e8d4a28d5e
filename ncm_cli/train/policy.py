"""The trainer's policy interface: what ``ncm train`` needs of a learned planner.

PPO, the rollout workers and the checkpoints never touch a network directly; they hold a
policy (``NCMPolicy`` for NeuralCoMapping's mGNN actor, ``ncm_cli.ans.policy.ANSPolicy`` for
ANS-Cen / ANS-DeCen) and use only these members:

- ``kind``: the planner it drives (``planner.name``; its files record it as ``policy``);
- ``module``: the torch module PPO trains (``train.device`` moves it for the update);
- ``own_critic``: True when ``evaluate`` returns values too (a network with a critic head);
  False when the privileged map critic (``critic.py``) gives them;
- ``payload()``: its model file's dict (workers receive it, ``model.pt`` holds it);
  ``save_model(path)``; ``arch_record()``: the architecture a checkpoint stores;
  ``load_state(payload, path)``: weights from a checkpoint, its architecture checked;
- ``rollout(cfg, scene, seed, observer)``: one sampled episode -> (EpisodeResult, decision
  records, the end state's record or None); a record has ``step`` and ``log_prob``;
- ``evaluate(records, device)``: (joint log-probs, entropies, values or None), with grad;
- ``values(records)``: own-critic values without grad, for GAE; ``cost(record)``: a size, to
  cut mini-batches into chunks of bounded memory.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np
import torch
from omegaconf import DictConfig

from ncm_cli.errors import NcmError

LEARNED = ("ncm", "ans_cen", "ans_decen")  # planner.name values that ncm train trains


class Policy(Protocol):
    kind: str
    own_critic: bool

    @property
    def module(self) -> torch.nn.Module: ...
    def payload(self) -> dict: ...
    def save_model(self, path: Path) -> None: ...
    def arch_record(self) -> dict: ...
    def load_state(self, payload: dict, path: Path) -> None: ...
    def rollout(self, cfg: DictConfig, scene: str, seed: int, observer) -> tuple: ...
    def evaluate(self, records: list, device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]: ...
    def values(self, records: list) -> np.ndarray: ...
    def cost(self, record) -> int: ...


class NCMPolicy:
    """NeuralCoMapping's actor (mGNN + Sinkhorn); its values come from the privileged critic."""

    kind = "ncm"
    own_critic = False

    def __init__(self, actor):
        self.actor = actor

    @property
    def module(self):
        return self.actor

    def payload(self) -> dict:
        from ncm_cli.ncm.io import model_payload

        return model_payload(self.actor)

    def save_model(self, path: Path) -> None:
        from ncm_cli.ncm.io import save_model

        save_model(self.actor, path)

    def arch_record(self) -> dict:
        return self.actor.arch.to_dict()

    def load_state(self, payload: dict, path: Path) -> None:
        from ncm_cli.ncm.io import load_actor_state
        from ncm_cli.ncm.model import Arch

        try:
            saved = Arch.from_dict(payload["arch"])
        except (TypeError, KeyError, ValueError):
            raise NcmError(f"checkpoint {path} has an incompatible architecture record") from None
        if saved != self.actor.arch:
            raise NcmError(f"checkpoint {path} does not match its own config's architecture")
        load_actor_state(self.actor, payload["actor"], path)

    def rollout(self, cfg: DictConfig, scene: str, seed: int, observer) -> tuple:
        from ncm_cli.episode import run_episode
        from ncm_cli.ncm.planner import training_session

        with training_session(self.actor) as session:
            result = run_episode(cfg, scene, int(seed), observer)
        return result, session.decisions, None

    def evaluate(self, records: list, device) -> tuple[torch.Tensor, torch.Tensor, None]:
        from ncm_cli.ncm.graph import collate
        from ncm_cli.train.batching import padded_actions

        batch = collate([r.graph for r in records]).to(device)
        log_prob, entropy = self.actor.evaluate(batch, padded_actions([r.action for r in records]).to(device))
        return log_prob, entropy, None

    def values(self, records: list) -> np.ndarray:
        raise RuntimeError("NeuralCoMapping's values come from the privileged critic")

    def cost(self, record) -> int:
        from ncm_cli.train.batching import graph_cost

        return graph_cost(record.graph, self.actor.arch.heads, self.actor.arch.edge_hidden)


def as_policy(policy_or_actor) -> Policy:
    """A policy as it is; a bare NeuralCoMapping ``Actor`` (the functions' older callers) wrapped."""
    from ncm_cli.ncm.model import Actor

    return NCMPolicy(policy_or_actor) if isinstance(policy_or_actor, Actor) else policy_or_actor


def new_policy(cfg: DictConfig) -> Policy:
    """A fresh (untrained) policy for the composed training config."""
    if cfg.planner.name == "ncm":
        from ncm_cli.ncm.planner import actor_from_cfg

        return NCMPolicy(actor_from_cfg(cfg.planner))
    from ncm_cli.ans.policy import ANSPolicy

    return ANSPolicy.new(cfg)


def policy_from_payload(payload: dict, path: Path, cfg: DictConfig) -> Policy:
    """``train.init``: the policy of a model file or checkpoint, checked against ``cfg``."""
    if cfg.planner.name == "ncm":
        from ncm_cli.ncm.io import actor_from_payload
        from ncm_cli.ncm.model import Arch

        if payload.get("policy", "ncm") != "ncm":
            raise NcmError(f"train.init={path} holds a {payload['policy']} model, not an ncm one")
        pc = cfg.planner
        return NCMPolicy(actor_from_payload(payload, path, Arch.from_cfg(pc), int(pc.sinkhorn_iters), float(pc.dustbin_init)))
    from ncm_cli.ans.policy import ANSPolicy

    return ANSPolicy.from_payload(payload, path, cfg)
