defaults:
  - _common
  - _self_

name: coscan              # the planner's name (planner=coscan); its label unless `label` is set
iterations: 5             # k-means centre updates (the authors' count); stops early once settled
cluster_downsample: 3     # map cells per side of the grid for k-means / tsp-tour fields (0: the
                          # geodesic grid). 3 = 30 cm on a 10 cm map: ~3x cheaper fields; coarse
                          # cells wider than about (wall + 2 * geodesic.inflate_m) / 2 let distances
                          # leak through thin walls. Goals and reachability use the geodesic grid.
tour: nearest             # nearest: nearest-neighbour tour (the authors'); tsp: OR-Tools open TSP
tour_max_nodes: 12        # tsp only: cluster nodes in the tour (one FMM field each)
tsp_solution_limit: 50    # tsp only: OR-Tools search, as in mtsp.yaml
tsp_time_limit_ms: 1000  # safety limit only (see mtsp.yaml)
tsp_first_solution: LOCAL_CHEAPEST_INSERTION # tsp only: OR-Tools FirstSolutionStrategy, as in mtsp.yaml
tsp_metaheuristic: GREEDY_DESCENT # tsp only: OR-Tools local search, as in mtsp.yaml
replan_on_events: true    # the authors' triggers: a goal reached / no longer a frontier, one goal left
warm_start: true          # seed k-means with the previous plan's centres
