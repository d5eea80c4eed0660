"""TD3 on HalfCheetah-v5 for 100k steps: the learning curve, and what the loop costs on top of the updates.

    .venv/bin/python benchmarks/td3_halfcheetah.py                # 100k steps, seed 0 (about 10 minutes here)
    .venv/bin/python benchmarks/td3_halfcheetah.py --steps 20000  # a quick look

The course's TD3 (reference solutions) with the TD3 paper's network size (two
hidden layers of 256), batch size 256, soft-update rate 0.005, and its 10k steps
of uniformly random actions before learning (Fujimoto et al., 2018). Every 5k steps the
deterministic policy plays 5 episodes of 1000 steps; evaluation time is kept
off the training clock.

Loop overhead = (training time - time inside agent.update) / time inside
agent.update: what acting, stepping MuJoCo and storing transitions add to the
gradient steps. Targets (issue 4): return >= 3000 at 100k steps, overhead <= 15%.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from course.loop import LoopConfig  # noqa: E402
from course.offpolicy import TD3Config, train_td3  # noqa: E402
from solutions import nb06_ddpg, nb07_td3  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch.set_num_threads")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    config = TD3Config(hidden=(256, 256), tau=0.005)  # the TD3 paper's tau for MuJoCo
    loop = LoopConfig(total_steps=args.steps, batch_size=256, learning_starts=10_000, eval_every=5_000,
                      eval_episodes=5, buffer_size=max(args.steps, 1))
    start = time.perf_counter()
    r = train_td3("HalfCheetah-v5", target=nb07_td3.td3_target, critic_loss=nb07_td3.twin_critic_loss,
                  delay_rule=nb07_td3.update_actor_now, actor_loss=nb06_ddpg.ddpg_actor_loss,
                  soft_update=nb06_ddpg.soft_update, config=config, loop=loop, seed=args.seed,
                  show_progress=False)
    wall = time.perf_counter() - start

    print("   steps  eval return  training s")
    for step, ret, clock in zip(r.eval_steps, r.eval_returns, r.eval_clock):
        print(f"{step:8d}  {ret:11.1f}  {clock:10.1f}")
    overhead = (r.train_seconds - r.update_seconds) / r.update_seconds
    n_updates = len(r.logs["critic_loss"])
    print(f"\nfinal return {r.eval_returns[-1]:.1f} after {r.eval_steps[-1]} steps (target >= 3000)")
    print(f"training {r.train_seconds:.1f} s, of which agent.update {r.update_seconds:.1f} s "
          f"({n_updates} updates, {1e3 * r.update_seconds / n_updates:.2f} ms each); "
          f"loop overhead {100 * overhead:.1f}% of update time (target <= 15%); wall {wall:.1f} s")


if __name__ == "__main__":
    main()
