"""Checks for notebook 06, DDPG."""

EXERCISES = ("ou_noise_step", "soft_update", "ddpg_critic_target", "ddpg_actor_loss")
