defaults:
  - _common
  - _self_

# Your own planner, without forking ncm (docs/planner-api.md):
#   ncm eval planner=custom planner.target=my_pkg.planners:MyPlanner
# The class subclasses ncm_cli.planners.GlobalPlanner and is built with this config group, like
# the built-in planners. Keys of your own go on with a `+`: `+planner.my_weight=0.5`.
name: custom              # [str] the planner's name (planner=custom); its label unless `label` is set
target: null              # [str | null] module:Class, importable from sys.path (installed, or PYTHONPATH=. for a
                          # local module); or the name of an `ncm.planners` entry point of an installed package
replan_on_events: false   # [bool] your planner's needs_replan() decides; this key is only read by planners that use it
