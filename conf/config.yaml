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
scene: procedural:middle:0  # [str]
# ... or a scene set for sweeps: a directory, a glob, a comma list, or procedural:<bins>:<seeds>
# (e.g. procedural:small,middle:0-4). `ncm eval` runs `scenes` unless `scene=` is given.
scenes: procedural:small,middle,large:0  # [str | null]

# `ncm eval` with no planner= runs these: the bundled NeuralCoMapping model against CoScan.
eval:
  planners: [ncm, coscan]   # [list[str, len >= 1]] planner configs (conf/planner/<name>.yaml), in this order

robots: 3                   # [int >= 1] team size (--robots)
seed: 0                     # [int >= 0] first seed: start poses, noise and planners' streams (--seed)
episodes: 1                 # [int >= 1] seeds per scene: a sweep runs seed .. seed + episodes - 1 (--episodes)
out: null          # [str | null] run directory; default runs/<command>/<timestamp>
jobs: 1            # [int >= 1] parallel worker processes for sweeps

scene_loading:              # turning a scene file into a grid: ROS maps, meshes, start poses
  wall_height: 2.5          # [float > 0] metres, for 2D maps that carry no height
  mesh_slice_low: 0.1       # [float >= 0] metres above the floor: a mesh is cut between these heights
  mesh_slice_high: 0.45     # [float > 0] for the ground truth (default: robot height)
  mesh_resolution: 0.05     # [float > 0] metres per cell when slicing a mesh
  mesh_up_axis: z           # [z | y] y-up meshes (glTF/GLB convention, pybullet's samurai_monastry.obj) are turned z-up
  mesh_floor_z: null        # [float | null] floor height (after the up-axis turn); null: detect it (see ncm_cli/scene/mesh.py)
  mesh_floor_search_m: 0.3  # [float >= 0] a floor is looked for this far above the mesh's lowest point ...
  mesh_floor_min_area_m2: 1.0    # [float >= 0] ... as an up-facing horizontal surface at least this large
  mesh_floor_max_tilt_deg: 20.0  # [0 <= float <= 90] faces tilted more than this from horizontal are not floor
  mesh_start_xy: null       # [list[float, len 2] | null] [x, y] inside the part of the mesh to explore; null: its largest free region
  mesh_pad_m: 0.5           # [float >= 0] OUTSIDE margin kept around the explored region of a mesh
  mesh_cache_dir: null      # [str | null] z-up, floor-at-0 OBJ copies for the simulator; null: ~/.cache/ncm/meshes
  unknown_is_solid: true    # [bool] map_server "unknown" pixels block the robots
  ros_occupied_thresh: 0.65 # [0 <= float <= 1] map_server defaults, used when a map YAML leaves them out
  ros_free_thresh: 0.196    # [0 <= float <= 1] ... both: the YAML keys occupied_thresh / free_thresh
  start_separation_m: null  # [float > 0 | null] pairwise geodesic distance between start poses is below this; null: scale
                            # with the team (ncm_cli/scene/starts.py): max(start_separation_min_m,
                            # start_cluster_slack x the diameter of the team's bodies packed in a disc)
  start_separation_min_m: 3.0  # [float > 0] the paper's 3 m: teams of up to 17 robots start within it
  start_cluster_slack: 1.5  # [float > 0] walls, doors and furniture: a cluster needs this much more room than a disc
  start_clearance_m: 0.25   # [float >= 0] free radius a start cell needs around the robot centre
  start_margin_m: 0.1       # [float >= 0] gap between robot bodies at the start (centres >= 2 * radius + this)
  start_team_margin_m: 0.25 # [float >= 0] the gap in teams of start_team_min_robots or more: centres 0.61 m apart, just
                            # outside a teammate's local-planner avoidance margin (0.51 m) plus a cell, so a
                            # large team does not start as one blocked knot (docs/design.md, "Large teams")
  start_team_min_robots: 20 # [int >= 0] teams of at least this many robots use start_team_margin_m (0: never)
  start_attempts: 12        # [int >= 1] start clusters tried before giving up on placing all robots

