command: eval
overrides:
- out=runs/eval/teacher-screen-pe10
- planner=coscan
- planner.plan_every=10
- planner.label=coscan-pe10
- sim=grid
- scenes=procedural:small,middle,large,mp3d-small,mp3d-middle,mp3d-large:1000-1004
- log.mcap=false
planners:
- coscan-pe10
