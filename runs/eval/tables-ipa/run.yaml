command: eval
overrides:
- episodes=2
- out=/work/main/runs/eval/tables-ipa
- planner=greedy,voronoi,mtsp,ans_cen,ans_decen
- sim=grid
- scenes=../shared/scenes/ipa/*[!s].yaml
- log.mcap=false
planners:
- greedy
- voronoi
- mtsp
- ans-cen
- ans-decen
