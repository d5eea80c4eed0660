"""course/ppo.py: PPO's agent of the rollout loop -- its epochs and minibatches, what it hands the student's
functions, its schedules and early stop, and (with the reference solutions) that it learns CartPole.

The learning check's budget (grader/suites/nb10_ppo/cases.py, 60k steps) was measured with::

    train_ppo("CartPole-v1", ratio=probability_ratio, surrogate=clipped_surrogate_loss,
              diagnostics=ppo_diagnostics, loop=replace(PPO_LOOP, total_steps=60_000, stop_at=475.0), seed=s)

for s = 0..9, one at a time, nice'd, on a loaded 2-core machine: the first evaluation at 475 came at the
steps listed in ``MEASURED_SOLVE_STEPS`` below (median 20k, at most 40k; CPU time 2-17 s per run, load
average about 9). The check uses seeds 0-2 (20k, 40k, 15k) and gives them 60k.
"""

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from course.envs import spaces
from course.gae import gae
from course.ppo import PPO_LOOP, PPOAgent, PPOConfig, train_ppo
from course.rollout import EnvState, RolloutBuffer, collect, make_vector_env
from solutions.nb10_ppo import clipped_surrogate_loss, ppo_diagnostics, probability_ratio


def rollout_for(agent, env_id="CartPole-v1", n_envs=4, n_steps=16):
    envs = make_vector_env(env_id, n_envs, 0)
    buffer = RolloutBuffer(n_steps, n_envs, envs.single_observation_space.shape[0], envs.single_action_space.shape)
    rollout = collect(envs, EnvState(envs.reset()[0]), buffer, agent.act, agent.value, agent.to_env)
    envs.close()
    return rollout


def test_config_is_frozen_and_rl_zoo():
    c = PPOConfig()
    with pytest.raises(Exception):
        c.n_epochs = 3  # type: ignore[misc]
    assert (PPO_LOOP.n_envs, PPO_LOOP.n_steps) == (8, 32)
    assert (c.n_epochs, c.batch_size, c.gamma, c.gae_lambda) == (20, 256, 0.98, 0.8)
    assert (c.lr, c.clip_eps, c.entropy_coef, c.anneal) == (1e-3, 0.2, 0.0, True)


def test_update_runs_m_epochs_of_minibatches_against_the_stored_log_probs():
    calls = []

    def ratio(new, old):
        calls.append((new.detach().clone(), old.clone()))
        return probability_ratio(new, old)

    config = PPOConfig(n_epochs=3, batch_size=24)
    agent = PPOAgent(*spaces("CartPole-v1"), ratio=ratio, surrogate=clipped_surrogate_loss,
                     diagnostics=ppo_diagnostics, config=config, total_steps=10_000, seed=0)
    rollout = rollout_for(agent)  # B = 64: minibatches of 24, 24, 16
    logs = agent.update(rollout)
    assert len(calls) == 3 * 3 and [len(c[0]) for c in calls[:3]] == [24, 24, 16]
    first_new, first_old = calls[0]
    assert torch.allclose(first_new, first_old, atol=1e-6), "the first step is on the collecting policy: rho = 1"
    assert not torch.allclose(calls[-1][0], calls[-1][1]), "later steps see a moved policy"
    stored = set(rollout.log_probs.reshape(-1).tolist())
    assert all(set(old.tolist()) <= stored for _, old in calls), "old log-probs are the rollout's"
    assert logs["epochs"] == 3 and logs["approx_kl"] > 0 and 0 <= logs["clip_fraction"] <= 1


def test_advantages_are_the_course_gae_standardised_per_minibatch():
    seen = []

    def surrogate(rho, advantages, eps):
        seen.append(advantages.clone())
        return clipped_surrogate_loss(rho, advantages, eps)

    config = PPOConfig(n_epochs=1, batch_size=64, anneal=False)
    agent = PPOAgent(*spaces("CartPole-v1"), ratio=probability_ratio, surrogate=surrogate, config=config,
                     total_steps=10_000, seed=0)
    rollout = rollout_for(agent)
    agent.update(rollout)
    adv = gae(rollout.rewards, rollout.values, rollout.next_values, rollout.terminated, rollout.truncated,
              0.98, 0.8)[0].reshape(-1)
    (got,) = seen
    # one minibatch of the whole rollout, shuffled: the same standardised numbers, in some order
    expected = ((adv - adv.mean()) / (adv.std() + 1e-8)).sort().values
    assert torch.allclose(got.sort().values, expected, atol=1e-5)


def test_schedules_and_no_clip():
    eps_seen = []
    surrogate = lambda rho, a, eps: (eps_seen.append(eps), clipped_surrogate_loss(rho, a, eps))[1]  # noqa: E731
    config = PPOConfig(n_epochs=1, batch_size=64)
    agent = PPOAgent(*spaces("CartPole-v1"), ratio=probability_ratio, surrogate=surrogate, config=config,
                     total_steps=128, seed=0)
    first = agent.update(rollout_for(agent))
    second = agent.update(rollout_for(agent))
    assert (first["lr"], first["clip_eps"]) == (1e-3, 0.2)
    assert math.isclose(second["lr"], 0.5e-3) and math.isclose(second["clip_eps"], 0.1)  # half-way through 128 steps
    none = PPOAgent(*spaces("CartPole-v1"), ratio=probability_ratio, surrogate=surrogate,
                    config=PPOConfig(n_epochs=1, clip_eps=None), total_steps=128, seed=0)
    assert none.update(rollout_for(none))["clip_eps"] == math.inf and eps_seen[-1] == math.inf


def test_target_kl_stops_the_epochs():
    config = PPOConfig(n_epochs=50, batch_size=16, lr=3e-3, target_kl=1e-4, anneal=False)
    agent = PPOAgent(*spaces("CartPole-v1"), ratio=probability_ratio, surrogate=clipped_surrogate_loss,
                     diagnostics=ppo_diagnostics, config=config, seed=0)
    assert agent.update(rollout_for(agent))["epochs"] < 50
    with pytest.raises(ValueError):
        PPOAgent(*spaces("CartPole-v1"), ratio=probability_ratio, surrogate=clipped_surrogate_loss, config=config)


def test_gaussian_policy_updates_on_pendulum():
    agent = PPOAgent(*spaces("Pendulum-v1"), ratio=probability_ratio, surrogate=clipped_surrogate_loss,
                     diagnostics=ppo_diagnostics, config=PPOConfig(n_epochs=2, batch_size=32), seed=0)
    before = agent.net.log_std.detach().clone()
    logs = agent.update(rollout_for(agent, "Pendulum-v1"))
    assert np.isfinite(list(logs.values())).all() and not torch.equal(before, agent.net.log_std)


# the first evaluation step at 475 per seed 0..9 (see the module docstring); None: not within 60k
MEASURED_SOLVE_STEPS = (20224, 40192, 15104, 20224, 25088, 5120, 10240, 15104, 30208, 30208)


def test_learns_cartpole_quickly():
    # seed 5, the quickest of the ten measured (its first evaluation, at 5120 steps, already reached 500)
    result = train_ppo("CartPole-v1", ratio=probability_ratio, surrogate=clipped_surrogate_loss,
                       loop=replace(PPO_LOOP, total_steps=60_000, stop_at=475.0), seed=5, show_progress=False)
    assert result.solved_step is not None and result.solved_step <= 15_000
