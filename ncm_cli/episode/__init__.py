"""One episode: scene -> sim -> mapping -> frontiers -> global planner -> local planner ->: see ``loop.py``."""

from ncm_cli.episode.loop import (  # noqa: F401
    EpisodeResult,
    EpisodeObserver,
    map_geometry,
    resample_mask,
    max_steps_for,
    cycle_rewards,
    FRONTIER_REACHABILITY,
    frontier_reachability,
    check_episode_config,
    episode_rngs,
    check_starts,
    Episode,
    run_episode,
    GivenUpGoals,
)

__all__ = ['EpisodeResult', 'EpisodeObserver', 'map_geometry', 'resample_mask', 'max_steps_for', 'cycle_rewards', 'FRONTIER_REACHABILITY', 'frontier_reachability', 'check_episode_config', 'episode_rngs', 'check_starts', 'Episode', 'run_episode', 'GivenUpGoals']
