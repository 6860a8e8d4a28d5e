"""Episode logs: one MCAP file per episode that opens in Foxglove, and ``ncm replay``.

- ``McapEpisodeLogger(path, cfg, seed=, scene_spec=)``: an episode observer (see
  ``ncm_cli.episode.EpisodeObserver``) that writes the log.
- ``run_logged_episode(cfg, scene_spec, seed, path)``: ``run_episode`` with that logger.
- ``episode_log_path(run_dir, scene_spec, planner, seed)``: where ``ncm eval`` puts each log.
- ``read_log(path)``: the log back as an ``EpisodeLog`` (whole or truncated).
- ``replay_cli(path, video, png, step, console)``: the ``ncm replay`` command.
"""

from ncm_cli.logs.reader import EpisodeLog, GridFrame, read_log
from ncm_cli.logs.replay import replay_cli
from ncm_cli.logs.writer import McapEpisodeLogger, episode_log_path, run_logged_episode

__all__ = ["EpisodeLog", "GridFrame", "McapEpisodeLogger", "episode_log_path", "read_log", "replay_cli", "run_logged_episode"]
