"""Checks for ``update_actor_now(n_critic_updates, policy_delay) -> bool``.

``n_critic_updates`` counts the critic updates done so far, the current one included: the agent
calls the rule with 1, 2, 3, ... (course.td3.TD3Agent.update).
"""

import numpy as np

from grader.checks import Hint, calls, check


def _schedule(submission, policy_delay: int, n: int = 40) -> list[int]:
    """The critic updates (1..n) after which the rule says to update the actor."""
    out = []
    answers = calls(submission.update_actor_now, [(k, policy_delay) for k in range(1, n + 1)])
    for k, answer in zip(range(1, n + 1), answers):
        if not isinstance(answer, (bool, int, np.bool_)):
            raise Hint(f"returned {type(answer).__name__}; expected a bool")
        if answer:
            out.append(k)
    return out


@check(exercise="update_actor_now", points=1, visibility="public",
       message="With policy_delay = 2 the actor (and the targets) are updated after the 2nd, 4th, 6th, ... "
               "critic update: True for n = 2, 4, 6, False for n = 1, 3, 5.")
def test_delay_two(submission):
    assert _schedule(submission, 2, n=6) == [2, 4, 6]


@check(exercise="update_actor_now", points=2, visibility="hidden",
       message="Update the actor exactly when n_critic_updates is a multiple of policy_delay (n % d == 0): "
               "after the d-th, 2d-th, ... critic update, and at no other time (n counts from 1, the current "
               "update included).")
def test_multiples_of_the_delay(submission):
    for d in (2, 3, 5, 7):
        assert _schedule(submission, d) == list(range(d, 41, d)), f"policy_delay = {d}"


@check(exercise="update_actor_now", points=1, visibility="hidden",
       message="policy_delay = 1 is DDPG: the actor is updated after every critic update, so the rule must "
               "return True for every n (n % 1 == 1, for one, is never true).")
def test_delay_one_is_every_update(submission):
    assert _schedule(submission, 1, n=20) == list(range(1, 21))
    # True for every n is right for policy_delay = 1 only
    if _schedule(submission, 4, n=8) == list(range(1, 9)):
        raise Hint("your rule says True for every n whatever policy_delay is: with policy_delay = 4 the actor "
                   "must wait for the 4th critic update")
