"""What ``ncm train`` needs of an ANS network (the trainer's policy interface,
``ncm_cli.train.policy``): build or load it, run a rollout episode that records its decisions,
and re-evaluate recorded decisions for PPO.

A decision is one plan of the loop: (B, C, G, G) planes, B = N rows for ANS-DeCen (one per robot,
shared weights) or 1 for ANS-Cen. Its log-prob and entropy are summed over rows and action
dimensions (the joint action of the team, as for NeuralCoMapping); its value is the mean of its
rows' critic heads (ANS-DeCen: each robot's estimate of the team's return from its own map).
The network's own critic head is the critic (the release's actor-critic), so the trainer's
privileged map critic is not used for these policies.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig

from ncm_cli.ans.io import model_payload, net_from_payload, save_model
from ncm_cli.ans.model import ANSArch, ANSNet
from ncm_cli.ans.planner import Decision, new_arch, training_session
from ncm_cli.errors import NcmError, first_line

KINDS = {"ans_decen": "decen", "ans_cen": "cen"}
_WORKER_NET: tuple | None = None  # one network per worker process, rebuilt when the architecture changes


class ANSPolicy:
    own_critic = True

    def __init__(self, kind: str, net: ANSNet):
        self.kind = kind
        self.net = net

    # ------------------------------------------------------------------ building
    @staticmethod
    def new(cfg: DictConfig) -> "ANSPolicy":
        """A fresh network for ``cfg`` (team size ``robots``, the map's ``mapping.cell_m``)."""
        kind = str(cfg.planner.name)
        return ANSPolicy(kind, ANSNet(new_arch(cfg.planner, KINDS[kind], int(cfg.robots), float(cfg.mapping.cell_m))))

    @staticmethod
    def from_payload(payload: dict, path: Path, cfg: DictConfig) -> "ANSPolicy":
        """``train.init`` / resume: the network of ``payload``, checked against the run's config."""
        kind = str(cfg.planner.name)
        net = net_from_payload(payload, path, kind)
        if net.arch.mode == "cen" and net.arch.robots != int(cfg.robots):
            raise NcmError(f"checkpoint {path} is an ANS-Cen model for {net.arch.robots} robots; this run has robots={cfg.robots}")
        if abs(net.arch.cell_m - float(cfg.mapping.cell_m)) > 1e-9:
            raise NcmError(f"checkpoint {path} was built for {net.arch.cell_m} m cells; this run has mapping.cell_m={cfg.mapping.cell_m}")
        return ANSPolicy(kind, net)

    @staticmethod
    def for_worker(payload: dict) -> "ANSPolicy":
        """A rollout worker's policy: ``payload`` with its weights as ``torch.save`` bytes
        (``ncm_cli.train.rollout.weights_as_bytes``); the network is rebuilt only when the
        architecture changes."""
        global _WORKER_NET
        key = (payload["policy"], payload["arch"])
        if _WORKER_NET is None or _WORKER_NET[0] != key:
            _WORKER_NET = (key, ANSNet(ANSArch.from_dict(payload["arch"])))
        net = _WORKER_NET[1]
        net.load_state_dict(torch.load(io.BytesIO(payload["actor"]), map_location="cpu", weights_only=True))
        return ANSPolicy(str(payload["policy"]), net.eval())

    @property
    def module(self) -> ANSNet:
        return self.net

    def load_state(self, payload: dict, path: Path) -> None:
        """Resume: the checkpoint's weights, after checking they are this network's."""
        if payload.get("policy") != self.kind or payload.get("arch") != self.arch_record():
            raise NcmError(f"checkpoint {path} does not match its own config's {self.kind} architecture")
        try:
            self.net.load_state_dict(payload["actor"])
        except (RuntimeError, KeyError, TypeError) as exc:
            raise NcmError(f"checkpoint {path} does not fit the {self.kind} network: {first_line(exc)}") from None

    def arch_record(self) -> dict:
        return self.net.arch.to_dict()

    def payload(self) -> dict:
        return model_payload(self.kind, self.net)

    def save_model(self, path: Path) -> None:
        save_model(self.kind, self.net, path)

    # ------------------------------------------------------------------ rollouts
    def rollout(self, cfg: DictConfig, scene: str, seed: int, observer) -> tuple:
        """One sampled episode: (EpisodeResult, decisions, the end state's planes for the bootstrap)."""
        from ncm_cli.episode import Episode

        with training_session(self.net) as session:
            episode = Episode(cfg, scene, int(seed), observer)
            episode.run()
            final = episode.planner.final_observation(episode.occ, episode.obs.poses, episode.robot_maps)
        return episode.result, session.decisions, final

    # ------------------------------------------------------------------ learning
    def cost(self, decision: Decision) -> int:
        """Activations of one decision, roughly: rows x channels x G x G."""
        rows, channels, size = decision.planes.shape[0], decision.planes.shape[1], decision.size
        return int(rows * channels * size * size)

    def _forward(self, decisions: list[Decision], device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        planes = torch.from_numpy(np.concatenate([d.unpacked() for d in decisions])).to(device).float()
        orientation = torch.from_numpy(np.concatenate([d.orientation for d in decisions])).to(device).long()
        owner = torch.from_numpy(np.repeat(np.arange(len(decisions)), [len(d.planes) for d in decisions])).to(device)
        mean, value = self.net(planes, orientation)
        return mean, value, owner, torch.bincount(owner, minlength=len(decisions)).float()

    def evaluate(self, decisions: list[Decision], device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(joint log-prob (D,), joint entropy (D,), value (D,)) of recorded decisions, with grad."""
        mean, value, owner, rows = self._forward(decisions, device)
        action = torch.from_numpy(np.concatenate([d.action for d in decisions])).to(device).float()
        logp, entropy = self.net.log_prob_entropy(mean, action)
        d = len(decisions)
        zeros = torch.zeros(d, device=mean.device, dtype=mean.dtype)
        return (zeros.index_add(0, owner, logp), zeros.index_add(0, owner, entropy),
                zeros.index_add(0, owner, value) / rows)

    def values(self, decisions: list[Decision], chunk: int = 32) -> np.ndarray:
        """(D,) float64 values, no grad, in chunks of decisions (the batch holds thousands)."""
        out = []
        with torch.no_grad():
            for i in range(0, len(decisions), chunk):
                part = decisions[i : i + chunk]
                _, value, owner, rows = self._forward(part, "cpu")
                out.append((torch.zeros(len(part)).index_add(0, owner, value) / rows).double().numpy())
        return np.concatenate(out) if out else np.zeros(0)
