"""The Active Neural SLAM global policy (Chaplot et al., ICLR 2020), for one robot or a team.

Network (the ANS release's ``Global_Policy``; sizes are ``planner.*`` keys):

- input (B, C, G, G) binary map channels (``ncm_cli.ans.obs``) and (B, K) orientation bins,
  K = 1 (ANS-DeCen: one robot per row) or the team size (ANS-Cen: one row for the team);
- MaxPool2d(2), then 3x3 convolutions ``channels`` (32-64-128-64-32) with ReLU, a MaxPool2d(2)
  after each of the first ``pooled_convs`` of them (the release: 3, i.e. the input side / 16 in
  all), Flatten;
- the orientation embeddings (``Embedding(orientation_bins, orientation_embed)``, one per robot
  of the row) concatenated, FC ``hidden`` + ReLU, FC ``hidden`` + ReLU;
- a critic head (FC -> 1) and the action head: a diagonal Gaussian over 2K numbers whose mean is a
  linear layer and whose log-std is a learnt parameter (the release's ``DiagGaussian``).

The action is the raw sample x; the goal of robot k is sigmoid(x[2k:2k+2]) scaled to its local
window (``ncm_cli.ans.obs.goal_cells``), and log-probabilities are taken on x, as in the release.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from ncm_cli.errors import NcmError

MODES = ("decen", "cen")


@dataclass(frozen=True)
class ANSArch:
    """Everything that fixes a model's weights and their meaning (stored in its files)."""

    mode: str  # decen: one robot per network row; cen: the whole team in one row
    robots: int  # robots per row: 1 for decen, the team size for cen
    size: int  # G: side of the input planes, cells
    cell_m: float  # the map resolution the planes were built at (G x cell_m = the local window)
    channels: tuple[int, ...]
    pooled_convs: int
    hidden: int
    orientation_bins: int
    orientation_embed: int
    mark_radius: int  # location marks are (2r + 1)^2 squares (ncm_cli.ans.obs)
    log_std_init: float

    @property
    def in_channels(self) -> int:
        return in_channels(self.mode, self.robots)

    @property
    def action_dim(self) -> int:
        return 2 * self.robots

    def validate(self) -> None:
        if self.mode not in MODES:
            raise NcmError(f"ANS mode {self.mode!r} is not valid; choose one of: {', '.join(MODES)}")
        if self.robots < 1 or (self.mode == "decen" and self.robots != 1):
            raise NcmError(f"an ANS-{self.mode} network has 1 robot per row for decen, >= 1 for cen; got {self.robots}")
        if not self.channels or min(self.channels) < 1:
            raise NcmError(f"planner.channels must be a non-empty list of positive widths, got {list(self.channels)}")
        if not 0 <= self.pooled_convs <= len(self.channels):
            raise NcmError(f"planner.pooled_convs must be in [0, {len(self.channels)}], got {self.pooled_convs}")
        if flat_side(self.size, self.pooled_convs) < 1:
            raise NcmError(
                f"a {self.size}-cell input is pooled away by {1 + self.pooled_convs} MaxPool2d(2) layers; "
                "raise planner.window_m or lower planner.pooled_convs"
            )
        if self.hidden < 1 or self.orientation_bins < 1 or self.orientation_embed < 1 or self.mark_radius < 0:
            raise NcmError("planner.hidden, orientation_bins, orientation_embed must be >= 1 and mark_radius >= 0")

    def to_dict(self) -> dict:
        out = asdict(self)
        out["channels"] = list(self.channels)
        return out

    @staticmethod
    def from_dict(d: dict) -> "ANSArch":
        arch = ANSArch(
            mode=str(d["mode"]), robots=int(d["robots"]), size=int(d["size"]), cell_m=float(d["cell_m"]),
            channels=tuple(int(c) for c in d["channels"]), pooled_convs=int(d["pooled_convs"]),
            hidden=int(d["hidden"]), orientation_bins=int(d["orientation_bins"]),
            orientation_embed=int(d["orientation_embed"]), mark_radius=int(d["mark_radius"]),
            log_std_init=float(d["log_std_init"]),
        )
        arch.validate()
        return arch


