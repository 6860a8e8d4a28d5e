command: eval
overrides:
- out=runs/eval/teacher-screen-it20
- planner=coscan
- planner.iterations=20
- planner.label=coscan-it20
- sim=grid
- scenes=procedural:small,middle,large,mp3d-small,mp3d-middle,mp3d-large:1000-1004
- log.mcap=false
planners:
- coscan-it20
