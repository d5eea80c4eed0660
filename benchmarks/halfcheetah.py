"""TD3, SAC or PPO on HalfCheetah-v5: the learning curve, and what the loop costs on top of the updates.

    .venv/bin/python benchmarks/halfcheetah.py td3                # 100k steps, seed 0 (about 10 minutes here)
    .venv/bin/python benchmarks/halfcheetah.py sac --seeds 0 1 2  # three seeds, one after the other
    .venv/bin/python benchmarks/halfcheetah.py sac --steps 20000  # a quick look
    .venv/bin/python benchmarks/halfcheetah.py sac --sb3-steps 2000  # and SB3's SAC's steps per second
    .venv/bin/python benchmarks/halfcheetah.py ppo --sb3          # 200k steps, and SB3's PPO beside it

The course's agents (reference solutions) at the papers' MuJoCo settings: two hidden layers of 256, batch
size 256, soft-update rate 0.005, learning rate 3e-4 for SAC (Haarnoja et al. 2018b, Table 1), and 10k
steps of uniformly random actions before learning (Fujimoto et al. 2018; SB3's zoo uses the same for both).
Every 5k steps the deterministic policy plays 5 episodes of 1000 steps; evaluation time is kept off the
training clock.

PPO (``ppo``, 200k steps by default) runs notebook 10's full-mode HalfCheetah configuration, which is SB3's
PPO defaults (one environment, 2048 steps per rollout, 10 epochs of minibatches of 64, gamma 0.99,
lambda 0.95, lr 3e-4, 64 x 64 tanh networks); ``--sb3`` trains SB3's PPO with the same settings for the same
steps. Both are then evaluated alike: 10 episodes of the deterministic policy from the same start states.

Loop overhead = (training time - time inside agent.update) / time inside agent.update: what acting,
stepping MuJoCo and storing transitions add to the gradient steps. Targets (issues 4 and 12): return >= 3000
at 100k steps (median over seeds), overhead <= 15%.

``--sb3-steps N``: afterwards, SB3's SAC at the same size (256 x 256, batch 256) trains N steps past its
own 10k random ones, and both sides' steps per second while learning are printed side by side (the
course's from its clock over the same phase: training time after the warm-up over the steps learned).
A script, not a test: the times depend on the machine.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from course.replay import OffPolicyConfig  # noqa: E402
from course.sac import SACConfig, train_sac  # noqa: E402
from course.td3 import TD3Config, train_td3  # noqa: E402
from solutions import nb06_ddpg, nb07_td3, nb08_sac  # noqa: E402

WARMUP = 10_000  # uniformly random actions, no updates


def run(algo: str, steps: int, seed: int):
    loop = OffPolicyConfig(total_steps=steps, batch_size=256, learning_starts=WARMUP, eval_every=5_000,
                           eval_episodes=5, buffer_size=max(steps, 1))
    if algo == "td3":
        return train_td3("HalfCheetah-v5", target=nb07_td3.td3_target, critic_loss=nb07_td3.twin_critic_loss,
                         delay_rule=nb07_td3.update_actor_now, actor_loss=nb06_ddpg.ddpg_actor_loss,
                         soft_update=nb06_ddpg.soft_update, config=TD3Config(hidden=(256, 256), tau=0.005),
                         loop=loop, seed=seed, show_progress=False)
    config = SACConfig(hidden=(256, 256), tau=0.005, actor_lr=3e-4, critic_lr=3e-4, alpha_lr=3e-4)
    return train_sac("HalfCheetah-v5", sample=nb08_sac.squashed_gaussian_sample, target=nb08_sac.soft_target,
                     actor_loss=nb08_sac.sac_actor_loss, temperature_loss=nb08_sac.temperature_loss,
                     soft_update=nb06_ddpg.soft_update, config=config, loop=loop, seed=seed, show_progress=False)


FINAL_EPISODES = 10


def ppo(steps: int, seed: int, sb3: bool) -> tuple[float, float | None]:
    """One seed of the course's PPO (and SB3's with ``sb3``): their final 10-episode returns."""
    from dataclasses import replace

    from course.loop import eval_seed, evaluate
    from course.ppo import MUJOCO, MUJOCO_LOOP, train_ppo
    from solutions import nb10_ppo

    loop = replace(MUJOCO_LOOP, total_steps=steps, eval_every=50_000, eval_episodes=3)  # notebook 10's full-mode cell
    r = train_ppo("HalfCheetah-v5", ratio=nb10_ppo.probability_ratio, surrogate=nb10_ppo.clipped_surrogate_loss,
                  diagnostics=nb10_ppo.ppo_diagnostics, config=MUJOCO, loop=loop, seed=seed, show_progress=False)
    final = evaluate(r.agent.policy, "HalfCheetah-v5", FINAL_EPISODES, seed=eval_seed(seed) + 1)
    print(f"course PPO seed {seed}: evaluation returns {[round(float(x)) for x in r.eval_returns]} at steps "
          f"{r.eval_steps.tolist()}; final ({FINAL_EPISODES} episodes) {final:.1f}; {steps / r.train_seconds:.0f} "
          f"steps/s of training ({r.update_seconds / r.train_seconds:.0%} of it inside updates)", flush=True)
    if not sb3:
        return final, None
    import numpy as np
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", "HalfCheetah-v5", n_steps=MUJOCO_LOOP.n_steps, batch_size=MUJOCO.batch_size,
                n_epochs=MUJOCO.n_epochs, gamma=MUJOCO.gamma, gae_lambda=MUJOCO.gae_lambda, learning_rate=MUJOCO.lr,
                seed=seed, device="cpu", verbose=0)
    start = time.perf_counter()
    model.learn(steps)
    seconds = time.perf_counter() - start
    theirs = evaluate(lambda obs: model.predict(np.asarray(obs), deterministic=True)[0], "HalfCheetah-v5",
                      FINAL_EPISODES, seed=eval_seed(seed) + 1)
    print(f"   SB3 PPO seed {seed}: final ({FINAL_EPISODES} episodes) {theirs:.1f}; {steps / seconds:.0f} steps/s of "
          f"training; course / SB3 steps per second = {steps / r.train_seconds / (steps / seconds):.2f}", flush=True)
    return final, theirs


def sb3_sac_steps_per_second(learn_steps: int, seed: int = 0) -> float:
    """SB3's SAC, 256 x 256, batch 256, lr 3e-4, 10k random steps: its steps per second over the learning phase."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    class Clock(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps == WARMUP:
                self.start = time.perf_counter()
            return True

    clock = Clock()
    model = SAC("MlpPolicy", "HalfCheetah-v5", learning_starts=WARMUP, batch_size=256, learning_rate=3e-4,
                policy_kwargs=dict(net_arch=[256, 256]), seed=seed, device="cpu", verbose=0)
    model.learn(WARMUP + learn_steps, callback=clock)
    return learn_steps / (time.perf_counter() - clock.start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("algo", choices=["td3", "sac", "ppo"])
    parser.add_argument("--steps", type=int, default=None, help="default: 100k (td3, sac), 200k (ppo)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--threads", type=int, default=1, help="torch.set_num_threads")
    parser.add_argument("--sb3-steps", type=int, default=0, help="sac: also time SB3's SAC over this many learning steps")
    parser.add_argument("--sb3", action="store_true", help="ppo: also train SB3's PPO, same settings and steps")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.algo == "ppo":
        finals = [ppo(args.steps or 200_000, seed, args.sb3) for seed in args.seeds]
        print(f"ppo: median final return over seeds {args.seeds}: course {statistics.median(f[0] for f in finals):.1f}"
              + (f", SB3 {statistics.median(f[1] for f in finals):.1f}" if args.sb3 else ""))
        return
    args.steps = args.steps or 100_000

    finals, rates = [], []
    for seed in args.seeds:
        start = time.perf_counter()
        r = run(args.algo, args.steps, seed)
        wall = time.perf_counter() - start
        print(f"{args.algo} seed {seed}\n   steps  eval return  training s")
        for step, ret, clock in zip(r.eval_steps, r.eval_returns, r.eval_clock):
            print(f"{step:8d}  {ret:11.1f}  {clock:10.1f}")
        overhead = (r.train_seconds - r.update_seconds) / r.update_seconds
        n_updates = len(r.logs["critic_loss"])
        warm = next(clock for step, clock in zip(r.eval_steps, r.eval_clock) if step >= WARMUP)
        rate = (r.eval_steps[-1] - WARMUP) / (r.eval_clock[-1] - warm)
        finals.append(float(r.eval_returns[-1]))
        rates.append(rate)
        print(f"final return {r.eval_returns[-1]:.1f} after {r.eval_steps[-1]} steps (target >= 3000); "
              f"training {r.train_seconds:.1f} s, of which agent.update {r.update_seconds:.1f} s ({n_updates} updates, "
              f"{1e3 * r.update_seconds / n_updates:.2f} ms each); loop overhead {100 * overhead:.1f}% of update "
              f"time (target <= 15%); {rate:.0f} steps/s while learning; wall {wall:.1f} s\n", flush=True)
    print(f"{args.algo}: median final return {statistics.median(finals):.1f} over seeds {args.seeds}; "
          f"median {statistics.median(rates):.0f} steps/s while learning")
    if args.algo == "sac" and args.sb3_steps:
        theirs = sb3_sac_steps_per_second(args.sb3_steps)
        print(f"SB3 SAC at the same size: {theirs:.0f} steps/s while learning; course / SB3 = "
              f"{statistics.median(rates) / theirs:.2f}")


if __name__ == "__main__":
    main()
