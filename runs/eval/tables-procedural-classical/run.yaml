command: eval
overrides:
- episodes=2
- out=/work/main/runs/eval/tables-procedural-classical
- planner=greedy,mtsp,coscan
- sim=grid
- scenes=procedural:small,middle,large,mp3d-small,mp3d-middle,mp3d-large:5000-5004
- log.mcap=false
planners:
- greedy
- mtsp
- coscan
