"""The privileged critic: a small CNN over the map at a fixed size, ground truth included.

Only the critic sees ground truth (the actor sees the graph of the fused map): the value of a
snapshot is mostly "how much is left to explore", which the ground-truth open area answers
directly (the authors' critic also sees the ground-truth explorable map). Channels, each
pooled from the fused map padded to a square and area-averaged to ``size`` x ``size``:

0. explored, 1. occupied, 2. ground-truth open (the area coverage is measured against),
3. robots (max-pooled, so that a robot is never averaged away).

Scalars: ground-truth area / 100 m2, unexplored ground-truth area / 100 m2, map side / 20 m,
since the pooled image alone does not say how big the scene is.
"""

from __future__ import annotations

import numpy as np
import torch
from omegaconf import DictConfig
from torch import nn

from ncm_cli.types import OccupancyMap

CHANNELS = 4
SCALARS = 3


def critic_obs(occ: OccupancyMap, truth: np.ndarray, robot_cells: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """(uint8 (CHANNELS, size, size) maps scaled to 0-255, float32 (SCALARS,) scalars)."""
    h, w = occ.explored.shape
    side = max(h, w)
    planes = np.zeros((CHANNELS, side, side), dtype=np.float32)
    planes[0, :h, :w] = occ.explored
    planes[1, :h, :w] = occ.occupied
    planes[2, :h, :w] = truth
    robots = np.asarray(robot_cells, dtype=np.int64).reshape(-1, 2)
    ok = (robots[:, 0] >= 0) & (robots[:, 0] < h) & (robots[:, 1] >= 0) & (robots[:, 1] < w)
    planes[3, robots[ok, 0], robots[ok, 1]] = 1.0
    t = torch.from_numpy(planes)[None]
    pooled = nn.functional.adaptive_avg_pool2d(t[:, :3], size)
    robots_pooled = nn.functional.adaptive_max_pool2d(t[:, 3:], size)
    maps = torch.cat([pooled, robots_pooled], dim=1)[0].numpy()
    res2 = occ.geometry.resolution**2
    truth_m2 = float(truth.sum()) * res2
    left_m2 = float((truth & ~occ.open).sum()) * res2
    scalars = np.array([truth_m2 / 100.0, left_m2 / 100.0, side * occ.geometry.resolution / 20.0], dtype=np.float32)
    return np.round(maps * 255.0).astype(np.uint8), scalars


class Critic(nn.Module):
    def __init__(self, size: int, channels: list[int], hidden: int):
        super().__init__()
        layers: list[nn.Module] = []
        c_in = CHANNELS
        side = size
        for i, c in enumerate(channels):
            k = 5 if i == 0 else 3
            layers += [nn.Conv2d(c_in, c, k, stride=2, padding=k // 2), nn.ReLU()]
            c_in = c
            side = (side + 1) // 2
        self.conv = nn.Sequential(*layers, nn.Flatten())
        self.head = nn.Sequential(nn.Linear(c_in * side * side + SCALARS, hidden), nn.ReLU(), nn.Linear(hidden, 1))
        self.size = size

    @staticmethod
    def from_cfg(tcfg: DictConfig) -> "Critic":
        return Critic(int(tcfg.critic_size), [int(c) for c in tcfg.critic_channels], int(tcfg.critic_hidden))

    def forward(self, maps: torch.Tensor, scalars: torch.Tensor) -> torch.Tensor:
        """``maps`` (B, C, S, S) uint8 or float in 0-255, ``scalars`` (B, F) -> values (B,)."""
        x = self.conv(maps.float() / 255.0)
        return self.head(torch.cat([x, scalars.float()], dim=1)).squeeze(-1)
