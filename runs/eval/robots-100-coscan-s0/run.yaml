command: eval
overrides:
- robots=100
- out=/work/main/runs/eval/robots-100-coscan-s0
- planner=coscan
- sim=grid
- scene=procedural:mp3d-large:9
- log.mcap=false
- scenes=null
planners:
- coscan
