command: ablate
overrides:
- out=runs/ablate/table4-same-recipe-40
- planner.checkpoint=runs/train/ncm-dagger/model.pt
- ablate.variants.correlation.checkpoint=runs/train/ncm-correlation/model.pt
- ablate.variants.no-history.checkpoint=runs/train/ncm-no-history/model.pt
- scenes=procedural:mp3d-small,mp3d-middle:0-19
- log.mcap=false
planners:
- ncm
- ncm-geodesic
- ncm-no-resistance
- ncm-correlation
- ncm-no-history
