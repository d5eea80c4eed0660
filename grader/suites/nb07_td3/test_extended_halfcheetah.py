"""Extended tier (``grader check --extended``; off by default): TD3 learns to run on HalfCheetah-v5.

Why it is not in the standard tier: within the 60 s a standard learning check
may take, TD3 gets about 5k HalfCheetah steps, where the evaluation return is
still erratic (course defaults with the TD3 paper's tau = 0.005, seeds 0-2, at
6k steps: -579, -125, -475, against -262 to -298 for uniformly random actions).
At 20k steps the same seeds reach 585, 1017 and 421, at about a minute of CPU
each, so a majority of three seeds needs two to four minutes: robust, but too
long for routine grading. The check keeps tau = 0.005, the setting those
numbers were measured with (the course default, 0.02, is tuned for Pendulum).
"""

from course.replay import OffPolicyConfig
from course.td3 import TD3Config, train_td3
from grader.checks import Hint, check
from grader.suites.common import HALFCHEETAH_RANDOM_RETURN, majority_learns
from grader.suites.continuous import CHEETAH


@check(exercise="td3_target", points=3, visibility="hidden", timeout=400, after_others=True, tier="extended",
       message="[extended tier] Inside the course's TD3 on HalfCheetah-v5 (default networks, tau = 0.005, "
               "the reference twin-critic loss, delay rule, actor loss and soft update), your target should "
               "beat a random policy's return by 600 (one 1000-step evaluation episode) within 20,000 "
               "environment steps for a majority of 3 seeds.")
def test_td3_learns_halfcheetah(submission, reference):
    def train(seed):
        loop = OffPolicyConfig(total_steps=20_000, stop_at=HALFCHEETAH_RANDOM_RETURN + 600, eval_every=2_000,
                          eval_episodes=1)
        return train_td3(CHEETAH, target=submission.td3_target, critic_loss=reference.twin_critic_loss,
                         delay_rule=reference.update_actor_now, actor_loss=reference.ddpg_actor_loss,
                         soft_update=reference.soft_update, config=TD3Config(tau=0.005), loop=loop, seed=seed,
                         show_progress=False)

    wins, lines = majority_learns(train, seeds=(0, 1, 2))
    if wins < 2:
        raise Hint("; ".join(lines))
