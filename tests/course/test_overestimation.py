"""course/overestimation.py: the Monte Carlo "true value" really is the policy's return from the
replayed state, the estimate really is the critic's, and the experiment's arrays have the
documented shapes."""

import numpy as np
import pytest
import torch

from course.envs import get_sim_state, make_env, set_sim_state, spaces
from course.ddpg import DDPGAgent
from course.overestimation import (BiasProbe, EnvPool, PendulumPool, plot_bias, policy_returns,
                                   run_bias_experiment, truncation_bound)
from course.replay import OffPolicyConfig, ReplayBuffer, run_off_policy
from course.td3 import TD3Agent, TD3Config

GAMMA = 0.99


def td3_agent(env_id="Pendulum-v1", seed=0, **config):
    # Only acting and value_estimate are used here: the update functions are never called.
    return TD3Agent(*spaces(env_id), target=None, critic_loss=None, delay_rule=None, actor_loss=None,
                    soft_update=None, config=TD3Config(**config), seed=seed)


def ddpg_agent(env_id="Pendulum-v1", seed=0):
    return DDPGAgent(*spaces(env_id), ou_step=None, soft_update=None, critic_target=None, actor_loss=None,
                     seed=seed)


def pendulum_episode(agent, n_steps, seed=3):
    """Follow the agent's deterministic policy from a reset for n_steps steps (through
    env.unwrapped, so past the time limit); per step: the buffer row, the sim state, the reward."""
    env = make_env("Pendulum-v1", seed=seed)
    obs, _ = env.reset()
    buffer = ReplayBuffer(n_steps, 3, (1,), sim_state_dim=2)
    rewards = []
    for _ in range(n_steps):
        action = agent.policy(obs)
        state = get_sim_state(env)
        next_obs, reward, terminated, _, _ = env.unwrapped.step(action)
        buffer.add(obs, action, reward, next_obs, terminated, False, state)
        rewards.append(reward)
        obs = next_obs
    return buffer, np.array(rewards)


def discounted_tails(rewards, start, horizon, gamma=GAMMA):
    return np.array([np.sum(gamma ** np.arange(horizon) * rewards[t:t + horizon]) for t in start])


def test_true_value_is_the_return_of_continuing_the_episode():
    agent = td3_agent(seed=1)
    horizon, n_states = 120, 16
    buffer, rewards = pendulum_episode(agent, n_states + horizon)
    buffer.size = n_states  # probe only the first 16 rows: each has `horizon` real steps after it
    probe = BiasProbe("Pendulum-v1", n_states=n_states, horizon=horizon, seed=0)
    probe(500, agent, buffer)
    idx = probe.indices[0]
    assert sorted(idx.tolist()) == list(range(n_states)), "the probe must draw distinct states"
    expected = discounted_tails(rewards, idx, horizon)
    np.testing.assert_allclose(probe.true_values[0], expected, rtol=1e-7)
    assert probe.steps == [500] and probe.mean_true[0] == pytest.approx(expected.mean())


def test_vectorised_pendulum_matches_the_real_environments():
    rng = np.random.default_rng(0)
    states = np.stack([rng.uniform(-np.pi, np.pi, 12), rng.uniform(-8, 8, 12)], axis=1)  # (12, 2)
    policy = lambda obs: np.clip(3 * obs[:, 1:2] - obs[:, 2:3], -2, 2).astype(np.float32)  # saturates often
    fast = policy_returns(PendulumPool("Pendulum-v1", 12), policy, states, GAMMA, 200)
    slow = policy_returns(EnvPool("Pendulum-v1", 12), policy, states, GAMMA, 200)
    np.testing.assert_allclose(fast, slow, rtol=1e-7)


def test_truncation_error_within_its_bound():
    agent = td3_agent(seed=2)
    rng = np.random.default_rng(1)
    states = np.stack([rng.uniform(-np.pi, np.pi, 32), rng.uniform(-1, 1, 32)], axis=1)
    pool = PendulumPool("Pendulum-v1", 32)
    policy = agent.policy
    short, long = (policy_returns(pool, policy, states, GAMMA, h) for h in (200, 1000))
    gap = np.abs(long - short)
    assert gap.max() <= truncation_bound(GAMMA, 200, 16.2736) + 1e-6
    assert gap.max() > 0  # the bound is not vacuous: this untrained policy keeps losing reward


class Terminating:
    """A pool of three 'environments' whose rewards are 1 per step and that end after 2, 5, never."""

    def __init__(self):
        self.t = 0

    def __len__(self):
        return 3

    def restore(self, sim_states):
        self.t = 0
        return np.zeros((3, 1), dtype=np.float32)

    def step(self, actions, active):
        self.t += 1
        terminated = np.array([self.t >= 2, self.t >= 5, False])
        return np.zeros((3, 1), dtype=np.float32), active.astype(float), terminated


