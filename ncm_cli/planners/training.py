"""In-memory training policies for learned planners (NeuralCoMapping, ANS).

A rollout worker runs whole episodes with ``run_episode``, which builds its planner from the
config; the planner must then use the policy being trained instead of a checkpoint, sample, and
record its decisions. ``SessionSlot.open(policy)`` sets that up for the planners of one family:
every planner built inside the block finds the session with ``slot.current`` and appends to
``session.decisions``.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import Any


@dataclass
class TrainingSession:
    policy: Any  # the family's network (an Actor, an ANSNet)
    decisions: list = field(default_factory=list)


class SessionSlot:
    """The one session of a planner family that is open now (None outside any)."""

    def __init__(self) -> None:
        self.current: TrainingSession | None = None

    @contextlib.contextmanager
    def open(self, policy: Any):
        previous = self.current
        self.current = TrainingSession(policy)
        try:
            yield self.current
        finally:
            self.current = previous
