"""Residual RL agents."""
