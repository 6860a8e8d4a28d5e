# Episode logs: one MCAP file per episode (Foxglove's standard schemas), read by `ncm replay`.
mcap: true                 # [bool] `ncm eval` writes <run>/episodes/<scene>_<planner>_s<seed>.mcap; false = off
map_every_steps: null      # [int >= 1 | null] also send the map Grid every N steps; null = planning cycles (+ start, end) only
map_min_interval_steps: 10 # [int >= 0] a planning cycle this soon after the last map send sends no map (idle replans)
crop_to_explored: true     # [bool] the map Grid covers the explored bounding box only (the log's big item)
crop_margin_cells: 2       # [int >= 0] unknown cells kept around that box
ground_truth: true         # [bool] the scene's ground-truth occupancy, once at t=0 (faint layer in Foxglove / replay)
depth: false               # [bool] every robot's depth image each step as foxglove.RawImage (32FC1): large
full_paths: false          # [bool] each robot's whole local-planner path per step (the loop's on_paths hook); larger logs
path_stride_cells: 3       # [int >= 1] ... keeping every n-th cell of it
trajectory_min_step_m: 0.1  # [float >= 0] trajectory lines (sent with each map) keep a pose only after the robot moved this far
compression: zstd          # [zstd | lz4 | none] chunk compression
chunk_size_kb: 512         # [int >= 1] uncompressed chunk size; a killed run loses at most the chunk being filled
colors:                    # RGBA 0-255 of the map Grid cells
  unknown: [0, 0, 0, 0]    # [list[0 <= int <= 255, len 4]] not yet seen (transparent)
  free: [222, 226, 230, 255] # [list[0 <= int <= 255, len 4]] explored, open
  occupied: [52, 58, 64, 255] # [list[0 <= int <= 255, len 4]] explored, obstacle
  frontier: [255, 193, 7, 255] # [list[0 <= int <= 255, len 4]] frontier cells
  ground_truth_wall: [120, 120, 120, 90] # [list[0 <= int <= 255, len 4]] the scene's walls, faint under the map
# One colour per robot (cycled), shared by Foxglove markers and replay figures (matplotlib tab10).
robot_colors: ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"]  # [list[str, len >= 1]]
render:                    # `ncm replay --png / --video`
  dpi: 110                 # [int >= 1] pixels per inch of PNG frames
  figure_inches: 7.0       # [float > 0] longer side of the figure
  fps: 20                  # [int >= 1] frames per second of the video
  frame_every_steps: 5     # [int >= 1] one video frame per this many steps (the last step is always a frame)
  max_frames: 600          # [int >= 1] the frame step grows so that a video never has more frames than this
