command: eval
overrides:
- episodes=2
- out=/work/main/runs/eval/coscan-mp3d-large-0-4
- planner=coscan
- sim=grid
- scenes=procedural:mp3d-large:0-4
- log.mcap=false
planners:
- coscan
