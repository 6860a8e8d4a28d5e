"""Experiments around the episode loop: eval, bench (and later train/ablate/generalize)."""
