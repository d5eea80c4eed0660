"""The deep-RL scaffolding: replay buffer, networks, the DQN loop and the off-policy loop."""

import numpy as np
import pytest
import torch
from gymnasium.spaces import Box

from course.dqn import DQNConfig, train_dqn
from course.envs import get_sim_state, make_env, set_sim_state
from course.networks import Actor, TwinCritic
from course.loop import LoopConfig
from course.offpolicy import TD3Config, train_td3
from course.replay import ReplayBuffer
from solutions import nb03_dqn, nb06_ddpg, nb07_td3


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


def test_actor_stays_inside_per_dimension_bounds():
    space = Box(low=np.array([-2.0, 0.0, -0.5], dtype=np.float32), high=np.array([2.0, 1.0, 3.0], dtype=np.float32))
    torch.manual_seed(0)
    actor = Actor(4, space, hidden=(8,))
    with torch.no_grad():
        actor.net[-1].bias.copy_(torch.tensor([100.0, -100.0, 0.0]))  # saturate two dimensions
        a = actor(torch.randn(5, 4))
    assert torch.allclose(a[:, 0], torch.tensor(2.0)) and torch.allclose(a[:, 1], torch.tensor(0.0))
    assert ((a[:, 2] > -0.5) & (a[:, 2] < 3.0)).all()


def test_twin_critics_are_independent():
    torch.manual_seed(0)
    q1, q2 = TwinCritic(3, 2, hidden=(8,))(torch.randn(4, 3), torch.randn(4, 2))
    assert q1.shape == q2.shape == (4,) and not torch.allclose(q1, q2)


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "HalfCheetah-v5"])
def test_sim_state_round_trip(env_id):
    env = make_env(env_id, seed=0)
    env.reset()
    for _ in range(5):
        env.step(env.action_space.sample())
    state = get_sim_state(env)
    obs, *_ = env.step(env.action_space.sample() * 0)
    env.reset()
    assert np.allclose(set_sim_state(env, state), env.unwrapped._get_obs())
    again, *_ = env.step(env.action_space.sample() * 0)
    assert np.allclose(again, obs)


def test_dqn_loop_calls_the_students_functions_on_schedule():
    calls = {"target": 0, "loss": 0, "epsilon": 0}

    def counting(name, fn):
        def wrapped(*args):
            calls[name] += 1
            return fn(*args)
        return wrapped

    config = DQNConfig(total_steps=300, learning_starts=100, train_every=2, eval_every=150, eval_episodes=1)
    result = train_dqn("CartPole-v1", counting("target", nb03_dqn.dqn_target), counting("loss", nb03_dqn.dqn_loss),
                       counting("epsilon", nb03_dqn.linear_epsilon), config, seed=0, show_progress=False)
    assert calls == {"target": 100, "loss": 100, "epsilon": 200}  # epsilon: once per step after the warm-up
    assert result.eval_steps.tolist() == [150, 300] and len(result.logs["loss"]) == 100
    assert result.episode_ends[-1] <= 300 and len(result.episode_returns) == len(result.episode_ends)


def test_td3_loop_delays_the_actor_and_records_sim_states():
    n_actor = []

    def delay_rule(n, d):
        n_actor.append(n)
        return nb07_td3.update_actor_now(n, d)

    loop = LoopConfig(total_steps=250, learning_starts=50, batch_size=32, eval_every=250, eval_episodes=1,
                      record_sim_state=True)
    r = train_td3("Pendulum-v1", target=nb07_td3.td3_target, critic_loss=nb07_td3.twin_critic_loss,
                  delay_rule=delay_rule, actor_loss=nb06_ddpg.ddpg_actor_loss, soft_update=nb06_ddpg.soft_update,
                  config=TD3Config(hidden=(16, 16)), loop=loop, seed=0, show_progress=False)
    assert n_actor == list(range(1, 201))  # 200 critic updates, counted from 1
    assert len(r.logs["critic_loss"]) == 200 and len(r.logs["actor_loss"]) == 100
    env = make_env("Pendulum-v1", seed=0)
    env.reset()
    for i in (0, 10, 249):  # each stored simulator state reproduces its stored observation
        assert np.allclose(set_sim_state(env, r.buffer.sim_state[i]), r.buffer.obs[i], atol=1e-6)


@pytest.mark.parametrize("algo", ["ddpg", "td3", "sac"])
def test_off_policy_trainers_build_their_networks_for_the_runs_env_kwargs(algo):
    """env_kwargs that change the observation space (HalfCheetah with its x position: 18 dimensions, not 17)
    reach the networks as well as the environments."""
    from course.offpolicy import train_ddpg
    from course.sac import SACConfig, train_sac
    from solutions import nb08_sac

    torch.set_num_threads(1)
    holes = {
        "ddpg": (train_ddpg, dict(ou_step=nb06_ddpg.ou_noise_step, soft_update=nb06_ddpg.soft_update,
                                  critic_target=nb06_ddpg.ddpg_critic_target, actor_loss=nb06_ddpg.ddpg_actor_loss)),
        "td3": (train_td3, dict(target=nb07_td3.td3_target, critic_loss=nb07_td3.twin_critic_loss,
                                delay_rule=nb07_td3.update_actor_now, actor_loss=nb06_ddpg.ddpg_actor_loss,
                                soft_update=nb06_ddpg.soft_update, config=TD3Config(hidden=(16, 16)))),
        "sac": (train_sac, dict(sample=nb08_sac.squashed_gaussian_sample, target=nb08_sac.soft_target,
                                actor_loss=nb08_sac.sac_actor_loss, temperature_loss=nb08_sac.temperature_loss,
                                soft_update=nb06_ddpg.soft_update, config=SACConfig(hidden=(16, 16)))),
    }
    train, kwargs = holes[algo]
    loop = LoopConfig(total_steps=40, learning_starts=20, batch_size=8, eval_every=40, eval_episodes=1)
    r = train("HalfCheetah-v5", **kwargs, loop=loop, seed=0, show_progress=False,
              env_kwargs={"exclude_current_positions_from_observation": False, "max_episode_steps": 20})
    assert r.buffer.obs.shape[1] == 18 and len(r.eval_returns) == 1
