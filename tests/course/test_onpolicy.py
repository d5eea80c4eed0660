"""The on-policy layer: rollouts of N environments (course/rollout.py), the actor-critic networks
and the rollout loop (course/onpolicy.py), on a tiny environment whose numbers are known by hand."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from course.networks import CategoricalActorCritic, GaussianActorCritic
from course.onpolicy import A2CAgent, A2CConfig, train_a2c
from course.rollout import EnvState, RolloutBuffer, collect, make_vector_env, stagger
from course.envs import spaces
from solutions.nb09_a2c_gae import a2c_loss, gae_advantages, n_step_advantages


@pytest.fixture(autouse=True)
def one_thread():
    # Small networks, batches of N observations: extra torch threads only add overhead (and wait on a busy machine).
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


class Counter(gym.Env):
    """obs = (k, column): k steps into the episode. Reward k + 1 (1, 2, 3, ...). Terminates when k
    reaches ``term_at`` (None: never; a TimeLimit around it truncates instead)."""

    observation_space = gym.spaces.Box(-1e3, 1e3, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, column: int, term_at: int | None):
        self.column, self.term_at, self.k = column, term_at, 0

    def _obs(self):
        return np.array([self.k, self.column], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = 0
        return self._obs(), {}

    def step(self, action):
        reward = float(self.k + 1)
        self.k += 1
        return self._obs(), reward, self.term_at is not None and self.k >= self.term_at, False, {}


def value_of(obs: torch.Tensor) -> torch.Tensor:
    """The hand-made critic: V(k, column) = 10 + k + 100 * column."""
    return 10 + obs[:, 0] + 100 * obs[:, 1]


def tiny_rollout(T: int = 5):
    """Column 0 terminates after 3 steps; column 1 is cut by a time limit after 2."""
    envs = gym.vector.SyncVectorEnv([lambda: Counter(0, term_at=3),
                                     lambda: gym.wrappers.TimeLimit(Counter(1, term_at=None), 2)],
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    obs, _ = envs.reset(seed=0)
    state = EnvState(obs)
    buffer = RolloutBuffer(T, 2, obs_dim=2)
    act = lambda o: (torch.zeros(len(o), dtype=torch.int64), torch.zeros(len(o)), value_of(o))  # noqa: E731
    return collect(envs, state, buffer, act, value_of, lambda a: a.numpy()), buffer


def test_rollout_of_the_tiny_environment_is_right_by_hand():
    r, buffer = tiny_rollout()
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


def test_gae_on_the_tiny_rollout_by_hand():
    r, _ = tiny_rollout()
    adv, ret = gae_advantages(r.rewards, r.values, r.next_values, r.terminated, r.truncated, gamma=0.5, lam=0.5)
    # column 0: deltas -3.5, -3, -9 (terminated: no bootstrap), -3.5, -3; A_t = delta_t + 0.25 A_{t+1} within
    # an episode. Column 1: deltas -53.5, -53 (truncated: bootstraps from V = 112), -53.5, -53, -53.5.
    expected = torch.tensor([[-4.8125, -5.25, -9.0, -4.25, -3.0], [-66.75, -53.0, -66.75, -53.0, -53.5]]).T
    assert torch.allclose(adv, expected)
    assert torch.allclose(ret, adv + r.values)
    # CleanRL's done = terminated or truncated would bootstrap column 1's step 1 from 0: delta 2 - 111
    done = torch.maximum(r.terminated, r.truncated)
    wrong, _ = gae_advantages(r.rewards, r.values, r.next_values, done, done, 0.5, 0.5)
    assert wrong[1, 1] == -109.0


def test_gae_limits_are_td_and_the_n_step_sum():
    r, _ = tiny_rollout()
    args = (r.rewards, r.values, r.next_values, r.terminated, r.truncated, 0.5)
    td, _ = gae_advantages(*args, lam=0.0)
    assert torch.allclose(td, n_step_advantages(*args, n=1))
    mc, _ = gae_advantages(*args, lam=1.0)
    assert torch.allclose(mc, n_step_advantages(*args, n=5))
    # GAE(lambda) = (1 - lambda) sum_k lambda^(k-1) A^(k), the tail's weight on the longest window
    lam, T = 0.7, 5
    mix = sum((1 - lam) * lam ** (k - 1) * n_step_advantages(*args, n=k) for k in range(1, T))
    mix = mix + lam ** (T - 1) * n_step_advantages(*args, n=T)
    assert torch.allclose(gae_advantages(*args, lam=lam)[0], mix, atol=1e-5)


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


def test_categorical_actor_critic_shapes():
    torch.manual_seed(0)
    net = CategoricalActorCritic(4, 3, hidden=(8,))
    obs = torch.randn(5, 4)
    dist = net.dist(obs)
    assert dist.log_prob(torch.tensor([0, 1, 2, 0, 1])).shape == (5,) and net.value(obs).shape == (5,)
    assert torch.allclose(dist.probs, torch.full((5, 3), 1 / 3), atol=0.02)  # near uniform at the start
    assert net.mode(obs).shape == (5,) and net.mode(obs).dtype == torch.int64


def test_gaussian_actor_critic_is_scaled_per_dimension_to_the_box():
    space = gym.spaces.Box(np.array([-2.0, 0.0], np.float32), np.array([2.0, 1.0], np.float32))
    torch.manual_seed(0)
    net = GaussianActorCritic(3, space, hidden=(8,), log_std_init=np.log(0.5))
    obs = torch.randn(6, 3)
    dist = net.dist(obs)
    assert torch.allclose(dist.base_dist.scale, torch.tensor([1.0, 0.25]).expand(6, 2))  # 0.5 * half-width
    assert torch.allclose(net.mode(obs), torch.tensor([0.0, 0.5]), atol=0.05)  # near the box's centre
    a = torch.randn(6, 2)
    by_hand = torch.distributions.Normal(dist.base_dist.loc, dist.base_dist.scale).log_prob(a).sum(-1)
    assert dist.log_prob(a).shape == (6,) and torch.allclose(dist.log_prob(a), by_hand)
    assert dist.entropy().shape == (6,) and net.value(obs).shape == (6,)


def test_a2c_loss_gradients_by_hand():
    log_probs = torch.tensor([-1.0, -2.0], requires_grad=True)
    values = torch.tensor([1.0, 3.0], requires_grad=True)
    entropy = torch.tensor([0.5, 0.7], requires_grad=True)
    loss = a2c_loss(log_probs, values, entropy, torch.tensor([2.0, -1.0]), torch.tensor([2.0, 2.0]), 0.5, 0.01)
    # -(2 * -1 + -1 * -2) / 2 = 0; 0.5 * (1 + 1) / 2 = 0.5; -0.01 * 0.6
    assert torch.isclose(loss, torch.tensor(0.5 - 0.006))
    loss.backward()
    assert torch.allclose(log_probs.grad, torch.tensor([-1.0, 0.5]))
    assert torch.allclose(values.grad, torch.tensor([-0.5, 0.5]))
    assert torch.allclose(entropy.grad, torch.tensor([-0.005, -0.005]))


def test_run_on_policy_counts_steps_and_logs_episodes():
    config = A2CConfig(n_envs=4, n_steps=5, total_steps=2_000, eval_every=1_000, eval_episodes=1)
    r = train_a2c("CartPole-v1", advantages=gae_advantages, loss=a2c_loss, config=config, seed=0,
                  show_progress=False)
    assert r.eval_steps.tolist() == [1_000, 2_000] and len(r.logs["loss"]) == 100
    assert len(r.episode_returns) > 40 and r.episode_ends.max() <= 2_000 and (np.diff(r.episode_ends) >= 0).all()
    assert r.episode_returns.sum() <= 2_000  # CartPole: reward 1 per step, finished episodes only


def test_an_on_policy_run_evaluates_its_final_policy():
    """1 000 steps in rollouts of 4 x 7 = 28 end at 980: the final policy is evaluated there."""
    config = A2CConfig(n_envs=4, n_steps=7, total_steps=1_000, eval_every=500, eval_episodes=1)
    r = train_a2c("CartPole-v1", advantages=gae_advantages, loss=a2c_loss, config=config, seed=0,
                  show_progress=False)
    assert r.eval_steps.tolist() == [504, 980] and len(r.logs["loss"]) == 35


def test_pendulum_rollout_keeps_the_sampled_actions_and_clips_what_the_env_sees():
    agent = A2CAgent(*spaces("Pendulum-v1"), advantages=None, loss=None, config=A2CConfig(log_std_init=1.0))
    actions, log_probs, values = agent.act(torch.zeros(64, 3))
    assert actions.shape == (64, 1) and (actions.abs() > 2).any()  # std 2 * e: samples leave the box
    assert np.all(np.abs(agent.to_env(actions)) <= 2.0) and log_probs.shape == values.shape == (64,)


def test_a2c_learns_cartpole_within_a_step_budget():
    config = A2CConfig(total_steps=40_000, stop_at=475.0)
    r = train_a2c("CartPole-v1", advantages=gae_advantages, loss=a2c_loss, config=config, seed=2,
                  show_progress=False)
    assert r.solved_step is not None, r.eval_returns
