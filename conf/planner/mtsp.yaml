defaults:
  - _common
  - _self_

name: mtsp                # [str] the planner's name (planner=mtsp); its label unless `label` is set
max_nodes: 20             # [int >= 1] frontier nodes in the TSP graph (one FMM field each); more are pooled
graph_downsample: 3       # [int >= 0] map cells per side of the grid for node-to-node costs (0: the geodesic
                          # grid); see coscan.yaml's cluster_downsample. Robot-to-node costs and
                          # reachability always use the geodesic grid.
objective: minmax         # [minmax | sum] minmax: total + span_cost_coefficient * longest tour; sum: total only
span_cost_coefficient: 100 # [int >= 0] minmax: weight of the longest tour against the total
solution_limit: 50        # [int >= 0] improving solutions the search may take (0: none); deterministic
time_limit_ms: 1000       # [int >= 1] OR-Tools safety limit only: the solution limit ends the search, so plans do not depend on machine load
first_solution: LOCAL_CHEAPEST_INSERTION  # [str] OR-Tools FirstSolutionStrategy (deterministic)
metaheuristic: GREEDY_DESCENT       # [str] stops at a local optimum (deterministic);
                                    # GUIDED_LOCAL_SEARCH improves tours but runs to the limits
replan_on_events: false   # [bool] true: replan early on the CoScan events (goal reached / gone, one goal left)
