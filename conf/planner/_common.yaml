# Shared by every planner (each planner file includes this first).
plan_every: 25                # steps per planning cycle (global planning)
# Local planner: FMM from the goal with the obstacle-resistant cost
#   D_r <- D_r / (eps + min(tau, D_o) * lambda_o)   (D_o: distance to obstacles, cells)
obstacle_resistance: true     # `planner.obstacle_resistance=false` is the paper's ablation
resistance_eps: 0.001
resistance_tau: 4.0
resistance_lambda_o: 0.25
local_inflate_extra_m: 0.05   # obstacles grow by robot radius + this (half a cell: the obstacle may fill its cell)
local_lookahead_m: 0.5        # the waypoint lies this far along the descent (or nearer, if a corner hides it)
local_goal_radius_m: 0.25     # "reached" within this distance of the goal cell
local_window_margin_m: 2.0    # the field covers robot + goal + this margin; doubles when the path is cut off
local_unreachable_retry_steps: 10   # an unreachable goal is re-planned this often (if the map changed)
