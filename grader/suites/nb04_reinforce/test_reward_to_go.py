"""Checks for ``reward_to_go(rewards, terminated, truncated, next_values, gamma) -> returns``, every input (B,).

The batches hold several episodes end to end, ending by termination and by truncation (a time limit or the
batch's end) at different steps (cases.py). The two classic bugs -- the discounted sum that runs from one
episode into the next, and the `done` bug that treats a truncation as a termination -- each have their own
public check.
"""

import torch

from grader.checks import Hint, check
from grader.suites.common import check_float32, check_no_graph
from grader.suites.nb04_reinforce.cases import (CARTPOLE, HAND_EXPECTED, HAND_GAMMA, PENDULUM, as_vector,
                                                  assert_close, case_of, describe, episode_ends, hand_batch,
                                                  real_batch, require_cartpole_learning, with_terminations)


def _run(fn, case, gamma=0.99):
    return as_vector(fn(*case.clone(), gamma), len(case.rewards), "returns")


@check(exercise="reward_to_go", points=3, visibility="public",
       message="Backwards from the last step: G_t = r_t + gamma G_{t+1} inside an episode, G_t = r_t where it "
               "terminated, G_t = r_t + gamma next_values[t] where it was truncated. Here gamma = 0.5 and three "
               "episodes: rewards 1, 2, 3 then terminated, so G = 2.75, 3.5, 3; then 1, 2 truncated by a time "
               "limit with V(next) = 10, so G = 1 + 0.5 * 7 = 4.5 and 2 + 0.5 * 10 = 7; then 4, 5 cut by the "
               "batch's end with V(next) = 20, so G = 4 + 0.5 * 15 = 11.5 and 5 + 0.5 * 20 = 15.")
def test_hand_computed(submission):
    case = hand_batch()
    G = _run(submission.reward_to_go, case, HAND_GAMMA)
    expected = torch.tensor(HAND_EXPECTED)
    assert torch.allclose(G, expected), describe(G, expected)


@check(exercise="reward_to_go", points=2, visibility="public",
       message="The discounted sum stops at every episode end: the step after a terminated or truncated step is "
               "the first step of another episode, whose rewards this one never earned. At the last step of an "
               "episode G_t is r_t (terminated) or r_t + gamma next_values[t] (truncated), never r_t + gamma "
               "G_{t+1}. Running the sum across the boundary is the bug.")
def test_stops_at_episode_boundaries(submission):
    case = case_of(real_batch(CARTPOLE, seed=2))
    G = _run(submission.reward_to_go, case)
    for t in episode_ends(case):
        kind = "terminated" if case.terminated[t] else "truncated"
        end = case.rewards[t] + 0.99 * (1 - case.terminated[t]) * case.next_values[t]
        if torch.isclose(G[t], case.rewards[t] + 0.99 * G[t + 1], atol=1e-4) and not torch.isclose(G[t], end):
            raise Hint(f"step t = {t} ends its episode ({kind}), yet your G_t = r_t + gamma G_(t+1): the discounted "
                       "sum ran across the episode boundary into the next episode")
        assert torch.isclose(G[t], end, atol=1e-4), (
            f"step t = {t} ends its episode ({kind}): G_t should be {end.item():.4g}; yours is {G[t].item():.4g}")


@check(exercise="reward_to_go", points=2, visibility="public",
       message="A truncated episode (a time limit, or the end of the batch) still had a future: its last step "
               "bootstraps, G_t = r_t + gamma next_values[t], from the value estimate of its real next "
               "observation. Only terminated means nothing follows. Treating truncated like terminated (a `done` "
               "flag) tells the policy that the steps before every time limit are worth almost nothing.")
def test_truncated_step_bootstraps(submission):
    case = case_of(real_batch(CARTPOLE, seed=1))
    G = _run(submission.reward_to_go, case)
    truncated = [t for t in range(len(G)) if case.truncated[t]]
    for t in truncated:
        if torch.isclose(G[t], case.rewards[t], atol=1e-4):
            raise Hint(f"at the truncated step t = {t} your G_t is r_t alone: the `done` bug (truncated treated "
                       "as terminated)")
        expected = case.rewards[t] + 0.99 * case.next_values[t]
        assert torch.isclose(G[t], expected, atol=1e-4), (
            f"at the truncated step t = {t}: yours {G[t].item():.4g}, expected r + gamma V(next) = {expected.item():.4g}")


