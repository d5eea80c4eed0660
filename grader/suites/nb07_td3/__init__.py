"""Checks for notebook 07, TD3 (batches and networks: grader.suites.nb06_ddpg.batches)."""

EXERCISES = ("td3_target", "twin_critic_loss", "update_actor_now")
