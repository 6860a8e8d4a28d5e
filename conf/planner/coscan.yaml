defaults:
  - _common
  - _self_

name: coscan              # [str] the planner's name (planner=coscan); its label unless `label` is set
iterations: 5             # [int >= 0] k-means centre updates (the authors' count); stops early once settled
cluster_downsample: 3     # [int >= 0] map cells per side of the grid for k-means / tsp-tour fields (0: the
                          # geodesic grid). 3 = 30 cm on a 10 cm map: ~3x cheaper fields; coarse
                          # cells wider than about (wall + 2 * geodesic.inflate_m) / 2 let distances
                          # leak through thin walls. Goals and reachability use the geodesic grid.
tour: nearest             # [nearest | tsp] nearest: nearest-neighbour tour (the authors'); tsp: OR-Tools open TSP
tour_max_nodes: 12        # [int >= 1] tsp only: cluster nodes in the tour (one FMM field each)
tsp_solution_limit: 50    # [int >= 0] tsp only: OR-Tools search, as in mtsp.yaml
tsp_time_limit_ms: 1000  # [int >= 1] safety limit only (see mtsp.yaml)
tsp_first_solution: LOCAL_CHEAPEST_INSERTION # [str] tsp only: OR-Tools FirstSolutionStrategy, as in mtsp.yaml
tsp_metaheuristic: GREEDY_DESCENT # [str] tsp only: OR-Tools local search, as in mtsp.yaml
replan_on_events: true    # [bool] the authors' triggers: a goal reached / no longer a frontier, one goal left
plan_every: 0             # [int >= 0] no timer: the authors' CoScan plans on those events only and holds its goals
                          # between them (the 25-step cycle is NeuralCoMapping's); docs/design.md
                          # "CoScan's replanning" lists what still departs from their code
warm_start: true          # [bool] seed k-means with the previous plan's centres
