"""Checks for notebook 08, SAC (batches, networks and learning runs: cases.py; transitions: nb06_ddpg.batches)."""

EXERCISES = ("squashed_gaussian_sample", "soft_target", "sac_actor_loss", "temperature_loss")
