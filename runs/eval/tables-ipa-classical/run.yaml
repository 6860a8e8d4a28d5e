command: eval
overrides:
- episodes=2
- out=/work/main/runs/eval/tables-ipa-classical
- planner=greedy,mtsp,coscan
- sim=grid
- scenes=../shared/scenes/ipa/*[!s].yaml
- log.mcap=false
planners:
- greedy
- mtsp
- coscan
