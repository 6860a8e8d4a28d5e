"""Episode metrics that a mean of steps hides: stalls and goal switching.

A livelocked planner still ends its episode (a robot eventually keeps a goal long enough), so
its steps only raise a mean; these two numbers show it in every row of ``episodes.csv``:

- ``longest_stall``: the longest stretch of steps over which coverage gains less than a threshold
  (``episode.stall_gain_pt`` points). A long drive to the last frontier is a stall of this kind
  too, so a few hundred to about 1,200 steps on a large map are normal.
- ``goal_switches`` (counted in the loop): robots per plan whose goal moved although they had
  not reached it and it was still a frontier.
"""

from __future__ import annotations

import numpy as np


def longest_stall(coverage: np.ndarray, gain: float, steps: np.ndarray | None = None) -> int:
    """The most steps between two points of the curve that lie less than ``gain`` apart in
    coverage (the running maximum, so a cell lost to noise and seen again gains nothing).

    ``coverage``: coverage (fraction) after each step, or at the steps given in ``steps``
    (increasing; an episode log's metrics messages). The episode's last step counts, so an
    episode that ends in a stall shows it."""
    curve = np.maximum.accumulate(np.asarray(coverage, dtype=np.float64).reshape(-1))
    if len(curve) < 2:
        return 0
    at = np.arange(1, len(curve) + 1) if steps is None else np.asarray(steps, dtype=np.int64).reshape(-1)
    # For each end j, the first start i whose coverage is within ``gain`` of curve[j].
    first = np.searchsorted(curve, curve - gain, side="right")
    return int(np.max(at - at[first]))
