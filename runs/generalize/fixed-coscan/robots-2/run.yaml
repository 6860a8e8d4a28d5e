command: eval
overrides:
- planner=ncm,coscan
- log.mcap=false
- scenes=procedural:mp3d-small,mp3d-middle:0-2
- generalize.robots=[2,3,5,7,9]
- robots=2
- out=/work/main/runs/generalize/fixed-coscan/robots-2
planners:
- ncm
- coscan
