# The root config every ncm command composes. Override any key on the command line:
#   ncm eval --robots 9 sim=grid planner=coscan seed=3
defaults:
  - sim: pybullet
  - planner: coscan
  - robot: turtlebot
  - mapping: default
  - frontiers: default
  - controller: default
  - episode: default
  - log: default
  - train: default
  - gym: default
  - executor: process   # process | ray: where sweep episodes and training rollouts run
  - ablate: same_recipe # same_recipe | bundled: the models `ncm ablate` compares (conf/ablate/)
  - _self_

# One scene (procedural:<bin>:<seed>, a ROS map YAML, or a mesh) ...
scene: procedural:middle:0
# ... or a scene set for sweeps: a directory, a glob, a comma list, or procedural:<bins>:<seeds>
# (e.g. procedural:small,middle:0-4). `ncm eval` runs `scenes` unless `scene=` is given.
scenes: procedural:small,middle,large:0

# `ncm eval` with no planner= runs these: the bundled NeuralCoMapping model against CoScan.
eval:
  planners: [ncm, coscan]   # planner configs (conf/planner/<name>.yaml), in this order

robots: 3                   # team size (--robots)
seed: 0                     # first seed: start poses, noise and planners' streams (--seed)
episodes: 1                 # seeds per scene: a sweep runs seed .. seed + episodes - 1 (--episodes)
out: null          # run directory; default runs/<command>/<timestamp>
jobs: 1            # parallel worker processes for sweeps

scene_loading:              # turning a scene file into a grid: ROS maps, meshes, start poses
  wall_height: 2.5          # metres, for 2D maps that carry no height
  mesh_slice_low: 0.1       # metres above the floor: a mesh is cut between these heights
  mesh_slice_high: 0.45     # for the ground truth (default: robot height)
  mesh_resolution: 0.05     # metres per cell when slicing a mesh
  mesh_up_axis: z           # z | y: y-up meshes (glTF/GLB convention, pybullet's samurai_monastry.obj) are turned z-up
  mesh_floor_z: null        # floor height (after the up-axis turn); null: detect it (see ncm_cli/scene/mesh.py)
  mesh_floor_search_m: 0.3  # a floor is looked for this far above the mesh's lowest point ...
  mesh_floor_min_area_m2: 1.0    # ... as an up-facing horizontal surface at least this large
  mesh_floor_max_tilt_deg: 20.0  # faces tilted more than this from horizontal are not floor
  mesh_start_xy: null       # [x, y] inside the part of the mesh to explore; null: its largest free region
  mesh_pad_m: 0.5           # OUTSIDE margin kept around the explored region of a mesh
  mesh_cache_dir: null      # z-up, floor-at-0 OBJ copies for the simulator; null: ~/.cache/ncm/meshes
  unknown_is_solid: true    # map_server "unknown" pixels block the robots
  ros_occupied_thresh: 0.65 # map_server defaults, used when a map YAML leaves them out
  ros_free_thresh: 0.196    # ... both: the YAML keys occupied_thresh / free_thresh
  start_separation_m: null  # pairwise geodesic distance between start poses is below this; null: scale
                            # with the team (ncm_cli/scene/starts.py): max(start_separation_min_m,
                            # start_cluster_slack x the diameter of the team's bodies packed in a disc)
  start_separation_min_m: 3.0  # the paper's 3 m: teams of up to 17 robots start within it
  start_cluster_slack: 1.5  # walls, doors and furniture: a cluster needs this much more room than a disc
  start_clearance_m: 0.25   # free radius a start cell needs around the robot centre
  start_margin_m: 0.1       # gap between robot bodies at the start (centres >= 2 * radius + this)
  start_team_margin_m: 0.25 # the gap in teams of start_team_min_robots or more: centres 0.61 m apart, just
                            # outside a teammate's local-planner avoidance margin (0.51 m) plus a cell, so a
                            # large team does not start as one blocked knot (docs/design.md, "Large teams")
  start_team_min_robots: 20 # teams of at least this many robots use start_team_margin_m (0: never)
  start_attempts: 12        # start clusters tried before giving up on placing all robots