def in_channels(mode: str, robots: int) -> int:
    """decen: 4 local + 4 global planes; cen: 4 local planes per robot + the global obstacle and
    explored planes + each robot's location and trajectory planes (``ncm_cli.ans.obs``)."""
    return 8 if mode == "decen" else 4 * robots + 2 + 2 * robots


def flat_side(size: int, pooled_convs: int) -> int:
    side = int(size)
    for _ in range(1 + int(pooled_convs)):
        side //= 2
    return side


class ANSNet(nn.Module):
    def __init__(self, arch: ANSArch):
        super().__init__()
        arch.validate()
        self.arch = arch
        layers: list[nn.Module] = [nn.MaxPool2d(2)]
        c_in = arch.in_channels
        for i, c in enumerate(arch.channels):
            layers += [nn.Conv2d(c_in, c, 3, stride=1, padding=1), nn.ReLU()]
            if i < arch.pooled_convs:
                layers.append(nn.MaxPool2d(2))
            c_in = c
        layers.append(nn.Flatten())
        self.main = nn.Sequential(*layers)
        side = flat_side(arch.size, arch.pooled_convs)
        self.orientation_emb = nn.Embedding(arch.orientation_bins, arch.orientation_embed)
        self.linear1 = nn.Linear(c_in * side * side + arch.robots * arch.orientation_embed, arch.hidden)
        self.linear2 = nn.Linear(arch.hidden, arch.hidden)
        self.critic_linear = nn.Linear(arch.hidden, 1)
        self.mean = nn.Linear(arch.hidden, arch.action_dim)
        self.log_std = nn.Parameter(torch.full((arch.action_dim,), float(arch.log_std_init)))

    def forward(self, planes: torch.Tensor, orientation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``planes`` (B, C, G, G) float, ``orientation`` (B, K) int64 bins -> (mean (B, 2K), value (B,))."""
        x = self.main(planes)
        emb = self.orientation_emb(orientation).flatten(1)
        x = torch.relu(self.linear1(torch.cat([x, emb], dim=1)))
        x = torch.relu(self.linear2(x))
        return self.mean(x), self.critic_linear(x).squeeze(-1)

    def log_prob_entropy(self, mean: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per row: the diagonal Gaussian's log-density of the raw ``action`` and its entropy."""
        log_std = self.log_std.expand_as(mean)
        z = (action - mean) * torch.exp(-log_std)
        logp = (-0.5 * z * z - log_std - 0.5 * math.log(2.0 * math.pi)).sum(-1)
        entropy = (0.5 + 0.5 * math.log(2.0 * math.pi) + log_std).sum(-1)
        return logp, entropy

    def act(self, planes: np.ndarray, orientation: np.ndarray, rng: np.random.Generator | None
            ) -> tuple[np.ndarray, float, float]:
        """(raw action (B, 2K) float32, its joint log-prob (sum over rows), mean value over rows).

        ``rng`` None: the Gaussian's mean (deterministic evaluation); otherwise a sample whose
        noise comes from ``rng``, so that an episode seed fixes every decision. The log-prob is
        computed in float32 on the float32 action, as PPO re-evaluates it later."""
        with torch.inference_mode():
            mean, value = self(torch.from_numpy(planes).float(), torch.from_numpy(orientation).long())
            if rng is None:
                action = mean
            else:
                noise = torch.from_numpy(rng.standard_normal(tuple(mean.shape)).astype(np.float32))
                action = mean + torch.exp(self.log_std) * noise
            logp, _ = self.log_prob_entropy(mean, action)
        return action.numpy().copy(), float(logp.sum()), float(value.mean())
