"""course/replay.py: the replay buffer and the replay loop that fills it."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from course.replay import OffPolicyConfig, ReplayBuffer, random_action, run_off_policy


def test_replay_buffer_overwrites_the_oldest_and_keeps_flags_apart():
    buf = ReplayBuffer(3, obs_dim=2)
    for i in range(5):
        buf.add([i, i], i % 2, float(i), [i + 1, i + 1], terminated=i == 3, truncated=i == 4)
    assert len(buf) == 3
    assert sorted(buf.reward.tolist()) == [2.0, 3.0, 4.0]  # 0 and 1 were overwritten
    batch = buf.batch(np.arange(3))
    assert batch.obs.dtype == torch.float32 and batch.obs.shape == (3, 2)
    assert batch.action.dtype == torch.int64 and batch.action.shape == (3,)
    by_reward = {float(r): (float(te), float(tr)) for r, te, tr in zip(batch.reward, batch.terminated, batch.truncated)}
    assert by_reward == {2.0: (0.0, 0.0), 3.0: (1.0, 0.0), 4.0: (0.0, 1.0)}


def test_replay_buffer_samples_only_what_is_stored():
    buf = ReplayBuffer(100, obs_dim=1, action_shape=(2,), seed=0)
    with pytest.raises(ValueError, match="empty"):
        buf.sample(4)
    for i in range(10):
        buf.add([i], [i, -i], 0.0, [i], False, False)
    batch = buf.sample(1000)
    assert batch.action.shape == (1000, 2) and batch.action.dtype == torch.float32
    assert set(batch.obs[:, 0].long().tolist()) == set(range(10))  # uniform over the 10 stored rows


def test_random_action_matches_the_space():
    rng = np.random.default_rng(0)
    assert random_action(gym.spaces.Discrete(3), rng) in (0, 1, 2)
    a = random_action(gym.spaces.Box(-2.0, 2.0, (2,)), rng)
    assert a.dtype == np.float32 and a.shape == (2,) and np.all(np.abs(a) <= 2)


class CountingAgent:
    """The smallest OffPolicyAgent: random actions, counts of what the loop asked for."""

    def __init__(self):
        self.acts, self.updates, self.episodes, self.rng = [], 0, 0, np.random.default_rng(0)

    def act(self, obs, step):
        self.acts.append(step)
        return int(self.rng.integers(2))

    def policy(self, obs):
        return 0

    def update(self, batch):
        self.updates += 1
        assert batch.obs.shape == (8, 4)
        return {"n": float(self.updates)}

    def episode_start(self):
        self.episodes += 1


def test_replay_loop_follows_its_schedule():
    agent = CountingAgent()
    loop = OffPolicyConfig(total_steps=120, buffer_size=500, batch_size=8, learning_starts=40, train_every=4,
                           gradient_steps=3, eval_every=60, eval_episodes=1)
    r = run_off_policy("CartPole-v1", agent, loop, seed=0, show_progress=False)
    assert agent.acts == list(range(41, 121))  # the agent acts only after the warm-up
    assert agent.updates == (120 - 40) // 4 * 3 == len(r.logs["n"])
    assert agent.episodes == len(r.episode_returns) + 1  # one at the start, one after each episode
    assert r.eval_steps.tolist() == [60, 120] and len(r.buffer) == 120
    assert r.update_seconds <= r.train_seconds


@pytest.mark.parametrize("seed", [0, 1])
def test_replay_loop_is_reproducible(seed):
    loop = OffPolicyConfig(total_steps=60, learning_starts=60, eval_every=60, eval_episodes=1)
    a, b = (run_off_policy("CartPole-v1", CountingAgent(), loop, seed=seed, show_progress=False) for _ in range(2))
    np.testing.assert_array_equal(a.buffer.action, b.buffer.action)
    np.testing.assert_array_equal(a.episode_returns, b.episode_returns)
