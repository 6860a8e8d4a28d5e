# Shared by every planner (each planner file includes this first).
label: null                   # [str | null] the planner's name in results and logs; null: its `name`
                              # (`ncm ablate` labels its variants ncm-geodesic, ncm-no-history, ...)
plan_every: 25                # [int >= 0] steps per planning cycle (global planning); 0: no timer, plans come on
                              # the events alone (robot idle, and `replan_on_events`), as CoScan's authors plan
# Hysteresis against goal swapping (ncm_cli/planners/goal_hold.py): on a tie or a near-tie of who
# goes where, the previous assignment wins. Corridors make exact ties common, and a planner that
# flips them plan after plan turns its robots round for thousands of steps.
hold_goals: true              # [bool] false: every plan is made from the plain distances
hold_margin_m: 0.5            # [float >= 0] a robot's previous goal (not reached, still a frontier) costs it this
hold_margin_pct: 0.0          # [float >= 0]   much less, plus this % of its distance, in the costs the planner
                              #   optimises, so another goal must be better by more than that to replace it
hold_match_m: 1.0             # [float >= 0] a frontier node this close to a robot's previous goal is that goal
                              #   (node cells move a little as the map grows)
# Local planner: FMM from the goal with the obstacle-resistant cost
#   D_r <- D_r / (eps + min(tau, D_o) * lambda_o)   (D_o: distance to obstacles, cells)
obstacle_resistance: true     # [bool] `planner.obstacle_resistance=false` is the paper's ablation
resistance_eps: 0.001         # [float > 0] eps: keeps the divisor positive at walls
resistance_tau: 4.0           # [float >= 0] tau: cells beyond which clearance stops mattering
resistance_lambda_o: 0.25     # [float >= 0] lambda_o: weight of the clearance
local_inflate_extra_m: 0.05   # [float >= 0] obstacles grow by robot radius + this (half a cell: the obstacle may fill its cell)
local_inflate_tight_extra_m: -0.05  # [float] fallback margin (radius + this) for goals behind a door too tight for the full one
local_lookahead_m: 0.5        # [float > 0] the waypoint lies this far along the descent (or nearer, if a corner hides it)
local_goal_radius_m: 0.25     # [float >= 0] "reached" within this distance of the goal cell
local_window_margin_m: 2.0    # [float > 0] the field covers robot + goal + this margin; doubles when the path is cut off
local_replan_near_m: 0.2      # [float >= 0] new obstacles within the inflated margin + this of the remaining path trigger a re-plan
local_unreachable_retry_steps: 10   # [int >= 1] an unreachable goal is re-planned this often (if the map changed)
local_escape_weight: 3.0      # [float >= 0] a robot inside an obstacle margin heads for the entry cell minimising value + this * distance
local_avoid_robots: true      # [bool] other robots within range block the field like obstacles (the map holds no robot bodies)
local_avoid_range_m: 1.5      # [float >= 0] only robots this close matter (farther ones will have moved on)
local_avoid_margin_m: 0.1     # [float >= 0] another robot blocks a disk of its radius + this (then inflated like any obstacle)
local_avoid_update_m: 0.1     # [float >= 0] re-plan when a nearby robot moved this far since the field was built
local_blocked_wait_min_robots: 20  # [int >= 0] teams of at least this many robots wait behind teammates that plug
                              # the path instead of giving the goal up (0: never). Smaller teams give up, as
                              # before: their robots rarely block each other, and their episodes stay the same
