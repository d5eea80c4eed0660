"""Checks for notebook 04, REINFORCE (episode batches, networks and learning runs: batches.py)."""

EXERCISES = ("reward_to_go", "reinforce_loss", "normalized_advantages")