def test_rollout_stops_at_termination():
    returns = policy_returns(Terminating(), lambda obs: np.zeros((3, 1)), np.zeros((3, 1)), 0.5, 10)
    np.testing.assert_allclose(returns, [1 + 0.5, sum(0.5 ** k for k in range(5)), sum(0.5 ** k for k in range(10))])


def set_output_bias(critic, value):
    # A critic that returns `value` everywhere: zero last-layer weights, constant bias.
    last = critic.net[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.fill_(value)


@pytest.mark.parametrize("make_agent", [td3_agent, ddpg_agent], ids=["TD3", "DDPG"])
def test_estimate_is_the_critics_value_of_the_policys_action(make_agent):
    agent = make_agent(seed=4)
    buffer, _ = pendulum_episode(agent, 40)
    probe = BiasProbe("Pendulum-v1", n_states=10, horizon=5, seed=0)
    probe(40, agent, buffer)
    obs = torch.from_numpy(buffer.obs[probe.indices[0]])
    critic = agent.critic.q1 if isinstance(agent, TD3Agent) else agent.critic
    with torch.no_grad():
        expected = critic(obs, agent.actor(obs)).numpy()
    np.testing.assert_allclose(probe.estimates[0], expected, rtol=1e-6)

    if isinstance(agent, TD3Agent):  # Q1, not the minimum or the mean of the twins
        set_output_bias(agent.critic.q1, 7.0)
        set_output_bias(agent.critic.q2, -3.0)
    else:
        set_output_bias(agent.critic, 7.0)
    probe(41, agent, buffer)
    np.testing.assert_allclose(probe.estimates[1], 7.0)


def test_probe_discounts_like_the_agent():
    agent = td3_agent(seed=5, gamma=0.9)
    buffer, rewards = pendulum_episode(agent, 30)
    buffer.size = 10
    probe = BiasProbe("Pendulum-v1", n_states=10, horizon=20, seed=0)
    probe(1, agent, buffer)
    np.testing.assert_allclose(probe.true_values[0], discounted_tails(rewards, probe.indices[0], 20, 0.9), rtol=1e-7)


def test_probe_needs_simulator_states():
    buffer = ReplayBuffer(10, 3, (1,))
    buffer.add(np.zeros(3), np.zeros(1), 0.0, np.zeros(3), False, False)
    with pytest.raises(ValueError, match="record_sim_state"):
        BiasProbe("Pendulum-v1", n_states=2, horizon=2)(1, td3_agent(), buffer)


def test_restoring_halfcheetah_reproduces_the_observation_and_the_next_step():
    env = make_env("HalfCheetah-v5", seed=0)
    obs, _ = env.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):
        obs, *_ = env.step(rng.uniform(-1, 1, 6))
    state, action = get_sim_state(env), rng.uniform(-1, 1, 6)
    next_obs, reward, *_ = env.step(action)

    other = make_env("HalfCheetah-v5", seed=123)
    other.reset()
    np.testing.assert_array_equal(set_sim_state(other, state), obs)
    restored_next, restored_reward, *_ = other.unwrapped.step(action)
    np.testing.assert_allclose(restored_next, next_obs, rtol=1e-6, atol=1e-8)
    assert restored_reward == pytest.approx(reward, abs=1e-6)

    pool = EnvPool("HalfCheetah-v5", 2)
    np.testing.assert_allclose(pool.restore(np.stack([state, state])), np.stack([obs, obs]).astype(np.float32))


class NoUpdates(TD3Agent):
    def update(self, batch):
        return {}


def test_run_bias_experiment_shapes_and_plot():
    def trainer(env_id, *, seed, loop, callback, show_progress, desc):
        assert loop.record_sim_state and loop.callback_every == 100
        agent = NoUpdates(*spaces(env_id), target=None, critic_loss=None, delay_rule=None, actor_loss=None,
                          soft_update=None, seed=seed)
        return run_off_policy(env_id, agent, loop, seed=seed, callback=callback, show_progress=False, desc=desc)

    loop = OffPolicyConfig(total_steps=300, learning_starts=100, eval_every=300, eval_episodes=1)
    exp = run_bias_experiment("Pendulum-v1", {"A": trainer, "B": trainer}, [0, 1], loop=loop, measure_every=100,
                              n_states=8, horizon=30, show_progress=False)
    np.testing.assert_array_equal(exp.steps, [100, 200, 300])
    for name in ("A", "B"):
        assert exp.estimate[name].shape == exp.true_value[name].shape == (2, 3)
        assert exp.mean_bias(name, from_step=200).shape == (2,)
        assert exp.runs[name][0].buffer is None and len(exp.probes[name]) == 2
    np.testing.assert_allclose(exp.estimate["A"], exp.estimate["B"])  # same seeds, same (untrained) agents
    ax = plot_bias(exp)
    assert len(ax.get_lines()) == 4 and {line.get_linestyle() for line in ax.get_lines()} == {"-", "--"}
