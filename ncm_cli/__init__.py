"""ncm: multi-robot active mapping — simulators, classical planners and NeuralCoMapping."""

__version__ = "0.1.0"
