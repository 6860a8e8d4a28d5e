command: eval
overrides:
- out=runs/eval/select-S2-dagger10
- planner=ncm
- planner.checkpoint=runs/train/ncm-dagger10/model.pt
- sim=grid
- scenes=procedural:small,middle,large,mp3d-small,mp3d-middle,mp3d-large:2025-2044
- log.mcap=false
planners:
- ncm
