"""course/ddpg.py: DDPG's exploration (OU noise in units of the half-width, clipped into the box, restarted
each episode) and one update (the critic's regression, the actor's step, the soft updates)."""

import numpy as np
import torch

from course.ddpg import DDPGAgent, DDPGConfig
from course.envs import spaces
from course.replay import ReplayBuffer
from solutions import nb06_ddpg

FUNCTIONS = dict(ou_step=nb06_ddpg.ou_noise_step, soft_update=nb06_ddpg.soft_update,
                 critic_target=nb06_ddpg.ddpg_critic_target, actor_loss=nb06_ddpg.ddpg_actor_loss)


def test_exploration_stays_in_the_box_and_the_noise_restarts_each_episode():
    agent = DDPGAgent(*spaces("Pendulum-v1"), **FUNCTIONS, config=DDPGConfig(sigma=5.0, hidden=(16, 16)), seed=0)
    obs = np.zeros(3, dtype=np.float32)
    actions = np.array([agent.act(obs, step) for step in range(1, 51)])  # (50, 1)
    assert actions.dtype == np.float32 and np.all(np.abs(actions) <= 2.0)
    assert np.isclose(np.abs(actions).max(), 2.0)  # large noise: clipped at the box's edge
    assert np.any(agent.noise_state != 0)
    agent.episode_start()
    assert np.all(agent.noise_state == 0) and np.allclose(agent.policy(obs), agent.actor(torch.zeros(3)).detach())


def test_one_update_trains_both_networks_and_moves_the_targets_by_tau():
    config = DDPGConfig(hidden=(16, 16), tau=0.5)
    agent = DDPGAgent(*spaces("Pendulum-v1"), **FUNCTIONS, config=config, seed=0)
    buffer = ReplayBuffer(64, obs_dim=3, action_shape=(1,), seed=0)
    rng = np.random.default_rng(0)
    for _ in range(64):
        buffer.add(rng.normal(size=3), rng.uniform(-2, 2, size=1), rng.normal(), rng.normal(size=3), False, False)
    actor, critic = ([p.detach().clone() for p in net.parameters()] for net in (agent.actor, agent.critic))
    target = [p.detach().clone() for p in agent.actor_target.parameters()]
    logs = agent.update(buffer.sample(32))
    assert set(logs) == {"critic_loss", "actor_loss"} and np.isfinite(list(logs.values())).all()
    assert all(not torch.equal(a, b) for a, b in zip(actor, agent.actor.parameters()))
    assert all(not torch.equal(a, b) for a, b in zip(critic, agent.critic.parameters()))
    for old, new, online in zip(target, agent.actor_target.parameters(), agent.actor.parameters()):
        assert torch.allclose(new, 0.5 * old + 0.5 * online)  # target <- tau online + (1 - tau) target