procedural:                 # built-in procedural buildings (ncm_cli/scene/procedural.py)
  furniture: true           # [bool] false: empty rooms (no desks, shelves, beds)
  resolution: 0.05          # [float > 0] metres per cell of the generated grid
  wall_thickness_m: 0.15    # [float > 0] interior and exterior walls
  door_width_m: 0.9         # [float > 0] door openings
  furniture_height_m: 0.75  # [float > 0] metres: the height of every piece of generated furniture
  # FREE area (m2) each size bin generates into. The paper's bins are Gibson small < 35, middle 35-70,
  # large > 70 and Matterport3D small < 100, middle 100-300, large > 300; the open ends are bounded here.
  bins:                     # [dict[{family: gibson | mp3d, min_m2: float >= 0, max_m2: float > 0}]] by name (procedural:<bin>:<seed>)
    small: {family: gibson, min_m2: 15, max_m2: 35}          # Gibson small (< 35)
    middle: {family: gibson, min_m2: 35, max_m2: 70}         # Gibson middle
    large: {family: gibson, min_m2: 70, max_m2: 150}         # Gibson large (> 70)
    mp3d-small: {family: mp3d, min_m2: 40, max_m2: 100}      # Matterport3D small (< 100)
    mp3d-middle: {family: mp3d, min_m2: 100, max_m2: 300}    # Matterport3D middle
    mp3d-large: {family: mp3d, min_m2: 300, max_m2: 600}     # Matterport3D large (> 300)
  outside_margin_m: 0.5     # [float >= 0] OUTSIDE band around the building's exterior wall
  aspect_max: 2.2           # [float >= 1] longest / shortest side of the building footprint
  room_min_m: 2.4           # [float > 0] shortest room side
  room_max_m: 6.5           # [float > 0] rooms longer than this (times a random 0.7-1) are split
  room_max_area_m2: 30.0    # [float > 0] ... and so are larger ones (capped at footprint / 2.5 for small homes)
  corridor_width_m: [1.2, 1.8] # [list[float > 0, len 2]] [min, max] metres, drawn per corridor
  corridor_min_region_m2: 60.0  # [float >= 0] a region this large gets a corridor along its long axis
  corridor_depth_m: 9.0     # [float > 0] rooms deeper than this behind a corridor get a branch corridor
  door_margin_m: 0.1        # [float >= 0] door frame to the nearest wall corner
  extra_door_prob: 0.15     # [0 <= float <= 1] chance of a second door between neighbouring rooms (loops)
  cutout_prob: 0.5          # [0 <= float <= 1] chance of an L-shaped footprint (a corner room left out)
  furniture_max_per_room: 3 # [int >= 0] pieces of wall furniture per room, at most
  furniture_depth_m: [0.4, 0.8]   # [list[float > 0, len 2]] wall furniture (desks, shelves, beds) sticks out this far
  furniture_length_m: [0.8, 2.0] # [list[float > 0, len 2]] [min, max] metres along the wall
  furniture_door_clear_m: 1.0     # [float >= 0] no furniture this close to a doorway
  furniture_gap_m: 0.5            # [float >= 0] between two pieces of furniture
  furniture_clearance_m: 0.25     # [float >= 0] a room must stay connected for a body of this radius

# `ncm generalize`: a model trained with one team size evaluated with others (the paper trains
# with 3 and reports 2-9). One `ncm eval` sweep per robot count, under <run dir>/robots-<n>/.
generalize:
  robots: [2, 3, 5, 7, 9]   # [list[int >= 1, len >= 1]] team sizes, one sweep each
  planners: [ncm, coscan]                         # [list[str, len >= 1]] overridden by planner=a,b
  scenes: procedural:mp3d-small,mp3d-middle:0-2   # [str] used unless scenes= / scene= is given

# Figures that `ncm eval` / `generalize` / `ablate` / `train` write beside their tables
# (ncm_cli/experiments/plots.py).
plots:
  dpi: 100                  # [int >= 1] pixels per inch of the PNGs (figures are sized in inches)
  band: [0, 100]            # [list[0 <= float <= 100, len 2]] spread drawn around each mean: these percentiles over episodes
                            # ([0, 100]: min-max; [25, 75]: the interquartile range)
  smooth_updates: 10        # [int >= 1] training curve: trailing mean over this many updates beside the raw values
  colors:                   # [dict[str]] one colour per planner label in every figure; other labels
    greedy: "#8c564b"       # (ncm-<variant>, custom labels) get a fixed one from their name
    voronoi: "#9467bd"
    mtsp: "#2ca02c"
    coscan: "#1f77b4"
    ncm: "#d62728"

