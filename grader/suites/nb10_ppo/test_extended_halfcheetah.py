"""Extended tier (``grader check --extended``; off by default): PPO learns to run on HalfCheetah-v5.

Why it is not in the standard tier: PPO learns HalfCheetah slowly in steps. With notebook 10's full-mode
settings (``course.ppo.MUJOCO`` and ``MUJOCO_LOOP``, SB3's defaults: one worker of 2048 steps, 10 epochs of 64) the reference
is short of a random policy's return + 600 at 51k steps on every seed measured, and past it by 100k (table
below), at about 1.3 ms of CPU per step here: minutes per seed, far beyond the 60 s of a standard check.

Budget, measured with the reference solutions (``benchmarks/halfcheetah.py ppo --seeds 0 1 2``, 3-episode
evaluations every 50k steps):

    ======  =========  =========  =========  ============================
    seed    51k steps  100k       152k       200k (10 episodes, at the end)
    ======  =========  =========  =========  ============================
    0       -10        658        440        330
    1       -96        820        878        911
    2       219        375        659        769
    ======  =========  =========  =========  ============================

Every seed is past random + 600 = 300 by 100k steps and none is at 51k; the check gives 150k, and stops a
seed at its first evaluation past the threshold. ``grader check --extended`` on the solved notebook: 39 / 39,
this check passing, in 13 min of wall time for the whole notebook on this 2-core machine at load 3.5-4.
"""

from dataclasses import replace

from course.ppo import MUJOCO, MUJOCO_LOOP, train_ppo
from grader.checks import Hint, check
from grader.suites.common import HALFCHEETAH_RANDOM_RETURN, majority_learns
from grader.suites.nb10_ppo.cases import HALFCHEETAH

MARGIN = 600.0  # over a random policy's return, as the TD3 and SAC extended checks ask
BUDGET = 150_000  # environment steps per seed


@check(exercise="clipped_surrogate_loss", points=3, visibility="hidden", timeout=900, after_others=True,
       tier="extended",
       message="[extended tier] Inside the course's PPO on HalfCheetah-v5 (notebook 10's full-mode settings, SB3's "
               "defaults: 1 worker x 2048 steps, 10 epochs of minibatches of 64, lr 3e-4; the reference ratio), your "
               "loss should make the policy's mean action beat a random policy's return by 600 (one 1000-step "
               "evaluation episode every 10k steps) within 150,000 environment steps for a majority of 3 seeds.")
def test_ppo_learns_halfcheetah(submission, reference):
    def train(seed):
        loop = replace(MUJOCO_LOOP, total_steps=BUDGET, eval_every=10_000, eval_episodes=1,
                       stop_at=HALFCHEETAH_RANDOM_RETURN + MARGIN)
        return train_ppo(HALFCHEETAH, ratio=reference.probability_ratio, surrogate=submission.clipped_surrogate_loss,
                         config=MUJOCO, loop=loop, seed=seed, show_progress=False)

    wins, lines = majority_learns(train, seeds=(0, 1, 2))
    if wins < 2:
        raise Hint("; ".join(lines))
