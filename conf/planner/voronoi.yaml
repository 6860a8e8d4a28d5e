defaults:
  - _common
  - _self_

name: voronoi
replan_on_events: false   # true: replan early on the CoScan events (goal reached / gone, one goal left)