bench:                      # `ncm bench`: speed measurements (ncm_cli/experiments/bench.py, ncm_cli/sim/bench.py)
  steps: 600              # [int >= 1] steps per scene and backend (bench sim) / per episode run (bench episode)
  robots: 3                 # [int >= 1] team size of bench sim / bench episode (--robots other than this: bench_team)
  # Scenes, relative to the working directory: the shared real maps of a checkout, plus a
  # built-in procedural one.
  sim_scenes: [../shared/scenes/ipa/lab_ipa.yaml, procedural:large:0]  # [list[str, len >= 1]]
  episode_scene: ../shared/scenes/ipa/lab_ipa.yaml # [str] the scene of bench episode
  planners: [greedy, voronoi, mtsp, coscan] # [list[str]] planners whose whole loop bench episode times, one run each
  # `ncm bench stages` (ncm_cli/experiments/bench_stages.py): one call of each stage against its target
  # (the speed targets the unit tests once asserted; wall time, beside CPU time).
  stages:
    frontiers:                # extract_frontiers / is_frontier on a synthetic map
      map_cells: 600          # [int >= 1] side of the synthetic square map (0.1 m cells, an explored disc with pockets)
      repeats: 20             # [int >= 1] timed extract_frontiers calls; the figure is their mean
      checks: 200             # [int >= 1] timed is_frontier calls of 9 goals each
      target_ms: 30.0         # [float > 0] extract_frontiers per call
      check_target_us: 2000.0 # [float > 0] is_frontier per call (9 goals)
    local_planner:            # next_waypoint along a drive through a rooms map
      map_cells: [300, 400]   # [list[int >= 1, len 2]] rows, columns of the rooms map (0.1 m cells, revealed around the robot)
      steps: 600              # [int >= 1] robot-steps driven, one next_waypoint call each
      target_ms: 1.0          # [float > 0] next_waypoint per robot-step, amortised over the reused fields
    mapping:                  # Mapper.update of a team in a square room
      map_m: 60.0             # [float > 0] side of the square room (0.1 m cells: 600 x 600)
      repeats: 50             # [int >= 1] timed Mapper.update calls of 3 robots (after 3 untimed)
      target_ms: 1.0          # [float > 0] per robot per update (128 x 128 depth)
    scene:                    # procedural generation, ROS map loading, start placement refused
      bins: null              # [list[str] | null] procedural bins generated (null: every bin of procedural.bins)
      seeds: 5                # [int >= 1] seeds 0..seeds-1 per bin; the figure is the slowest scene
      target_s: 0.5           # [float > 0] the slowest procedural scene's generation
      rosmap: ../shared/scenes/ipa/office_g.yaml # [str | null] a large ROS map timed loading (null: left out)
      rosmap_target_s: 1.0    # [float > 0] its loading
      starts_scene: procedural:small:0 # [str] where too many robots are asked to start
      starts_robots: [80, 100, 500] # [list[int >= 1]] 80: every start attempt tried, then refused; 100, 500: refused by area at once
      starts_target_s: 30.0   # [float > 0] the three refusals together

geodesic:              # FMM distances used by the global planners
  inflate_m: 0.2       # [float >= 0] obstacles grown by this much before marching (robot radius + slack)
  margin_m: 1.0        # [float >= 0] the field covers the explored area plus this margin
  downsample: 2        # [int >= 1] coarse cells per side for global planning (1 = map resolution)

# `ncm bench episode --robots N` (N other than bench.robots): a large team on the grid backend.
bench_team:
  scene: procedural:mp3d-large:9   # [str] 595 m2 free: of mp3d-large seeds 0-39 the nearest to 630 m2 (`ncm scenes stats`)
  steps: 150                       # [int >= 1] fixed steps per run (the start cluster and the spread-out phase both count)
  planners: [coscan, ncm]          # [list[str]] besides planner=..., each timed (plan_ms) and rated
