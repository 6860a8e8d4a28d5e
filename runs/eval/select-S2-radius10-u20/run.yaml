command: eval
overrides:
- out=runs/eval/select-S2-radius10-u20
- planner=ncm
- planner.checkpoint=runs/train/ncm-radius10/model_u20.pt
- planner.local_radius_m=10
- sim=grid
- scenes=procedural:small,middle,large,mp3d-small,mp3d-middle,mp3d-large:2025-2044
- log.mcap=false
planners:
- ncm
