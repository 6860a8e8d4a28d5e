# CoScan-Oracle: a privileged teacher that sees the ground truth (ncm_cli/planners/coscan_oracle.py).
# Not a deployable planner: its clusters split the unexplored ground-truth area. Use it as
# `ncm train train.warmstart=coscan_oracle`, or in `ncm eval` as a reference that knows the building.
defaults:
  - coscan
  - _self_

name: coscan_oracle       # [str] the planner's name (planner=coscan_oracle); its label unless `label` is set
label: coscan-oracle      # [str | null] tables and log files (a label may not hold "_")
oracle_sample_m: 0.5      # [float > 0] the unexplored ground truth is clustered on a lattice of this spacing
oracle_downsample: 2      # [int >= 1] map cells per side of the ground-truth distance grid (2 = 20 cm, the planning grid; 3 leaks through thin walls)
oracle_node_weight: 4.0      # [float >= 1] each frontier node weighs as much as this many area samples (at least 1) in the clustering
