"""NeuralCoMapping (Ye et al., CVPR 2022): the learned global planner.

- ``graph``: robot / frontier / history nodes and geodesic edges from a planning snapshot,
  padded batches.
- ``model``: the multiplex GNN, the Sinkhorn layer with a dustbin, the policy (``Actor``).
- ``io``: model files and checkpoints (atomic save, one-line errors on load).
- ``planner``: ``planner=ncm`` and the training session rollout workers record through.
- ``bench``: ``ncm bench plan``.

Importing this package does not import torch; its modules do.
"""
