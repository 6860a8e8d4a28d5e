defaults:
  - _common
  - _self_

name: greedy              # [str] the planner's name (planner=greedy); its label unless `label` is set
replan_on_events: false   # [bool] true: replan early on the CoScan events (goal reached / gone, one goal left)
