# Updates 1-33 ran before ncm train recorded its commands here; these two entries were written
# by hand from the run's stored configs (see the git history of config.yaml).
- command: ncm train out=runs/train/ncm-default train.save_every=1
  first_update: 1
  note: continued with `ncm train resume=runs/train/ncm-default` (same config) up to update 33
- command: ncm train resume=runs/train/ncm-default train.scenes=procedural:small,middle,large,mp3d-small,mp3d-middle:1000-1999
  first_update: 34
- command: ncm train resume=runs/train/ncm-default train.learner_threads=2
  first_update: 41
  started_utc: '2026-12-13T01:00:43Z'
- command: ncm train resume=runs/train/ncm-default train.lr_actor=2.5e-4
  first_update: 56
  started_utc: '2026-12-13T03:18:38Z'
- command: ncm train resume=runs/train/ncm-default train.scenes=procedural:large,mp3d-small,mp3d-middle,mp3d-large:1000-1999
  first_update: 61
  started_utc: '2026-12-13T03:32:47Z'
- command: ncm train resume=runs/train/ncm-default
  first_update: 65
  started_utc: '2026-12-13T05:57:26Z'
- command: ncm train resume=runs/train/ncm-default train.learner_threads=2
  first_update: 66
  started_utc: '2026-12-13T06:10:47Z'
- command: ncm train resume=runs/train/ncm-default train.scenes=procedural:small,middle,large,mp3d-small,mp3d-middle,mp3d-large:1000-1999
  first_update: 71
  started_utc: '2026-12-13T08:17:01Z'
- command: ncm train resume=runs/train/ncm-default train.scenes=procedural:small,middle,large,mp3d-small,mp3d-middle,mp3d-large:1000-1999
  first_update: 75
  started_utc: '2026-12-13T08:50:15Z'
- command: ncm train resume=runs/train/ncm-default train.scenes=procedural:small,middle,large,mp3d-small,mp3d-middle,mp3d-large:1000-1999
  first_update: 84
  started_utc: '2026-12-13T10:53:43Z'
- command: ncm train resume=runs/train/ncm-default episode.frontier_reachability=known
    train.learner_threads=2 train.scenes=procedural:small,middle,large,mp3d-small,mp3d-middle,mp3d-large:1000-1999
  first_update: 97
  started_utc: '2026-12-13T16:20:03Z'
