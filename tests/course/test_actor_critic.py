"""course/actor_critic.py: the base of the rollout loop's agents -- sampling, clipping to the box, evaluation's
action and one clipped gradient step."""

import functools

import numpy as np
import pytest
import torch

from course.actor_critic import ActorCriticAgent
from course.envs import spaces


def agent_for(env_id, lr=1e-3, **kwargs):
    settings = dict(hidden=(16, 16), log_std_init=0.0) | kwargs
    return ActorCriticAgent(*spaces(env_id), **settings, optimizer=functools.partial(torch.optim.SGD, lr=lr), seed=0)


def test_pendulum_rollout_keeps_the_sampled_actions_and_clips_what_the_env_sees():
    agent = agent_for("Pendulum-v1", log_std_init=1.0)
    actions, log_probs, values = agent.act(torch.zeros(64, 3))
    assert actions.shape == (64, 1) and (actions.abs() > 2).any()  # std 2 * e: samples leave the box
    assert np.all(np.abs(agent.to_env(actions)) <= 2.0) and log_probs.shape == values.shape == (64,)


def test_discrete_policy_plays_the_most_likely_action_and_sampling_is_seeded():
    a, b = agent_for("CartPole-v1"), agent_for("CartPole-v1")
    obs = torch.randn(32, 4)
    assert torch.equal(a.act(obs)[0], b.act(obs)[0])  # the same seed, the same sampled actions
    probs = a.net.dist(obs[:1]).probs[0]
    assert a.policy(obs[0].numpy()) == int(probs.argmax())


def test_step_clips_the_gradient_to_max_grad_norm():
    agent = agent_for("CartPole-v1", lr=1.0)  # SGD with lr 1: the step is minus the (clipped) gradient
    before = [p.detach().clone() for p in agent.net.parameters()]
    agent.step(1_000 * sum(p.sum() for p in agent.net.parameters()), max_grad_norm=0.5)
    moved = torch.cat([(p.detach() - b).flatten() for p, b in zip(agent.net.parameters(), before)])
    assert torch.isclose(moved.norm(), torch.tensor(0.5), rtol=1e-4)


def test_update_is_the_algorithms_own():
    with pytest.raises(NotImplementedError):
        agent_for("CartPole-v1").update(None)
