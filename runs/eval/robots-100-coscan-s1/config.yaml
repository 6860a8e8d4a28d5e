sim:
  name: grid
  time_step_s: 0.05
  render_depth: true
planner:
  label: null
  plan_every: 0
  hold_goals: true
  hold_margin_m: 0.5
  hold_margin_pct: 0.0
  hold_match_m: 1.0
  obstacle_resistance: true
  resistance_eps: 0.001
  resistance_tau: 4.0
  resistance_lambda_o: 0.25
  local_inflate_extra_m: 0.05
  local_inflate_tight_extra_m: -0.05
  local_lookahead_m: 0.5
  local_goal_radius_m: 0.25
  local_window_margin_m: 2.0
  local_replan_near_m: 0.2
  local_unreachable_retry_steps: 10
  local_escape_weight: 3.0
  local_avoid_robots: true
  local_avoid_range_m: 1.5
  local_avoid_margin_m: 0.1
  local_avoid_update_m: 0.1
  local_blocked_wait_min_robots: 20
  name: coscan
  iterations: 5
  cluster_downsample: 3
  tour: nearest
  tour_max_nodes: 12
  tsp_solution_limit: 50
  tsp_time_limit_ms: 1000
  tsp_first_solution: LOCAL_CHEAPEST_INSERTION
  tsp_metaheuristic: GREEDY_DESCENT
  replan_on_events: true
  warm_start: true
robot:
  radius: 0.18
  height: 0.45
  camera:
    width: 128
    height: 128
    hfov_deg: 90.0
    near: 0.1
    far: 5.0
    mount_height: 0.4
  motion:
    forward_m: 0.065
    turn_deg: 12.5
    forward_noise_m: 0.005
    turn_noise_deg: 0.5
mapping:
  cell_m: 0.1
  max_depth_m: 3.2
  obstacle_min_height_m: 0.05
  obstacle_max_height_m: 0.53
  pixel_stride_rows: 2
  pixel_stride_cols: 1
  ray_step_m: 0.05
  free_stop_m: 0.05
  hit_push_m: 0.02
  clear_empty_rays: true
  hit_evidence: 2
  miss_evidence: 1
  max_evidence: 4
  robot_bodies: ignore
  robot_body_margin_m: 0.05
frontiers:
  node_m: 0.4
  obstacle_clearance_cells: 2
controller:
  angle_threshold_deg: 12.5
  turn_hold_deg: 90.0
  bump_window_steps: 10
  bumps_to_recover: 3
  no_progress_steps: 40
  no_progress_m: 0.15
  recovery_turn_deg: 90.0
  recovery_forward_steps: 4
  waypoint_jump_m: 0.6
episode:
  max_steps_base: 1500
  max_steps_per_m2: 15
  stuck_steps: 150
  replan_when_idle: true
  goal_reached_m: 0.3
  coverage_thresholds:
  - 0.9
  - 0.95
  look_at_goal_steps: 16
  unreachable_goal_memory_steps: 100
  frontier_reachability: known
  min_replan_interval_steps: 5
  stall_gain_pt: 0.1
  goal_switch_m: 1.0
log:
  mcap: false
  map_every_steps: null
  map_min_interval_steps: 10
  crop_to_explored: true
  crop_margin_cells: 2
  ground_truth: true
  depth: false
  full_paths: false
  path_stride_cells: 3
  trajectory_min_step_m: 0.1
  compression: zstd
  chunk_size_kb: 512
  colors:
    unknown:
    - 0
    - 0
    - 0
    - 0
    free:
    - 222
    - 226
    - 230
    - 255
    occupied:
    - 52
    - 58
    - 64
    - 255
    frontier:
    - 255
    - 193
    - 7
    - 255
    ground_truth_wall:
    - 120
    - 120
    - 120
    - 90
  robot_colors:
  - '#1f77b4'
  - '#ff7f0e'
  - '#2ca02c'
  - '#d62728'
  - '#9467bd'
  - '#8c564b'
  - '#e377c2'
  - '#7f7f7f'
  - '#bcbd22'
  - '#17becf'
  render:
    dpi: 110
    figure_inches: 7.0
    fps: 20
    frame_every_steps: 5
    max_frames: 600
train:
  scenes: procedural:small,middle,large:0-999
  workers: null
  episodes_per_update: 12
  updates: 1000
  save_every: 10
  snapshot_every: 0
  init: null
  learner_threads: null
  device: auto
  warmstart: null
  warmstart_planner: {}
  warmstart_iterations: 10
  warmstart_episodes: 12
  warmstart_epochs: 4
  warmstart_buffer: 5
  warmstart_minibatch: 64
  warmstart_lr: 0.001
  reward_step: -0.015
  reward_area: 0.005
  epochs: 4
  minibatches: 12
  lr_actor: 0.0005
  lr_critic: 2.5e-05
  adam_eps: 1.0e-05
  gamma: 0.99
  gamma_steps: null
  gae_lambda: 0.95
  clip: 0.2
  clip_value: true
  ent_coef: 0.0001
  vf_coef: 3.0
  max_grad_norm: 0.5
  norm_adv: true
  episode_weight: 0.0
  target_kl: null
  chunk_elements: 3000000
  bench:
    decisions: 4
    frontiers: 150
    history_cycles: 150
    repeats: 5
  critic_size: 64
  critic_channels:
  - 16
  - 32
  - 32
  - 32
  critic_hidden: 128
