# The episode loop around the stages.
max_steps_base: 1500          # [float >= 0] step cap = base + per_m2 * ground-truth open area ("large, scaled
max_steps_per_m2: 15          # [float >= 0] with scene area"): exploration should end by `complete`
stuck_steps: 150              # [int >= 1] no robot moved for this many steps -> done_reason "stuck"
replan_when_idle: true        # [bool] plan early when a robot reached its goal or has none
goal_reached_m: 0.3           # [float > 0] a robot within this distance of its goal has reached it
coverage_thresholds: [0.9, 0.95]   # [list[0 < float <= 1]] record the steps at which coverage first reaches these
look_at_goal_steps: 16        # [int >= 0] a robot at a still-unseen goal turns to face it for up to this many steps
unreachable_goal_memory_steps: 100   # [int >= 0] goals the local planner cannot reach are skipped this long
frontier_reachability: known  # [known | optimistic] known: a frontier counts only if a robot can get within goal_reached_m of it
                              #   through seen space. Frontiers glimpsed through gaps narrower than the robot,
                              #   "reachable" only around through unseen space (the outside of the building),
                              #   are dropped, and the map is complete without them.
                              # optimistic: a finite geodesic through unknown space is enough (the behaviour
                              #   of runs made before this key existed)
min_replan_interval_steps: 5   # [int >= 0] event-driven replans come at least this many steps after the last plan (0.25 s of simulated time at 0.05 s a step)
stall_gain_pt: 0.1            # [float > 0] longest_stall_steps: the longest stretch whose coverage gain stays below this (points)
goal_switch_m: 1.0            # [float >= 0] goal_switches: a robot's goal counts as switched when a plan moves it farther than
                              #   this while the robot had not reached it and it was still a frontier
