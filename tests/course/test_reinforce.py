"""course/reinforce.py: the flat episode batch (worker by worker, the batch's end a truncation) and the
agent built from the student's functions, on a tiny environment whose numbers are known by hand and on
short CartPole and Pendulum runs."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from course.envs import spaces
from course.reinforce import REINFORCE_LOOP, ReinforceAgent, ReinforceConfig, episode_batch, train_reinforce
from course.rollout import EnvState, RolloutBuffer, collect, make_vector_env
from solutions.nb04_reinforce import normalized_advantages, reinforce_loss, reward_to_go


def tiny_batch(counter_rollout):
    """The conftest's tiny rollout (T = 5) with the critic V(k, column) = 10 + k, and its episode batch."""
    rollout, _ = counter_rollout(lambda obs: 10 + obs[:, 0])
    return rollout, episode_batch(rollout)


def test_episode_batch_lays_out_worker_by_worker(counter_rollout):
    rollout, batch = tiny_batch(counter_rollout)
    assert batch.rewards.tolist() == [1, 2, 3, 1, 2, 1, 2, 1, 2, 1]  # column 0, then column 1
    assert batch.obs[:, 1].tolist() == [0] * 5 + [1] * 5
    assert batch.terminated.tolist() == [0, 0, 1, 0, 0, 0, 0, 0, 0, 0]
    # column 0's last step is cut by the batch's end; column 1 by its time limit at t = 1, 3 and the end
    assert batch.truncated.tolist() == [0, 0, 0, 0, 1, 0, 1, 0, 1, 1]
    # next_values: V of the real next observation (k + 1), also where an episode ended
    assert batch.next_values.tolist() == [11, 12, 13, 11, 12, 11, 12, 11, 12, 11]
    assert rollout.truncated[-1, 0] == 0, "the rollout itself is left as it was"


def test_reward_to_go_on_the_tiny_batch(counter_rollout):
    _, batch = tiny_batch(counter_rollout)
    G = reward_to_go(batch.rewards, batch.terminated, batch.truncated, batch.next_values, 0.5)
    # column 0: 1 + 0.5 (2 + 0.5 * 3) = 2.75, 3.5, 3 (terminated); then 1 + 0.5 (2 + 0.5 * 12) = 5, 8
    assert torch.allclose(G[:5], torch.tensor([2.75, 3.5, 3.0, 5.0, 8.0]))
    # column 1: each 2-step episode: 1 + 0.5 (2 + 0.5 * 12) = 5, 2 + 0.5 * 12 = 8; the last step 1 + 0.5 * 11
    assert torch.allclose(G[5:], torch.tensor([5.0, 8.0, 5.0, 8.0, 6.5]))


def test_baseline_needs_the_advantages_function():
    with pytest.raises(ValueError):
        ReinforceAgent(*spaces("CartPole-v1"), reward_to_go=reward_to_go, loss=reinforce_loss,
                       config=ReinforceConfig(baseline=True))


@pytest.mark.parametrize("baseline", [False, True])
def test_short_cartpole_run(baseline):
    loop = replace(REINFORCE_LOOP, total_steps=2048, eval_every=1024, eval_episodes=1)
    result = train_reinforce("CartPole-v1", reward_to_go=reward_to_go, loss=reinforce_loss,
                             advantages=normalized_advantages, config=ReinforceConfig(baseline=baseline), loop=loop,
                             seed=0, show_progress=False)
    assert len(result.eval_returns) == 2 and len(result.episode_returns) > 10
    assert set(result.logs) >= {"policy_loss", "value_loss", "entropy"}


def test_the_update_moves_the_critic_only_through_its_own_loss():
    """With the weights detached (the exercises' contract), the critic's gradient is the value loss's alone."""
    agent = ReinforceAgent(*spaces("CartPole-v1"), reward_to_go=reward_to_go, loss=reinforce_loss,
                           advantages=normalized_advantages, config=ReinforceConfig(value_coef=0.0, lr=1e-2), seed=0)
    envs = make_vector_env("CartPole-v1", 4, 0)
    state = EnvState(envs.reset()[0])
    rollout = collect(envs, state, RolloutBuffer(32, 4, 4), agent.act, agent.value, agent.to_env)
    envs.close()
    critic = [p.clone() for p in agent.net.critic.parameters()]
    actor = [p.clone() for p in agent.net.actor.parameters()]
    agent.update(rollout)
    assert all(torch.equal(a, b) for a, b in zip(critic, agent.net.critic.parameters())), "value_coef = 0"
    assert any(not torch.equal(a, b) for a, b in zip(actor, agent.net.actor.parameters()))


def test_gaussian_policy_plays_its_clipped_mean():
    agent = ReinforceAgent(*spaces("Pendulum-v1"), reward_to_go=reward_to_go, loss=reinforce_loss,
                           advantages=normalized_advantages, seed=0)
    obs = np.array([1.0, 0.0, 0.5], dtype=np.float32)
    action = agent.policy(obs)
    mean = agent.net.mode(torch.as_tensor(obs)[None])[0].detach().numpy()
    assert action.shape == (1,) and np.allclose(action, np.clip(mean, -2, 2))
    result = train_reinforce("Pendulum-v1", reward_to_go=reward_to_go, loss=reinforce_loss,
                             advantages=normalized_advantages, loop=replace(REINFORCE_LOOP, total_steps=1024, eval_every=10**9),
                             seed=0, show_progress=False)
    assert np.isfinite(result.logs["policy_loss"]).all()
