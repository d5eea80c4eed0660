"""course/td3.py: TD3's delayed actor updates, in a short run that records simulator states."""

import numpy as np

from course.envs import make_env, set_sim_state
from course.replay import OffPolicyConfig
from course.td3 import TD3Config, train_td3
from solutions import nb06_ddpg, nb07_td3


def test_td3_loop_delays_the_actor_and_records_sim_states():
    n_actor = []

    def delay_rule(n, d):
        n_actor.append(n)
        return nb07_td3.update_actor_now(n, d)

    loop = OffPolicyConfig(total_steps=250, learning_starts=50, batch_size=32, eval_every=250, eval_episodes=1,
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
