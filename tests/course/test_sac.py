"""course/sac.py: the squashed-Gaussian actor, SACAgent's update (which networks each step moves), acting by
sampling inside the box, the squashed mean for evaluation, a fixed temperature, and a short training run."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch

from course.envs import spaces
from course.replay import Batch, OffPolicyConfig
from course.sac import LOG_STD_MAX, LOG_STD_MIN, SACAgent, SACConfig, SquashedGaussianActor, train_sac
from solutions import nb08_sac as S

BOX = gym.spaces.Box(low=np.array([-2.0, 0.0], dtype=np.float32), high=np.array([1.0, 3.0], dtype=np.float32))
FUNCTIONS = dict(sample=S.squashed_gaussian_sample, target=S.soft_target, actor_loss=S.sac_actor_loss,
                 temperature_loss=S.temperature_loss, soft_update=S.soft_update)


def _batch(obs_dim=3, act_dim=2, n=64, seed=0) -> Batch:
    g = torch.Generator().manual_seed(seed)
    return Batch(obs=torch.randn(n, obs_dim, generator=g), action=torch.rand(n, act_dim, generator=g),
                 reward=torch.randn(n, generator=g), next_obs=torch.randn(n, obs_dim, generator=g),
                 terminated=torch.zeros(n), truncated=torch.zeros(n))


def _flat(net: torch.nn.Module) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for p in net.parameters()]).clone()


def test_actor_shapes_clamp_and_squashed_mean():
    actor = SquashedGaussianActor(3, BOX, hidden=(16,))
    with torch.no_grad():
        actor.net[-1].bias[2:].fill_(50.0)  # a huge log-std: clamped
    mean, log_std = actor(torch.randn(5, 3))
    assert mean.shape == log_std.shape == (5, 2)
    assert (log_std <= LOG_STD_MAX).all() and (log_std >= LOG_STD_MIN).all()
    a = actor.squashed_mean(torch.randn(7, 3))
    low, high = torch.as_tensor(BOX.low), torch.as_tensor(BOX.high)
    assert a.shape == (7, 2) and (a >= low).all() and (a <= high).all()


def test_one_update_moves_what_it_should_and_logs():
    agent = SACAgent(gym.spaces.Box(-np.inf, np.inf, (3,)), BOX, **FUNCTIONS, seed=0)
    assert not hasattr(agent, "actor_target"), "SAC has no target actor"
    before = {name: _flat(getattr(agent, name)) for name in ("actor", "critic", "critic_target")}
    alpha0 = agent.alpha
    logs = agent.update(_batch())
    assert set(logs) == {"entropy", "temperature_loss", "alpha", "critic_loss", "actor_loss"}
    for name in ("actor", "critic", "critic_target"):
        assert not torch.equal(before[name], _flat(getattr(agent, name))), f"{name} did not move"
    assert agent.alpha != alpha0
    # the target critics moved by the soft update: tau of the way towards the online critics
    tau = agent.config.tau
    expected = (1 - tau) * before["critic_target"] + tau * _flat(agent.critic)
    assert torch.allclose(_flat(agent.critic_target), expected, atol=1e-6)


def test_actor_step_leaves_the_critics_alone():
    agent = SACAgent(gym.spaces.Box(-np.inf, np.inf, (3,)), BOX, **FUNCTIONS, seed=1)
    seen = {}

    def actor_loss(batch, action, log_prob, critic, alpha):
        seen["critic"] = _flat(agent.critic)
        seen["frozen"] = not any(p.requires_grad for p in critic.parameters())
        return S.sac_actor_loss(batch, action, log_prob, critic, alpha)

    agent.actor_loss_fn = actor_loss
    agent.update(_batch())
    assert seen["frozen"], "the critics must be frozen during the actor's step"
    critic_after_actor_step = _flat(agent.critic)
    assert torch.equal(seen["critic"], critic_after_actor_step)
    assert all(p.requires_grad for p in agent.critic.parameters()), "the critics are unfrozen afterwards"


def test_the_target_samples_from_the_online_actor_and_gets_a_grad_alpha():
    agent = SACAgent(gym.spaces.Box(-np.inf, np.inf, (3,)), BOX, **FUNCTIONS, seed=2)
    seen = {}

    def target(batch, next_action, next_log_prob, critic_target, alpha, gamma):
        seen.update(grad_alpha=alpha.requires_grad, critic_target=critic_target is agent.critic_target,
                    action=next_action.clone())
        return S.soft_target(batch, next_action, next_log_prob, critic_target, alpha, gamma)

    agent.target_fn = target
    agent.update(_batch())
    low, high = torch.as_tensor(BOX.low), torch.as_tensor(BOX.high)
    assert seen["grad_alpha"] and seen["critic_target"]
    assert (seen["action"] >= low).all() and (seen["action"] <= high).all()


def test_fixed_alpha_is_not_trained():
    agent = SACAgent(gym.spaces.Box(-np.inf, np.inf, (3,)), BOX, **FUNCTIONS, config=SACConfig(fixed_alpha=0.05),
                     seed=3)
    logs = agent.update(_batch())
    assert "temperature_loss" not in logs and logs["alpha"] == pytest.approx(0.05)
    assert agent.alpha == pytest.approx(0.05)


def test_act_samples_inside_the_box_and_policy_is_the_squashed_mean():
    agent = SACAgent(gym.spaces.Box(-np.inf, np.inf, (3,)), BOX, **FUNCTIONS, seed=4)
    obs = np.array([0.1, -0.3, 0.7], dtype=np.float32)
    acts = np.array([agent.act(obs, step=1) for _ in range(200)])
    assert acts.shape == (200, 2) and (acts >= BOX.low).all() and (acts <= BOX.high).all()
    assert acts.std(axis=0).min() > 0.01, "act explores by sampling"
    p1, p2 = agent.policy(obs), agent.policy(obs)
    assert np.array_equal(p1, p2)
    with torch.no_grad():
        mean, _ = agent.actor(torch.as_tensor(obs)[None])
    expected = (BOX.low + BOX.high) / 2 + (BOX.high - BOX.low) / 2 * np.tanh(mean[0].numpy())
    assert np.allclose(p1, expected, atol=1e-6)


def test_config_is_frozen_and_target_entropy_defaults_to_minus_dim():
    with pytest.raises(dataclasses.FrozenInstanceError):
        SACConfig().tau = 0.1
    agent = SACAgent(*spaces("HalfCheetah-v5"), **FUNCTIONS, seed=0)
    assert agent.target_entropy == -6.0


def test_short_run_on_pendulum():
    torch.set_num_threads(1)
    loop = OffPolicyConfig(total_steps=600, learning_starts=400, eval_every=300, eval_episodes=1, batch_size=32)
    result = train_sac("Pendulum-v1", **FUNCTIONS, loop=loop, seed=0, show_progress=False)
    assert len(result.logs["alpha"]) == 200 and list(result.eval_steps) == [300, 600]
    assert result.logs["alpha"][-1] < 1.0  # the entropy of a fresh policy is above -1: alpha falls from 1
