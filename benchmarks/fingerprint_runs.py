"""Fingerprints of every trainer of the course, to show that a refactor moved no number.

Each line is one short seeded run (seed 0, one torch thread, fast mode) and the sha256 of what it
produced: the evaluation steps and returns, the training episodes' returns and end steps, the logged
numbers, and the final parameters of every network (and tensor) the trained agent holds. Run it in
two trees and compare the outputs; they must be identical:

    .venv/bin/python benchmarks/fingerprint_runs.py > after.txt && diff before.txt after.txt

Only the import block below names modules and loop configs of ``course/``; the runs below it ask for
their settings by field name (:func:`settings` gives each field to whichever config declares it), so
that the same runs can be asked of a tree whose configs are laid out differently.
"""
import dataclasses
import functools
import hashlib
import os
import sys

os.environ["COURSE_FAST"] = "1"
os.environ["COURSE_PROGRESS"] = "0"

import numpy as np  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# ---- the tree's import paths and loop configs (None: the trainer has no loop config of its own)
from course.a2c import A2C_LOOP, A2CConfig, train_a2c  # noqa: E402
from course.ddpg import DDPGConfig, train_ddpg  # noqa: E402
from course.dqn import DQN_LOOP, DQNConfig, train_dqn  # noqa: E402
from course.overestimation import run_bias_experiment  # noqa: E402
from course.ppo import PPO_LOOP, PPOConfig, train_ppo  # noqa: E402
from course.reinforce import REINFORCE_LOOP, ReinforceConfig, train_reinforce  # noqa: E402
from course.replay import OffPolicyConfig  # noqa: E402
from course.sac import SACConfig, train_sac  # noqa: E402
from course.td3 import TD3Config, train_td3  # noqa: E402
OFF_POLICY_LOOP = OffPolicyConfig()
# ----

from solutions import nb03_dqn as s3, nb04_reinforce as s4, nb06_ddpg as s6, nb07_td3 as s7  # noqa: E402
from solutions import nb08_sac as s8, nb09_a2c_gae as s9, nb10_ppo as s10  # noqa: E402


def settings(config, loop, **fields) -> dict:
    """``config=`` and (unless ``loop`` is None) ``loop=`` for a trainer: each of ``fields`` replaced
    in whichever of the two dataclasses declares it (the agent's config first)."""
    own = {f.name for f in dataclasses.fields(config)}
    kwargs = {"config": dataclasses.replace(config, **{k: v for k, v in fields.items() if k in own})}
    rest = {k: v for k, v in fields.items() if k not in own}
    if loop is not None:
        kwargs["loop"] = dataclasses.replace(loop, **rest)
    elif rest:
        raise TypeError(f"no config declares {sorted(rest)}")
    return kwargs


def digest(result) -> str:
    h = hashlib.sha256()

    def add(x):
        h.update(np.ascontiguousarray(np.asarray(x, dtype=np.float64)).tobytes())

    for x in (result.eval_steps, result.eval_returns, result.episode_returns, result.episode_ends):
        add(x)
    for key in sorted(result.logs):
        h.update(key.encode())
        add(result.logs[key])
    for name, value in sorted(vars(result.agent).items()):
        if isinstance(value, torch.nn.Module):
            tensors = list(value.state_dict().items())
        elif isinstance(value, torch.Tensor):
            tensors = [("", value)]
        else:
            continue
        for key, tensor in tensors:
            h.update(f"{name}.{key}".encode())
            add(tensor.detach().numpy())
    return h.hexdigest()


OFF = dict(total_steps=1_500, learning_starts=500, eval_every=500, eval_episodes=2)
ON = dict(eval_every=2_048, eval_episodes=2)
DDPG_FNS = dict(ou_step=s6.ou_noise_step, soft_update=s6.soft_update, critic_target=s6.ddpg_critic_target,
                actor_loss=s6.ddpg_actor_loss)
TD3_FNS = dict(target=s7.td3_target, critic_loss=s7.twin_critic_loss, delay_rule=s7.update_actor_now,
               actor_loss=s6.ddpg_actor_loss, soft_update=s6.soft_update)
