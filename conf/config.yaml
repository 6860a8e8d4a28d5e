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
  - _self_

# One scene (procedural:<bin>:<seed>, a ROS map YAML, or a mesh) ...
scene: procedural:middle:0
# ... or a scene set for sweeps: a directory, a glob, a comma list, or procedural:<bins>:<seeds>
# (e.g. procedural:small,middle:0-4). When set, commands that sweep use it instead of `scene`.
scenes: null

robots: 3
seed: 0
episodes: 1
out: null          # run directory; default runs/<command>/<timestamp>
jobs: 1            # parallel worker processes for sweeps

scene_loading:
  wall_height: 2.5          # metres, for 2D maps that carry no height
  mesh_slice_low: 0.1       # metres above the floor: a mesh is cut between these heights
  mesh_slice_high: 0.45     # for the ground truth (default: robot height)
  mesh_resolution: 0.05     # metres per cell when slicing a mesh
  unknown_is_solid: true    # map_server "unknown" pixels block the robots
  start_separation_m: 3.0   # pairwise geodesic distance between start poses is below this
  start_clearance_m: 0.25   # free radius a start cell needs around the robot centre

procedural:
  furniture: true
  resolution: 0.05
  wall_thickness_m: 0.15
  door_width_m: 0.9
  furniture_height_m: 0.75

bench:
  steps: 300              # steps per scene and backend (bench sim) / per episode run (bench episode)
  robots: 3
  # Scenes, relative to the working directory: the shared real maps of a checkout, plus a
  # built-in procedural one.
  sim_scenes: [../shared/scenes/ipa/lab_ipa.yaml, procedural:large:0]
  episode_scene: ../shared/scenes/ipa/lab_ipa.yaml
  planners: [greedy, voronoi, mtsp, coscan]

geodesic:              # FMM distances used by the global planners
  inflate_m: 0.2       # obstacles grown by this much before marching (robot radius + slack)
  margin_m: 1.0        # the field covers the explored area plus this margin
  downsample: 2        # coarse cells per side for global planning (1 = map resolution)
