"""course/rollout.py: rollouts of N environments stepped together, and the rollout loop, on a tiny
environment whose numbers are known by hand (tests/course/conftest.py) and on short CartPole runs."""

from dataclasses import replace

import gymnasium as gym
import numpy as np

from course.a2c import A2C_LOOP, A2CAgent, train_a2c
from course.envs import spaces
from course.rollout import EnvState, RolloutBuffer, collect, make_vector_env, stagger
from solutions.nb09_a2c_gae import a2c_loss, gae_advantages


def test_rollout_of_the_tiny_environment_is_right_by_hand(counter_rollout):
    r, buffer = counter_rollout()
    # every stored step is a real transition: no reward-0 step after an episode end (NEXT_STEP autoreset's)
    assert r.rewards.T.tolist() == [[1, 2, 3, 1, 2], [1, 2, 1, 2, 1]]
    assert r.terminated.T.tolist() == [[0, 0, 1, 0, 0], [0, 0, 0, 0, 0]]
    assert r.truncated.T.tolist() == [[0, 0, 0, 0, 0], [0, 1, 0, 1, 0]]
    assert r.obs[:, :, 0].T.tolist() == [[0, 1, 2, 0, 1], [0, 1, 0, 1, 0]]  # the row after an end starts anew
    assert r.values.T.tolist() == [[10, 11, 12, 10, 11], [110, 111, 110, 111, 110]]
    # V of the real next observation: the final one where an episode ended (13 and 112), not the reset one
    assert r.next_values.T.tolist() == [[11, 12, 13, 11, 12], [111, 112, 111, 112, 111]]
    assert buffer.phase.T.tolist() == [[0, 1, 2, 0, 1], [0, 1, 0, 1, 0]]
    assert r.flat().obs.shape == (10, 2) and r.flat().rewards[:2].tolist() == [1, 1]  # row-major: t, then i


def test_vector_env_resets_in_the_same_step_and_seeds_each_worker():
    envs = make_vector_env("CartPole-v1", 3, seed=7)
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    obs, _ = envs.reset()
    again, _ = make_vector_env("CartPole-v1", 3, seed=7).reset()
    assert np.array_equal(obs, again) and not np.array_equal(obs[0], obs[1])


def test_stagger_puts_the_workers_at_different_steps_of_their_episodes():
    envs = make_vector_env("CartPole-v1", 8, seed=0)
    state = EnvState(envs.reset()[0])
    stagger(envs, state, 40, np.random.default_rng(0))
    assert len(set(state.phase.tolist())) >= 5
    buffer = RolloutBuffer(4, 8, 4)
    agent = A2CAgent(*spaces("CartPole-v1"), advantages=None, loss=None)
    collect(envs, state, buffer, agent.act, agent.value, agent.to_env)
    assert len(set(buffer.phase[0].tolist())) >= 5  # still apart after collecting


def test_run_on_policy_counts_steps_and_logs_episodes():
    loop = replace(A2C_LOOP, n_envs=4, n_steps=5, total_steps=2_000, eval_every=1_000, eval_episodes=1)
    r = train_a2c("CartPole-v1", advantages=gae_advantages, loss=a2c_loss, loop=loop, seed=0,
                  show_progress=False)
    assert r.eval_steps.tolist() == [1_000, 2_000] and len(r.logs["loss"]) == 100
    assert len(r.episode_returns) > 40 and r.episode_ends.max() <= 2_000 and (np.diff(r.episode_ends) >= 0).all()
    assert r.episode_returns.sum() <= 2_000  # CartPole: reward 1 per step, finished episodes only


def test_an_on_policy_run_evaluates_its_final_policy():
    """1 000 steps in rollouts of 4 x 7 = 28 end at 980: the final policy is evaluated there."""
    loop = replace(A2C_LOOP, n_envs=4, n_steps=7, total_steps=1_000, eval_every=500, eval_episodes=1)
    r = train_a2c("CartPole-v1", advantages=gae_advantages, loss=a2c_loss, loop=loop, seed=0,
                  show_progress=False)
    assert r.eval_steps.tolist() == [504, 980] and len(r.logs["loss"]) == 35