RUNS = {
    "dqn": lambda: train_dqn("CartPole-v1", target=s3.dqn_target, loss=s3.dqn_loss, epsilon=s3.linear_epsilon,
                             **settings(DQNConfig(), DQN_LOOP, total_steps=2_000, eval_every=500), seed=0,
                             show_progress=False),
    "double-dqn": lambda: train_dqn("CartPole-v1", target=s3.double_dqn_target, loss=s3.dqn_loss,
                                    epsilon=s3.linear_epsilon, seed=0, show_progress=False,
                                    **settings(DQNConfig(), DQN_LOOP, double=True, total_steps=2_000,
                                               max_grad_norm=10.0, train_every=2, gradient_steps=2)),
    "ddpg-ou": lambda: train_ddpg("Pendulum-v1", **DDPG_FNS, **settings(DDPGConfig(), OFF_POLICY_LOOP, **OFF),
                                  seed=0, show_progress=False),
    "ddpg-gaussian": lambda: train_ddpg("Pendulum-v1", **DDPG_FNS, seed=0, show_progress=False,
                                        **settings(DDPGConfig(), OFF_POLICY_LOOP, noise="gaussian", **OFF)),
    "td3": lambda: train_td3("Pendulum-v1", **TD3_FNS, **settings(TD3Config(), OFF_POLICY_LOOP, **OFF), seed=0,
                             show_progress=False),
    "sac": lambda: train_sac("Pendulum-v1", sample=s8.squashed_gaussian_sample, target=s8.soft_target,
                             actor_loss=s8.sac_actor_loss, temperature_loss=s8.temperature_loss,
                             soft_update=s6.soft_update, **settings(SACConfig(), OFF_POLICY_LOOP, **OFF), seed=0,
                             show_progress=False),
    "a2c": lambda: train_a2c("CartPole-v1", advantages=s9.gae_advantages, loss=s9.a2c_loss, seed=0,
                             **settings(A2CConfig(), A2C_LOOP, total_steps=6_144, stagger=20, **ON),
                             show_progress=False),
    "a2c-pendulum": lambda: train_a2c("Pendulum-v1", advantages=s9.gae_advantages, loss=s9.a2c_loss, seed=0,
                                      **settings(A2CConfig(), A2C_LOOP, normalize_advantages=True,
                                                 total_steps=4_096, **ON),
                                      normalize=lambda a: (a - a.mean()) / (a.std() + 1e-8), show_progress=False),
    "ppo": lambda: train_ppo("CartPole-v1", ratio=s10.probability_ratio, surrogate=s10.clipped_surrogate_loss,
                             diagnostics=s10.ppo_diagnostics, seed=0, show_progress=False,
                             **settings(PPOConfig(), PPO_LOOP, total_steps=6_144, target_kl=0.02, **ON)),
    "ppo-pendulum": lambda: train_ppo("Pendulum-v1", ratio=s10.probability_ratio,
                                      surrogate=s10.clipped_surrogate_loss, seed=0, show_progress=False,
                                      **settings(PPOConfig(), PPO_LOOP, total_steps=4_096, n_epochs=4, **ON)),
    "reinforce": lambda: train_reinforce("CartPole-v1", reward_to_go=s4.reward_to_go, loss=s4.reinforce_loss,
                                         advantages=s4.normalized_advantages, seed=0, show_progress=False,
                                         **settings(ReinforceConfig(), REINFORCE_LOOP, total_steps=8_192, **ON)),
    "reinforce-no-baseline": lambda: train_reinforce(
        "CartPole-v1", reward_to_go=s4.reward_to_go, loss=s4.reinforce_loss, seed=0, show_progress=False,
        **settings(ReinforceConfig(), REINFORCE_LOOP, baseline=False, total_steps=4_096, **ON)),
}


def bias_experiment() -> str:
    """The overestimation experiment of notebook 07 (DDPG and TD3 with a bias probe), one seed."""
    trainers = {"DDPG": functools.partial(train_ddpg, **DDPG_FNS), "TD3": functools.partial(train_td3, **TD3_FNS)}
    loop = dataclasses.replace(OFF_POLICY_LOOP, total_steps=1_500, learning_starts=500)
    experiment = run_bias_experiment("Pendulum-v1", trainers, seeds=[0], loop=loop, measure_every=500, n_states=10,
                                     horizon=100, show_progress=False)
    h = hashlib.sha256()
    for name in sorted(experiment.estimate):
        h.update(np.asarray(experiment.estimate[name], dtype=np.float64).tobytes())
        h.update(np.asarray(experiment.true_value[name], dtype=np.float64).tobytes())
        for run in experiment.runs[name] if hasattr(experiment, "runs") else ():
            h.update(digest(run).encode())
    return h.hexdigest()


if __name__ == "__main__":
    for name, run in RUNS.items():
        print(f"{name:24s} {digest(run())}", flush=True)
    print(f"{'overestimation':24s} {bias_experiment()}", flush=True)
