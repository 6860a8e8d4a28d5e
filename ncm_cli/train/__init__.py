"""PPO training of the learned planners (``ncm train``): NeuralCoMapping, ANS-Cen, ANS-DeCen.

- ``policy``: what the trainer needs of a learned planner (the interface all three implement).
- ``rollout``: whole episodes in worker processes, the planner sampling and recording.
- ``critic``: the privileged map CNN (sees ground truth; the actor never does).
- ``ppo``: GAE + the clipped PPO update.
- ``checkpoint``: atomic checkpoints, resume.
- ``trainer``: the loop, progress display, metrics.csv; ``train_cli`` is the CLI entry.
"""


def train_cli(*args, **kwargs):
    from ncm_cli.train.trainer import train_cli as run

    return run(*args, **kwargs)
