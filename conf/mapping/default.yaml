# Depth + pose -> one fused occupancy grid (explored / occupied).
cell_m: 0.1               # [float > 0] map resolution
max_depth_m: 3.2          # [float > 0] returns beyond this are dropped (authors' code: 32 cells)
obstacle_min_height_m: 0.05   # [float >= 0] points between these heights above the floor are obstacles
obstacle_max_height_m: 0.53   # [float > 0] robot height + 8 cm
pixel_stride_rows: 2      # [int >= 1] use every n-th image row / column (speed; 1 = every pixel)
pixel_stride_cols: 1      # [int >= 1] every used column is also one free-space ray
ray_step_m: 0.05          # [float > 0] spacing of the samples along a free-space ray (half a cell)
free_stop_m: 0.05         # [float >= 0] rays clear space only up to this short of an obstacle hit
hit_push_m: 0.02          # [float >= 0] obstacle hits are moved this far along their ray (into the surface's cell)
clear_empty_rays: true    # [bool] a column with no hit in range clears up to max_depth_m (else: to its farthest floor point)
hit_evidence: 2           # [1 <= int <= 127] per-cell evidence: + on a hit, - on a ray passing through, in [0, max];
miss_evidence: 1          # [1 <= int <= 127] occupied while > 0, so a new obstacle shows at once and a cell seen
max_evidence: 4           # [1 <= int <= 127] free again a few times (something that left) opens again
robot_bodies: ignore      # [ignore | obstacle] ignore: hits on other robots (shared poses) occlude but are not mapped; obstacle: map them like any point
robot_body_margin_m: 0.05 # [float >= 0] a hit this close to another robot's surface counts as that robot
