defaults:
  - _common
  - _self_

name: voronoi             # the planner's name (planner=voronoi); its label unless `label` is set
replan_on_events: false   # true: replan early on the CoScan events (goal reached / gone, one goal left)