procedural:                 # built-in procedural buildings (ncm_cli/scene/procedural.py)
  furniture: true           # false: empty rooms (no desks, shelves, beds)
  resolution: 0.05          # metres per cell of the generated grid
  wall_thickness_m: 0.15    # interior and exterior walls
  door_width_m: 0.9         # door openings
  furniture_height_m: 0.75  # metres: the height of every piece of generated furniture
  # FREE area (m2) each size bin generates into. The paper's bins are Gibson small < 35, middle 35-70,
  # large > 70 and Matterport3D small < 100, middle 100-300, large > 300; the open ends are bounded here.
  bins:
    small: {family: gibson, min_m2: 15, max_m2: 35}          # Gibson small (< 35)
    middle: {family: gibson, min_m2: 35, max_m2: 70}         # Gibson middle
    large: {family: gibson, min_m2: 70, max_m2: 150}         # Gibson large (> 70)
    mp3d-small: {family: mp3d, min_m2: 40, max_m2: 100}      # Matterport3D small (< 100)
    mp3d-middle: {family: mp3d, min_m2: 100, max_m2: 300}    # Matterport3D middle
    mp3d-large: {family: mp3d, min_m2: 300, max_m2: 600}     # Matterport3D large (> 300)
  outside_margin_m: 0.5     # OUTSIDE band around the building's exterior wall
  aspect_max: 2.2           # longest / shortest side of the building footprint
  room_min_m: 2.4           # shortest room side
  room_max_m: 6.5           # rooms longer than this (times a random 0.7-1) are split
  room_max_area_m2: 30.0    # ... and so are larger ones (capped at footprint / 2.5 for small homes)
  corridor_width_m: [1.2, 1.8] # [min, max] metres, drawn per corridor
  corridor_min_region_m2: 60.0  # a region this large gets a corridor along its long axis
  corridor_depth_m: 9.0     # rooms deeper than this behind a corridor get a branch corridor
  door_margin_m: 0.1        # door frame to the nearest wall corner
  extra_door_prob: 0.15     # chance of a second door between neighbouring rooms (loops)
  cutout_prob: 0.5          # chance of an L-shaped footprint (a corner room left out)
  furniture_max_per_room: 3 # pieces of wall furniture per room, at most
  furniture_depth_m: [0.4, 0.8]   # wall furniture (desks, shelves, beds) sticks out this far
  furniture_length_m: [0.8, 2.0] # [min, max] metres along the wall
  furniture_door_clear_m: 1.0     # no furniture this close to a doorway
  furniture_gap_m: 0.5            # between two pieces of furniture
  furniture_clearance_m: 0.25     # a room must stay connected for a body of this radius

# `ncm generalize`: a model trained with one team size evaluated with others (the paper trains
# with 3 and reports 2-9). One `ncm eval` sweep per robot count, under <run dir>/robots-<n>/.
generalize:
  robots: [2, 3, 5, 7, 9]   # team sizes, one sweep each
  planners: [ncm, coscan]                         # overridden by planner=a,b
  scenes: procedural:mp3d-small,mp3d-middle:0-2   # used unless scenes= / scene= is given

# Figures that `ncm eval` / `generalize` / `ablate` / `train` write beside their tables
# (ncm_cli/experiments/plots.py).
plots:
  dpi: 100                  # pixels per inch of the PNGs (figures are sized in inches)
  band: [0, 100]            # spread drawn around each mean: these percentiles over episodes
                            # ([0, 100]: min-max; [25, 75]: the interquartile range)
  smooth_updates: 10        # training curve: trailing mean over this many updates beside the raw values
  colors:                   # one colour per planner label in every figure; other labels
    greedy: "#8c564b"       # (ncm-<variant>, custom labels) get a fixed one from their name
    voronoi: "#9467bd"
    mtsp: "#2ca02c"
    coscan: "#1f77b4"
    ncm: "#d62728"

bench:                      # `ncm bench`: speed measurements (ncm_cli/experiments/bench.py, ncm_cli/sim/bench.py)
  steps: 600              # steps per scene and backend (bench sim) / per episode run (bench episode)
  robots: 3                 # team size of bench sim / bench episode (--robots other than this: bench_team)
  # Scenes, relative to the working directory: the shared real maps of a checkout, plus a
  # built-in procedural one.
  sim_scenes: [../shared/scenes/ipa/lab_ipa.yaml, procedural:large:0]
  episode_scene: ../shared/scenes/ipa/lab_ipa.yaml # the scene of bench episode
  planners: [greedy, voronoi, mtsp, coscan] # planners whose whole loop bench episode times, one run each

geodesic:              # FMM distances used by the global planners
  inflate_m: 0.2       # obstacles grown by this much before marching (robot radius + slack)
  margin_m: 1.0        # the field covers the explored area plus this margin
  downsample: 2        # coarse cells per side for global planning (1 = map resolution)

# `ncm bench episode --robots N` (N other than bench.robots): a large team on the grid backend.
bench_team:
  scene: procedural:mp3d-large:9   # 595 m2 free: of mp3d-large seeds 0-39 the nearest to 630 m2 (`ncm scenes stats`)
  steps: 150                       # fixed steps per run (the start cluster and the spread-out phase both count)
  planners: [coscan, ncm]          # besides planner=..., each timed (plan_ms) and rated
