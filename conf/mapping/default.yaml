# Depth + pose -> one fused occupancy grid (explored / occupied).
cell_m: 0.1               # map resolution
max_depth_m: 3.2          # returns beyond this are dropped (authors' code: 32 cells)
obstacle_min_height_m: 0.05   # points between these heights above the floor are obstacles
obstacle_max_height_m: 0.53   # robot height + 8 cm
