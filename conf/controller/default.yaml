# Waypoint -> discrete action.
angle_threshold_deg: 12.5   # [0 < float <= 180] forward when the waypoint lies within this angle
turn_hold_deg: 90.0         # [0 <= float <= 180] a turning robot keeps its direction while the waypoint is this far off (no dithering at 180)
bump_window_steps: 10       # [int >= 1] stuck: this many bumps ...
bumps_to_recover: 3         # [int >= 1] ... within this many steps
no_progress_steps: 40       # [int >= 2] or: less than no_progress_m net motion over this many steps of mostly forward moves
no_progress_m: 0.15         # [float >= 0] ... (metres)
recovery_turn_deg: 90.0     # [float > 0] escape: turn away this much ...
recovery_forward_steps: 4   # [int >= 0] ... then drive this many forward steps (there is no reverse action)
waypoint_jump_m: 0.6        # [float > 0] a waypoint moving this far in one step means a new goal: progress is measured afresh