gym:
  map_size: 128
  max_frontiers: 128
  scenes: null
executor:
  name: process
ablate:
  name: same_recipe
  scenes: procedural:mp3d-small,mp3d-middle:0-19
  variants:
    full:
      checkpoint: bundled:ablation_full
    geodesic:
      affinity: geodesic
    no-resistance:
      obstacle_resistance: false
      checkpoint: bundled:ablation_full
    correlation:
      affinity: correlation
      checkpoint: bundled:ablation_correlation
    no-history:
      history: false
      checkpoint: bundled:ablation_no_history
  paper_steps:
    full: 661.7
    geodesic: 785.5
    correlation: 1045.6
    no-history: 729.5
    no-resistance: 792.7
scene: procedural:mp3d-large:9
scenes: null
eval:
  planners:
  - ncm
  - coscan
robots: 100
seed: 1
episodes: 1
out: runs/eval/robots-100-coscan-s1
jobs: 1
scene_loading:
  wall_height: 2.5
  mesh_slice_low: 0.1
  mesh_slice_high: 0.45
  mesh_resolution: 0.05
  mesh_up_axis: z
  mesh_floor_z: null
  mesh_floor_search_m: 0.3
  mesh_floor_min_area_m2: 1.0
  mesh_floor_max_tilt_deg: 20.0
  mesh_start_xy: null
  mesh_pad_m: 0.5
  mesh_cache_dir: null
  unknown_is_solid: true
  ros_occupied_thresh: 0.65
  ros_free_thresh: 0.196
  start_separation_m: null
  start_separation_min_m: 3.0
  start_cluster_slack: 1.5
  start_clearance_m: 0.25
  start_margin_m: 0.1
  start_team_margin_m: 0.25
  start_team_min_robots: 20
  start_attempts: 12
procedural:
  furniture: true
  resolution: 0.05
  wall_thickness_m: 0.15
  door_width_m: 0.9
  furniture_height_m: 0.75
  bins:
    small:
      family: gibson
      min_m2: 15
      max_m2: 35
    middle:
      family: gibson
      min_m2: 35
      max_m2: 70
    large:
      family: gibson
      min_m2: 70
      max_m2: 150
    mp3d-small:
      family: mp3d
      min_m2: 40
      max_m2: 100
    mp3d-middle:
      family: mp3d
      min_m2: 100
      max_m2: 300
    mp3d-large:
      family: mp3d
      min_m2: 300
      max_m2: 600
  outside_margin_m: 0.5
  aspect_max: 2.2
  room_min_m: 2.4
  room_max_m: 6.5
  room_max_area_m2: 30.0
  corridor_width_m:
  - 1.2
  - 1.8
  corridor_min_region_m2: 60.0
  corridor_depth_m: 9.0
  door_margin_m: 0.1
  extra_door_prob: 0.15
  cutout_prob: 0.5
  furniture_max_per_room: 3
  furniture_depth_m:
  - 0.4
  - 0.8
  furniture_length_m:
  - 0.8
  - 2.0
  furniture_door_clear_m: 1.0
  furniture_gap_m: 0.5
  furniture_clearance_m: 0.25
generalize:
  robots:
  - 2
  - 3
  - 5
  - 7
  - 9
  planners:
  - ncm
  - coscan
  scenes: procedural:mp3d-small,mp3d-middle:0-2
plots:
  dpi: 100
  band:
  - 0
  - 100
  smooth_updates: 10
  colors:
    greedy: '#8c564b'
    voronoi: '#9467bd'
    mtsp: '#2ca02c'
    coscan: '#1f77b4'
    ncm: '#d62728'
bench:
  steps: 600
  robots: 3
  sim_scenes:
  - ../shared/scenes/ipa/lab_ipa.yaml
  - procedural:large:0
  episode_scene: ../shared/scenes/ipa/lab_ipa.yaml
  planners:
  - greedy
  - voronoi
  - mtsp
  - coscan
  stages:
    frontiers:
      map_cells: 600
      repeats: 20
      checks: 200
      target_ms: 30.0
      check_target_us: 2000.0
    local_planner:
      map_cells:
      - 300
      - 400
      steps: 600
      target_ms: 1.0
    mapping:
      map_m: 60.0
      repeats: 50
      target_ms: 1.0
    scene:
      bins: null
      seeds: 5
      target_s: 0.5
      rosmap: ../shared/scenes/ipa/office_g.yaml
      rosmap_target_s: 1.0
      starts_scene: procedural:small:0
      starts_robots:
      - 80
      - 100
      - 500
      starts_target_s: 30.0
geodesic:
  inflate_m: 0.2
  margin_m: 1.0
  downsample: 2
bench_team:
  scene: procedural:mp3d-large:9
  steps: 150
  planners:
  - coscan
  - ncm
