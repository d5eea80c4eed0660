"""Stable-Baselines3 reference runs for the DQN (CartPole-v1) and TD3 (Pendulum-v1) benchmarks.

    .venv/bin/python benchmarks/sb3_runs.py dqn --seeds 0 1 2 --threads 1
    .venv/bin/python benchmarks/sb3_runs.py td3 --seeds 0 1 2 --threads 1

Needs the `bench` extra (`pip install -e ".[test,bench]"`). A script, not a test:
timings depend on the machine.

Hyperparameters are RL Baselines3 Zoo's, copied literally below; the default
step budgets are the zoo's n_timesteps for these environments. The exploration
schedule of DQN is a fraction of the budget, so a different `total_steps`
changes it.

Evaluation protocol (the course's runs use the same one):
- training uses one environment (n_envs=1), seeded with `seed`, as is the model;
- every `eval_every` env steps before the end of the budget, and once more
  after training has finished, the deterministic policy plays `eval_episodes`
  episodes on a separate `gymnasium.make(env_id)`, seeded with `seed + 10_000`
  at its first reset only; the score is the mean undiscounted return;
- the training clock runs from the start of `learn()` to its end, minus the
  time spent in evaluations. `seconds_to_threshold` is that clock at the first
  evaluation whose mean return reaches the threshold;
- training never stops early at the threshold: the whole budget is used;
- after training, a final evaluation of `FINAL_EPISODES` episodes on one more
  environment, seeded with `seed + 20_000`: the same start states for both
  libraries, and enough episodes that the start states matter less than the
  policy (one 10-episode evaluation of a good Pendulum policy moves by tens
  between evaluations just from where the pendulum starts).

SB3's off-policy loop collects `train_freq` steps at a time, so DQN
(train_freq=256) ends at the first multiple of 256 past the budget (50_176
steps for 50_000); the last point of `curve` gives the actual count.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from dataclasses import dataclass, field

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

try:
    from stable_baselines3 import A2C, DQN, PPO, TD3
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.noise import NormalActionNoise
except ModuleNotFoundError as err:  # the benchmarks' own extra, not part of the course's set-up
    sys.exit(f"{Path(sys.argv[0]).name} compares the course with Stable-Baselines3, which is not installed "
             f"({err.name} is missing): install the bench extra first, `.venv/bin/pip install -e '.[bench]'`")

EVAL_SEED_OFFSET = 10_000
FINAL_SEED_OFFSET, FINAL_EPISODES = 20_000, 100

# rl-baselines3-zoo, hyperparams/dqn.yml, entry `CartPole-v1` ("Almost Tuned"), as shipped in rl-zoo3 2.9.2.
ZOO_DQN_CARTPOLE = {
    "n_timesteps": 50_000,  # 5e4
    "policy": "MlpPolicy",
    "learning_rate": 2.3e-3,
    "batch_size": 64,
    "buffer_size": 100_000,
    "learning_starts": 1000,
    "gamma": 0.99,
    "target_update_interval": 10,
    "train_freq": 256,
    "gradient_steps": 128,
    "exploration_fraction": 0.16,
    "exploration_final_eps": 0.04,
    "policy_kwargs": dict(net_arch=[256, 256]),
}

# rl-baselines3-zoo, hyperparams/td3.yml, entry `Pendulum-v1`, as shipped in rl-zoo3 2.9.2.
# The zoo turns noise_type/noise_std into NormalActionNoise(0, noise_std) per action dimension.
ZOO_TD3_PENDULUM = {
    "n_timesteps": 20_000,
    "policy": "MlpPolicy",
    "gamma": 0.98,
    "buffer_size": 200_000,
    "learning_starts": 10_000,
    "noise_type": "normal",
    "noise_std": 0.1,
    "gradient_steps": 1,
    "train_freq": 1,
    "learning_rate": 1e-3,
    "policy_kwargs": dict(net_arch=[400, 300]),
}


# rl-baselines3-zoo, hyperparams/a2c.yml, entry `CartPole-v1`: everything else is SB3's A2C default
# (n_steps 5, RMSprop lr 7e-4, gamma 0.99, gae_lambda 1.0, vf_coef 0.5, max_grad_norm 0.5).
ZOO_A2C_CARTPOLE = {
    "n_timesteps": 500_000,  # 5e5
    "policy": "MlpPolicy",
    "n_envs": 8,
    "ent_coef": 0.0,
}


# rl-baselines3-zoo, hyperparams/ppo.yml, entry `CartPole-v1` (lin_1e-3 and lin_0.2: linear decay to 0);
# everything else is SB3's PPO default (vf_coef 0.5, max_grad_norm 0.5, normalize_advantage True).
ZOO_PPO_CARTPOLE = {
    "n_timesteps": 100_000,  # 1e5
    "policy": "MlpPolicy",
    "n_envs": 8,
    "n_steps": 32,
    "batch_size": 256,
    "gae_lambda": 0.8,
    "gamma": 0.98,
    "n_epochs": 20,
    "ent_coef": 0.0,
    "learning_rate": 1e-3,  # linear schedule in sb3_ppo_cartpole
    "clip_range": 0.2,  # linear schedule in sb3_ppo_cartpole
}

@dataclass
class RunResult:
    library: str  # "sb3"
    seed: int
    steps_to_threshold: int | None  # env steps at the first evaluation whose mean return >= threshold
    seconds_to_threshold: float | None  # training wall time (evaluation excluded) until then
    final_return: float  # mean eval return at the end of training (the last 10-episode evaluation)
    train_seconds: float  # total training wall time, evaluation excluded
    curve: list[tuple[int, float]] = field(default_factory=list)  # (env steps, mean eval return)
    final_return_100: float | None = None  # FINAL_EPISODES episodes after training, env seeded seed + 20_000


def evaluate(model: BaseAlgorithm, env: gym.Env, episodes: int, seed: int | None = None) -> float:
    """Mean undiscounted return of the deterministic policy; `seed`, if given, seeds the first reset."""
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed if i == 0 else None)
        done, total = False, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


class _EvalCallback(BaseCallback):
    """Evaluates every `eval_every` env steps and keeps a training clock that excludes evaluation."""

    def __init__(self, env_id: str, seed: int, total_steps: int, eval_every: int,
                 eval_episodes: int, threshold: float):
        super().__init__()
        self.eval_env = gym.make(env_id)
        self.eval_seed: int | None = seed + EVAL_SEED_OFFSET  # first reset only; later ones continue
        self.total_steps, self.eval_every = total_steps, eval_every
        self.eval_episodes, self.threshold = eval_episodes, threshold
        self.curve: list[tuple[int, float]] = []
        self.steps_to_threshold: int | None = None
        self.seconds_to_threshold: float | None = None
        self.eval_seconds = 0.0
        self.start = self.end = 0.0

    def train_clock(self, now: float) -> float:
        return now - self.start - self.eval_seconds

    def run_eval(self) -> None:
        t0 = time.perf_counter()
        score = evaluate(self.model, self.eval_env, self.eval_episodes, self.eval_seed)
        self.eval_seed = None
        self.curve.append((self.num_timesteps, score))
        if self.steps_to_threshold is None and score >= self.threshold:
            self.steps_to_threshold = self.num_timesteps
            self.seconds_to_threshold = self.train_clock(t0)
        self.eval_seconds += time.perf_counter() - t0

    def _on_training_start(self) -> None:
        self.start = time.perf_counter()

    def _on_step(self) -> bool:
        # One call per env step (n_envs=1); the evaluation at the end of the budget comes after training.
        if self.n_calls % self.eval_every == 0 and self.num_timesteps < self.total_steps:
            self.run_eval()
        return True

    def _on_training_end(self) -> None:
        self.end = time.perf_counter()


class _VecEvalCallback(_EvalCallback):
    """The same protocol for n_envs > 1, where one callback call is n_envs env steps: evaluates when
    the step count passes a multiple of `eval_every`."""

    def _on_step(self) -> bool:
        if self.num_timesteps // self.eval_every > len(self.curve) and self.num_timesteps < self.total_steps:
            self.run_eval()
        return True


def _run(model: BaseAlgorithm, env_id: str, seed: int, total_steps: int, eval_every: int,
         eval_episodes: int, threshold: float) -> RunResult:
    cb = (_EvalCallback if model.n_envs == 1 else _VecEvalCallback)(env_id, seed, total_steps, eval_every,
                                                                    eval_episodes, threshold)
    model.learn(total_timesteps=total_steps, callback=cb)
    train_seconds = cb.train_clock(cb.end)
    cb.run_eval()  # final evaluation, after the last update
    cb.eval_env.close()
    model.get_env().close()
    final_env = gym.make(env_id)
    final_100 = evaluate(model, final_env, FINAL_EPISODES, seed=seed + FINAL_SEED_OFFSET)
    final_env.close()
    return RunResult("sb3", seed, cb.steps_to_threshold, cb.seconds_to_threshold,
                     cb.curve[-1][1], train_seconds, cb.curve, final_100)


def _zoo_kwargs(params: dict) -> dict:
    return {k: v for k, v in params.items() if k not in ("n_timesteps", "policy", "noise_type", "noise_std")}


def sb3_dqn_cartpole(seed: int, total_steps: int = 50_000, eval_every: int = 1_000,
                     eval_episodes: int = 10, threshold: float = 475.0,
                     threads: int | None = None) -> RunResult:
    if threads is not None:
        torch.set_num_threads(threads)
    env = make_vec_env("CartPole-v1", n_envs=1, seed=seed)
    model = DQN(ZOO_DQN_CARTPOLE["policy"], env, seed=seed, verbose=0, device="cpu",
                **_zoo_kwargs(ZOO_DQN_CARTPOLE))
    return _run(model, "CartPole-v1", seed, total_steps, eval_every, eval_episodes, threshold)


def sb3_td3_pendulum(seed: int, total_steps: int = 20_000, eval_every: int = 1_000,
                     eval_episodes: int = 10, threshold: float = -200.0,
                     threads: int | None = None) -> RunResult:
    if threads is not None:
        torch.set_num_threads(threads)
    env = make_vec_env("Pendulum-v1", n_envs=1, seed=seed)
    n_actions = env.action_space.shape[0]
    noise = NormalActionNoise(mean=np.zeros(n_actions),
                              sigma=ZOO_TD3_PENDULUM["noise_std"] * np.ones(n_actions))
    model = TD3(ZOO_TD3_PENDULUM["policy"], env, action_noise=noise, seed=seed, verbose=0,
                device="cpu", **_zoo_kwargs(ZOO_TD3_PENDULUM))
    return _run(model, "Pendulum-v1", seed, total_steps, eval_every, eval_episodes, threshold)


def sb3_a2c_cartpole(seed: int, total_steps: int = 500_000, eval_every: int = 1_000,
                     eval_episodes: int = 10, threshold: float = 475.0,
                     threads: int | None = None) -> RunResult:
    if threads is not None:
        torch.set_num_threads(threads)
    env = make_vec_env("CartPole-v1", n_envs=ZOO_A2C_CARTPOLE["n_envs"], seed=seed)
    model = A2C(ZOO_A2C_CARTPOLE["policy"], env, seed=seed, verbose=0, device="cpu",
                **{k: v for k, v in _zoo_kwargs(ZOO_A2C_CARTPOLE).items() if k != "n_envs"})
    return _run(model, "CartPole-v1", seed, total_steps, eval_every, eval_episodes, threshold)


def sb3_ppo_cartpole(seed: int, total_steps: int = 100_000, eval_every: int = 1_000,
                     eval_episodes: int = 10, threshold: float = 475.0,
                     threads: int | None = None) -> RunResult:
    if threads is not None:
        torch.set_num_threads(threads)
    env = make_vec_env("CartPole-v1", n_envs=ZOO_PPO_CARTPOLE["n_envs"], seed=seed)
    kwargs = {k: v for k, v in _zoo_kwargs(ZOO_PPO_CARTPOLE).items() if k != "n_envs"}
    lr, clip = kwargs.pop("learning_rate"), kwargs.pop("clip_range")
    model = PPO(ZOO_PPO_CARTPOLE["policy"], env, seed=seed, verbose=0, device="cpu",
                learning_rate=lambda remaining: remaining * lr, clip_range=lambda remaining: remaining * clip,
                **kwargs)
    return _run(model, "CartPole-v1", seed, total_steps, eval_every, eval_episodes, threshold)


RUNS = {"dqn": sb3_dqn_cartpole, "td3": sb3_td3_pendulum, "a2c": sb3_a2c_cartpole,
        "ppo": sb3_ppo_cartpole}


def main() -> None:
    parser = argparse.ArgumentParser(description="SB3 reference runs (zoo hyperparameters).")
    parser.add_argument("algo", choices=sorted(RUNS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads")
    args = parser.parse_args()

    results = []
    for seed in args.seeds:
        r = RUNS[args.algo](seed, threads=args.threads)
        results.append(r)
        secs = "never" if r.seconds_to_threshold is None else f"{r.seconds_to_threshold:.1f} s"
        print(f"sb3 {args.algo} seed {seed}: steps_to_threshold {r.steps_to_threshold}, "
              f"seconds_to_threshold {secs}, final_return {r.final_return:.1f}, "
              f"final_return_100 {r.final_return_100:.1f}, "
              f"train_seconds {r.train_seconds:.1f}, steps {r.curve[-1][0]}", flush=True)

    # A seed that never reached the threshold counts as infinitely slow.
    med = statistics.median(math.inf if r.seconds_to_threshold is None else r.seconds_to_threshold
                            for r in results)
    reached = sum(r.seconds_to_threshold is not None for r in results)
    print(f"median seconds_to_threshold: {'never' if math.isinf(med) else f'{med:.1f} s'} "
          f"({reached}/{len(results)} seeds reached it)")
    print(f"median final_return: {statistics.median(r.final_return for r in results):.1f}")
    print(f"median final_return_100: {statistics.median(r.final_return_100 for r in results):.1f}")


if __name__ == "__main__":
    main()
