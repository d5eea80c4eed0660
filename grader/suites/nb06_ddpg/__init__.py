"""Checks for notebook 06, DDPG."""

EXERCISES = ("ou_noise_step", "soft_update", "ddpg_critic_target", "ddpg_actor_loss")

# The arguments an exercise may change in place (anything else a call changes spoils that check):
# the OU step draws from the rng; the soft update moves the target network.
MAY_MODIFY = {"ou_noise_step": ("rng",), "soft_update": ("target",)}
