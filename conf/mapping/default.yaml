# Depth + pose -> one fused occupancy grid (explored / occupied).
cell_m: 0.1               # map resolution
max_depth_m: 3.2          # returns beyond this are dropped (authors' code: 32 cells)
obstacle_min_height_m: 0.05   # points between these heights above the floor are obstacles
obstacle_max_height_m: 0.53   # robot height + 8 cm
pixel_stride_rows: 2      # use every n-th image row / column (speed; 1 = every pixel)
pixel_stride_cols: 1      # every used column is also one free-space ray
ray_step_m: 0.05          # spacing of the samples along a free-space ray (half a cell)
free_stop_m: 0.05         # rays clear space only up to this short of an obstacle hit
hit_push_m: 0.02          # obstacle hits are moved this far along their ray (into the surface's cell)
clear_empty_rays: true    # a column with no hit in range clears up to max_depth_m (else: to its farthest floor point)
hit_evidence: 2           # per-cell evidence: + on a hit, - on a ray passing through, in [0, max];
miss_evidence: 1          #   occupied while > 0, so a new obstacle shows at once and a cell seen
max_evidence: 4           #   free again a few times (something that left) opens again
robot_bodies: ignore      # ignore: hits on other robots (shared poses) occlude but are not mapped; obstacle: map them like any point
robot_body_margin_m: 0.05 # a hit this close to another robot's surface counts as that robot
