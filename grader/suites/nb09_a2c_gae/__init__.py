"""Checks for notebook 09, A2C and GAE (rollouts and networks: rollouts.py)."""

EXERCISES = ("n_step_advantages", "gae_advantages", "a2c_loss")
