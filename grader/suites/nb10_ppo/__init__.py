"""Checks for notebook 10, PPO and the clipped surrogate (rollouts, ratios and learning runs: batches.py)."""

EXERCISES = ("probability_ratio", "clipped_surrogate_loss", "ppo_diagnostics")