@check(exercise="reward_to_go", points=2, visibility="hidden",
       message="Your returns differ from the reward-to-go on real CartPole batches (4 workers laid end to end, "
               "a 23-step time limit: terminations and truncations at different steps), for several gamma.")
def test_matches_reference_on_cartpole(submission, reference):
    for seed, gamma in ((0, 0.99), (3, 0.9), (4, 1.0)):
        case = case_of(real_batch(CARTPOLE, seed=seed))
        assert_close(_run(submission.reward_to_go, case, gamma), _run(reference.reward_to_go, case, gamma))


@check(exercise="reward_to_go", points=1, visibility="hidden",
       message="On Pendulum batches (every episode truncated by a 15-step time limit or the batch's end; "
               "terminations set by hand at other steps) your returns differ from the reward-to-go.")
def test_matches_reference_on_pendulum(submission, reference):
    case = with_terminations(case_of(real_batch(PENDULUM, n_steps=32)))
    assert_close(_run(submission.reward_to_go, case, 0.95), _run(reference.reward_to_go, case, 0.95))


@check(exercise="reward_to_go", points=1, visibility="hidden",
       message="The edge cases: a one-step episode that terminates at once has G = r; with gamma = 0 every "
               "G_t is r_t; with gamma = 1 the sums are undiscounted. (Does your loop run over every step, the "
               "first and the last included?)")
def test_edge_cases(submission, reference):
    one = hand_batch()._replace(rewards=torch.tensor([5.0]), terminated=torch.tensor([1.0]),
                                truncated=torch.tensor([0.0]), next_values=torch.tensor([3.0]))
    assert_close(_run(submission.reward_to_go, one), torch.tensor([5.0]))
    case = case_of(real_batch(CARTPOLE, seed=5))
    assert_close(_run(submission.reward_to_go, case, 0.0), case.rewards)
    case = hand_batch()
    assert_close(_run(submission.reward_to_go, case, 1.0), _run(reference.reward_to_go, case, 1.0))


@check(exercise="reward_to_go", points=1, visibility="hidden",
       message="The returns are fixed numbers for the loss: no gradient may flow through them, even when "
               "next_values (a critic's output) requires grad. Detach, or compute under torch.no_grad(). "
               "(This check counts once the returns are right.)")
def test_no_gradient(submission, reference):
    case = case_of(real_batch(CARTPOLE, seed=6))
    mine = submission.reward_to_go(case.rewards, case.terminated, case.truncated,
                                   case.next_values.clone().requires_grad_(True), 0.99)
    check_no_graph(mine, "the returns", "They are fixed numbers for the loss: a gradient through them would pull "
                   "on the critic.")
    assert_close(as_vector(mine.detach(), len(case.rewards), "returns"), _run(reference.reward_to_go, case))


@check(exercise="reward_to_go", points=4, visibility="hidden", timeout=25, after_others=True,
       message="Inside the course's REINFORCE (CartPole-v1, 4 workers x 256 steps a batch, the baseline on, the "
               "reference loss and advantages), your reward-to-go should make the greedy policy reach a mean "
               "evaluation return of 475 (5 episodes) within 100,000 environment steps for a majority of 3 seeds.")
def test_reinforce_learns_cartpole(submission, reference):
    require_cartpole_learning(submission.reward_to_go, reference.reinforce_loss, reference.normalized_advantages)


@check(exercise="reward_to_go", points=1, visibility="public",
       message="The returns are a float32 tensor, as the docstring says (the batch is float32): a float64 result "
               "(torch.tensor of a list built with NumPy or math, a float64 accumulator) is not.")
def test_float32(submission):
    case = hand_batch()
    returns = submission.reward_to_go(*case.clone(), HAND_GAMMA)
    as_vector(returns, len(case.rewards), "returns")
    check_float32(returns, "returns")
