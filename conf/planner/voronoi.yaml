defaults:
  - _common
  - _self_

name: voronoi             # [str] the planner's name (planner=voronoi); its label unless `label` is set
replan_on_events: false   # [bool] true: replan early on the CoScan events (goal reached / gone, one goal left)
hold_goals: false         # [bool] off for VorSEG: its regions already hold goals, it had no long stall (740
                          # steps at most on the ipa maps), and the margin cost it 2.5-9 % more steps on
                          # training seeds (docs/design.md, "CoScan's replanning and the near-tie margin")
