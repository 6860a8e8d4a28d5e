# Frontier cells (open cells next to unknown) and their pooled nodes.
node_m: 0.4               # [float > 0] frontier cells are max-pooled into nodes of this size
obstacle_clearance_cells: 2   # [int >= 0] frontier cells this close to obstacles are dropped
