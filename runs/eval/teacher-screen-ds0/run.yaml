command: eval
overrides:
- out=runs/eval/teacher-screen-ds0
- planner=coscan
- planner.cluster_downsample=0
- planner.label=coscan-ds0
- sim=grid
- scenes=procedural:small,middle,large,mp3d-small,mp3d-middle,mp3d-large:1000-1004
- log.mcap=false
planners:
- coscan-ds0
