"""Hyperparameters per env and algorithm (YAML, rl-baselines3-zoo style)."""
