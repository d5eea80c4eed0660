"""Extended tier, OFF by default: TD3 on HalfCheetah-v5. Not a graded check.

Run it with ``GRADER_EXTENDED=1 pytest grader/suites/nb07_td3 -k halfcheetah`` (on the reference
answers; about 2-3 minutes of CPU). It has no ``@check``, so the grader never runs it.

Why it is not graded: within the 60 s a learning check may take, TD3 gets about 5k HalfCheetah
steps, where the evaluation return is still erratic (measured with the course's defaults, seeds
0-2, at 6k steps: -579, -125, -475, against -262 to -298 for uniformly random actions; at 20k
steps: 585, 1017, 421, with 54-70 s of CPU per seed). A majority of 3 seeds needs about two
minutes of CPU, and a grading check that is not robust within its budget would be a flaky one.
"""

import os

import pytest

from course.offpolicy import LoopConfig, TD3Config, train_td3
from grader.suites.nb06_ddpg.batches import CHEETAH, majority_learns

RANDOM_RETURN = -300.0  # about the worst of uniformly random actions over 1000 steps (-262 to -298, seeds 0-2)


@pytest.mark.skipif(os.environ.get("GRADER_EXTENDED") != "1", reason="extended tier: set GRADER_EXTENDED=1")
def test_td3_learns_halfcheetah(submission, reference):
    def train(seed):
        loop = LoopConfig(total_steps=20_000, stop_at=RANDOM_RETURN + 600, eval_every=2_000, eval_episodes=1)
        return train_td3(CHEETAH, target=submission.td3_target, critic_loss=submission.twin_critic_loss,
                         delay_rule=submission.update_actor_now, actor_loss=reference.ddpg_actor_loss,
                         soft_update=reference.soft_update, config=TD3Config(), loop=loop, seed=seed,
                         show_progress=False)

    wins, lines = majority_learns(train, seeds=(0, 1, 2))
    assert wins >= 2, "; ".join(lines)
