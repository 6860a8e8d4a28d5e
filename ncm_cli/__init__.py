"""ncm: multi-robot active mapping — simulators, classical planners and NeuralCoMapping."""

__version__ = "0.1.0"

from ncm_cli.envs import register as _register_envs  # noqa: E402  (after __version__: the env module reads nothing from here)

_register_envs()  # gymnasium.make("ncm/Exploration-v0", overrides=[...]) works after `import ncm_cli`
