"""Seeds across cores: wall time of the same seeds one after the other and through course.seeds.run_seeds.

    .venv/bin/python benchmarks/seeds.py [--seeds 4] [--jobs N] [--steps 20000] [a2c dqn td3]

Each experiment runs twice, side by side in this process: ``COURSE_JOBS=1`` (the sequential path)
and ``--jobs`` workers (default: the cores). It prints both wall times, their ratio, and whether the
results agree bit for bit (they must: run_seeds promises the sequential numbers). On a loaded
machine the ratio moves; compare it only within one run.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from course.a2c import A2C_LOOP, train_a2c  # noqa: E402
from course.dqn import DQN_LOOP, train_dqn  # noqa: E402
from course.replay import OffPolicyConfig  # noqa: E402
from course.td3 import TD3Config, train_td3  # noqa: E402
from course.seeds import default_jobs, run_seeds  # noqa: E402
from solutions import nb03_dqn, nb06_ddpg, nb07_td3, nb09_a2c_gae  # noqa: E402


def experiments(steps: int) -> dict:
    return {
        "a2c": lambda seed: train_a2c("CartPole-v1", advantages=nb09_a2c_gae.gae_advantages, loss=nb09_a2c_gae.a2c_loss,
                                      loop=replace(A2C_LOOP, total_steps=steps), seed=seed, show_progress=False),
        "dqn": lambda seed: train_dqn("CartPole-v1", target=nb03_dqn.dqn_target, loss=nb03_dqn.dqn_loss,
                                      epsilon=nb03_dqn.linear_epsilon, loop=replace(DQN_LOOP, total_steps=steps // 4),
                                      seed=seed, show_progress=False),
        "td3": lambda seed: train_td3(
            "Pendulum-v1", target=nb07_td3.td3_target, critic_loss=nb07_td3.twin_critic_loss,
            delay_rule=nb07_td3.update_actor_now, actor_loss=nb06_ddpg.ddpg_actor_loss, soft_update=nb06_ddpg.soft_update,
            config=TD3Config(), loop=OffPolicyConfig(total_steps=steps // 8), seed=seed, show_progress=False),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", default=["a2c", "dqn", "td3"])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--jobs", type=int, default=default_jobs())
    parser.add_argument("--steps", type=int, default=20_000, help="A2C's steps; DQN gets a quarter, TD3 an eighth")
    args = parser.parse_args()
    torch.set_num_threads(1)
    found = experiments(args.steps)
    print(f"{args.seeds} seeds, {args.jobs} workers")
    for name in args.names:
        times, results = {}, {}
        for jobs in (1, args.jobs):
            tick = time.perf_counter()
            results[jobs] = run_seeds(found[name], range(args.seeds), jobs=jobs, show_progress=False)
            times[jobs] = time.perf_counter() - tick
        same = all(np.array_equal(a.eval_returns, b.eval_returns) and np.array_equal(a.episode_returns, b.episode_returns)
                   for a, b in zip(results[1], results[args.jobs]))
        print(f"{name}: sequential {times[1]:.1f} s, {args.jobs} workers {times[args.jobs]:.1f} s, "
              f"ratio {times[args.jobs] / times[1]:.2f}; results bit for bit equal: {same}")


if __name__ == "__main__":
    main()
