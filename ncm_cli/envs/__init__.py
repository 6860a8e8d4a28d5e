"""Gymnasium environments. ``import ncm_cli`` registers ``ncm/Exploration-v0``
(``ExplorationEnv`` in exploration.py, described in docs/gym.md)."""

ENV_ID = "ncm/Exploration-v0"
ENTRY_POINT = "ncm_cli.envs.exploration:ExplorationEnv"


def register() -> None:
    """Register the env with Gymnasium once; the entry point is a string, so nothing of the
    episode loop is imported until ``gymnasium.make`` builds one."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT)
