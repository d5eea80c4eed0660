"""Checks for notebook 03, deep Q-networks (DQN, Double DQN, prioritized replay)."""

EXERCISES = ("linear_epsilon", "dqn_target", "double_dqn_target", "dqn_loss", "prioritized_sampling")
