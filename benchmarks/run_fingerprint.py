"""Fingerprints of the course's training runs, to compare two trees bit for bit.

A refactor of the loops must not move a number the notebooks state. Run this in
both trees and diff the two files:

    PYTHONPATH=/path/to/old/tree .venv/bin/python benchmarks/run_fingerprint.py old.json
    .venv/bin/python benchmarks/run_fingerprint.py new.json && diff old.json new.json

Each entry hashes a short run's evaluation returns, training-episode returns,
logged losses and final parameters (DQN, Double DQN, DDPG with OU and Gaussian
noise, TD3, and the overestimation probe). About 40 s on one core.
"""
import hashlib, json, sys
import numpy as np, torch
torch.set_num_threads(1)
from course.dqn import DQNConfig, train_dqn
from course import offpolicy
from solutions import nb03_dqn as s3, nb06_ddpg as s6, nb07_td3 as s7
try:
    from course.loop import LoopConfig
except ImportError:
    from course.offpolicy import LoopConfig

def h(x):
    return hashlib.sha1(np.ascontiguousarray(np.asarray(x, dtype=np.float64)).tobytes()).hexdigest()[:12]

def params(m):
    return h(torch.cat([p.detach().flatten() for p in m.parameters()]).numpy())

out = {}
def dqn(name, cfg, seed, target=s3.dqn_target):
    r = train_dqn("CartPole-v1", target, s3.dqn_loss, s3.linear_epsilon, cfg, seed=seed, show_progress=False)
    net = r.q_net if hasattr(r, "q_net") else r.agent.q_net
    losses = r.losses if hasattr(r, "losses") else r.logs["loss"]
    out[name] = dict(eval=r.eval_returns.tolist(), ev_steps=r.eval_steps.tolist(), ep=h(r.episode_returns), ends=h(r.episode_ends),
                     loss=h(losses), params=params(net), solved=r.solved_step)
for seed in (0, 1):
    dqn(f"dqn-default-3000-s{seed}", DQNConfig(total_steps=3000, stop_at=475), seed)
dqn("dqn-buffer16", DQNConfig(total_steps=3000, buffer_size=16, eps_decay_steps=1500, eval_every=3000), 2)
dqn("ddqn", DQNConfig(total_steps=2500, double=True), 0, s3.double_dqn_target)
dqn("dqn-clip-train2", DQNConfig(total_steps=2500, max_grad_norm=10, train_every=2, gradient_steps=2), 3)

def ac(name, r):
    out[name] = dict(eval=r.eval_returns.tolist(), ep=h(r.episode_returns), logs={k: h(v) for k, v in r.logs.items()},
                     actor=params(r.agent.actor), critic=params(r.agent.critic), solved=r.solved_step)
loop = LoopConfig(total_steps=2500, eval_every=500)
for noise in ("ou", "gaussian"):
    ac(f"ddpg-{noise}", offpolicy.train_ddpg("Pendulum-v1", ou_step=s6.ou_noise_step, soft_update=s6.soft_update,
        critic_target=s6.ddpg_critic_target, actor_loss=s6.ddpg_actor_loss, config=offpolicy.DDPGConfig(noise=noise),
        loop=loop, seed=1, show_progress=False))
ac("td3", offpolicy.train_td3("Pendulum-v1", target=s7.td3_target, critic_loss=s7.twin_critic_loss, delay_rule=s7.update_actor_now,
    actor_loss=s6.ddpg_actor_loss, soft_update=s6.soft_update, loop=LoopConfig(total_steps=2500, eval_every=500, stop_at=-1e9),
    seed=2, show_progress=False))
from course.overestimation import run_bias_experiment
import functools
ddpg = functools.partial(offpolicy.train_ddpg, ou_step=s6.ou_noise_step, soft_update=s6.soft_update,
                         critic_target=s6.ddpg_critic_target, actor_loss=s6.ddpg_actor_loss)
td3 = functools.partial(offpolicy.train_td3, target=s7.td3_target, critic_loss=s7.twin_critic_loss,
                        delay_rule=s7.update_actor_now, actor_loss=s6.ddpg_actor_loss, soft_update=s6.soft_update)
bx = run_bias_experiment("Pendulum-v1", {"DDPG": ddpg, "TD3": td3}, seeds=[0], loop=LoopConfig(total_steps=2000),
                         measure_every=500, n_states=20, horizon=200)
out["bias"] = {k: h(v) for k, v in bx.estimate.items()} | {"true_" + k: h(v) for k, v in bx.true_value.items()}
json.dump(out, open(sys.argv[1], "w"), indent=1, sort_keys=True)
print("wrote", sys.argv[1])
