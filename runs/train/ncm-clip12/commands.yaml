- command: ncm train train.init=runs/train/ncm-default/checkpoint_u70.pt planner.dist_clip=12
    train.lr_actor=2.5e-4 episode.frontier_reachability=known train.learner_threads=2
    train.save_every=1 train.scenes=procedural:small,middle,large,mp3d-small,mp3d-middle,mp3d-large:1000-1999
    out=runs/train/ncm-clip12
  first_update: 1
  started_utc: '2026-12-13T19:13:01Z'
- command: ncm train resume=runs/train/ncm-clip12
  first_update: 15
  started_utc: '2026-12-14T01:36:32Z'
- command: ncm train resume=runs/train/ncm-clip12
  first_update: 28
  started_utc: '2026-12-14T03:57:21Z'
- command: ncm train resume=runs/train/ncm-clip12
  first_update: 46
  started_utc: '2026-12-17T15:15:12Z'
- command: ncm train resume=runs/train/ncm-clip12
  first_update: 50
  started_utc: '2026-12-17T16:23:20Z'
