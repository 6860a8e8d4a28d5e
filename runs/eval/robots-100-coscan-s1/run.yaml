command: eval
overrides:
- robots=100
- out=runs/eval/robots-100-coscan-s1
- planner=coscan
- sim=grid
- scene=procedural:mp3d-large:9
- seed=1
- log.mcap=false
- scenes=null
planners:
- coscan
