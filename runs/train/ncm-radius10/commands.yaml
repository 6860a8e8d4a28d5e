- command: ncm train train.init=runs/train/ncm-dagger/checkpoint_u26.pt train.scenes=procedural:small,middle,large,mp3d-small,mp3d-middle,mp3d-large:1000-1999
    train.workers=2 train.learner_threads=1 train.lr_actor=1e-4 train.target_kl=0.03
    planner.local_radius_m=10 train.save_every=2 train.snapshot_every=10 out=runs/train/ncm-radius10
  first_update: 1
  started_utc: '2026-12-23T15:38:31Z'
  host: AMD EPYC (avx2)
  packages:
    ncm: 0.1.0
    numpy: 2.4.6
    scipy: 1.17.1
    torch: 2.13.0+cpu
    typer: 0.29.5
    hydra-core: 1.3.8
    omegaconf: 2.3.1
    rich: 15.0.0
    pybullet: 3.2.7
    scikit-fmm: 2025.6.23
    numba: 0.68.1
    mcap: 1.6.0
    mcap-protobuf-support: 0.6.0
    foxglove-schemas-protobuf: 0.4.0
    ortools: 9.15.6755
    trimesh: 5.2.5
    pillow: 13.0.0
    pyyaml: 6.0.5
    matplotlib: 3.11.2
    imageio: 2.38.2
    imageio-ffmpeg: 0.8.2
    gymnasium: 1.4.0
