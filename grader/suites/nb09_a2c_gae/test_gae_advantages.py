"""Checks for ``gae_advantages(rewards, values, next_values, terminated, truncated, gamma, lam) ->
(advantages, returns)``, every input (T, N).

The rollouts have terminations and truncations at different steps in different columns
(cases.py). The `done` bug (truncation treated as termination) and the bug that carries the sum
across an episode boundary each have their own check, each changing one flag on one step.
"""

import torch

from grader.checks import Hint, check
from grader.suites.common import check_float32
from grader.suites.nb09_a2c_gae.cases import (CARTPOLE, PENDULUM, as_grid, as_pair, assert_close, describe,
                                                 episode_ends, hand_rollout, real_rollout,
                                                 require_cartpole_learning, with_terminations)


def _run(fn, case, gamma=0.99, lam=0.95):
    return as_pair(fn(*case.clone(), gamma, lam), case)


@check(exercise="gae_advantages", points=3, visibility="public",
       message="delta_t = r_t + gamma (1 - terminated_t) V(s_{t+1}) - V(s_t), then backwards from the last row "
               "A_t = delta_t + gamma lam (1 - terminated_t)(1 - truncated_t) A_{t+1} (A after the last row is 0), "
               "and returns = A + values. Here gamma = lam = 0.5 on two columns. Column 0 terminates at t = 2: "
               "deltas -3.5, -3, -9 (terminated: 3 + 0 - 12), -3.5, -3, so A = -4.8125, -5.25, -9, -4.25, -3. "
               "Column 1 is truncated at t = 1 and t = 3: deltas -53.5, -53 (truncated: 2 + 0.5 * 112 - 111), "
               "-53.5, -53, -53.5, so A = -66.75, -53, -66.75, -53, -53.5.")
def test_hand_computed(submission):
    case = hand_rollout()
    adv, ret = as_pair(submission.gae_advantages(*case.clone(), 0.5, 0.5), case)
    expected = torch.tensor([[-4.8125, -5.25, -9.0, -4.25, -3.0], [-66.75, -53.0, -66.75, -53.0, -53.5]]).T
    assert torch.allclose(adv, expected), describe(adv, expected)
    assert torch.allclose(ret, expected + case.values), "returns should be advantages + values"


@check(exercise="gae_advantages", points=2, visibility="public",
       message="A truncated step (the time limit cut the episode) must still bootstrap: its delta is "
               "r_t + gamma V(s_{t+1}) - V(s_t) with next_values[t], the value of the real last observation. "
               "Only terminated zeroes V(s_{t+1}). Using done = terminated or truncated in delta is the bug "
               "(CleanRL's PPO does it): it tells the critic that every time-limited CartPole episode ends in "
               "a state worth 0.")
def test_truncated_step_bootstraps(submission):
    case = real_rollout(CARTPOLE, seed=1)
    adv = _run(submission.gae_advantages, case)[0]
    t, i = next((t, i) for t, i in episode_ends(case) if case.truncated[t, i] == 1)
    delta = case.rewards[t, i] + 0.99 * case.next_values[t, i] - case.values[t, i]
    if torch.isclose(adv[t, i], case.rewards[t, i] - case.values[t, i], atol=1e-4):
        raise Hint(f"at the truncated step t = {t} of column {i} your advantage is r - V(s): the `done` bug")
    assert torch.isclose(adv[t, i], delta, atol=1e-4), (
        f"at the truncated step t = {t} of column {i}: yours {adv[t, i].item():.4g}, "
        f"expected delta = r + gamma V(s') - V(s) = {delta.item():.4g}")


@check(exercise="gae_advantages", points=2, visibility="public",
       message="The sum over later deltas stops at every episode end: the row after a terminated OR truncated "
               "step belongs to the next episode, whose rewards are none of this one's business. Carry A_{t+1} "
               "back with gamma lam (1 - terminated_t)(1 - truncated_t): masking with terminated alone "
               "bootstraps across the boundary of a time-limited episode.")
def test_stops_at_episode_boundaries(submission, ):
    case = real_rollout(CARTPOLE, seed=2)
    adv = _run(submission.gae_advantages, case)[0]
    for t, i in episode_ends(case):
        kind = "terminated" if case.terminated[t, i] else "truncated"
        cut = case.rewards[t, i] + 0.99 * (1 - case.terminated[t, i]) * case.next_values[t, i] - case.values[t, i]
        assert torch.isclose(adv[t, i], cut, atol=1e-4), (
            f"step t = {t} of column {i} ends its episode ({kind}): its advantage must be its delta alone, "
            f"{cut.item():.4g}; yours is {adv[t, i].item():.4g}, so the next episode leaked into it")


@check(exercise="gae_advantages", points=2, visibility="hidden",
       message="Your advantages or returns differ from GAE's on real CartPole rollouts (8 workers, 40 steps, "
               "a 23-step time limit: terminations and truncations at different steps in different columns), "
               "for several gamma and lambda.")
def test_matches_reference_on_cartpole(submission, reference):
    for seed, gamma, lam in ((0, 0.99, 0.95), (3, 0.9, 0.5), (4, 0.97, 1.0)):
        case = real_rollout(CARTPOLE, seed=seed)
        mine, ref = _run(submission.gae_advantages, case, gamma, lam), _run(reference.gae_advantages, case, gamma, lam)
        assert_close(mine[0], ref[0])
        assert_close(mine[1], ref[1])


@check(exercise="gae_advantages", points=1, visibility="hidden",
       message="On Pendulum rollouts (continuous actions; terminations set by hand at different steps in each "
               "column, truncations from a 15-step time limit) your advantages differ from GAE's.")
def test_matches_reference_on_pendulum(submission, reference):
    case = with_terminations(real_rollout(PENDULUM, n_steps=32, n_envs=4))
    assert_close(_run(submission.gae_advantages, case)[0], _run(reference.gae_advantages, case)[0])


@check(exercise="gae_advantages", points=1, visibility="hidden",
       message="The two limits: lambda = 0 gives the one-step TD error delta_t alone; lambda = 1 gives the "
               "discounted sum of all later deltas up to the episode's end or the rollout's (Monte Carlo, "
               "bootstrapped only where the rollout stops). Check that lam multiplies gamma in the carry.")
def test_lambda_limits(submission, reference):
    case = real_rollout(CARTPOLE, seed=5)
    td = _run(submission.gae_advantages, case, 0.99, 0.0)[0]
    delta = case.rewards + 0.99 * (1 - case.terminated) * case.next_values - case.values
    assert_close(td, delta)
    assert_close(_run(submission.gae_advantages, case, 0.99, 1.0)[0], _run(reference.gae_advantages, case, 0.99, 1.0)[0])


@check(exercise="gae_advantages", points=1, visibility="hidden",
       message="Advantages and returns are fixed numbers for the losses: compute them under torch.no_grad() (or "
               "detach), so that no gradient flows back into the critic through them, even when values "
               "requires grad. (This check counts once the advantages are right.)")
def test_no_gradient(submission, reference):
    case = real_rollout(CARTPOLE, seed=6)
    values = case.values.clone().requires_grad_(True)
    next_values = case.next_values.clone().requires_grad_(True)
    mine = as_pair(submission.gae_advantages(case.rewards, values, next_values, case.terminated,
                                             case.truncated, 0.99, 0.95), case)
    assert not mine[0].requires_grad and not mine[1].requires_grad, "advantages or returns require grad"
    assert_close(mine[0].detach(), _run(reference.gae_advantages, case)[0])


@check(exercise="gae_advantages", points=4, visibility="hidden", timeout=50, after_others=True,
       message="Inside the course's A2C (CartPole-v1, 16 workers x 8 steps, the course's default networks and "
               "hyper-parameters, the reference loss), your advantages should make the greedy policy reach a "
               "mean evaluation return of 475 (5 episodes) within 60,000 environment steps for a majority of 3 "
               "seeds.")
def test_a2c_learns_cartpole(submission, reference):
    require_cartpole_learning(submission.gae_advantages, reference.a2c_loss)


@check(exercise="gae_advantages", points=1, visibility="public", timeout=1,
       message="The advantages and the returns are float32 tensors, as the docstring says (the rollout is "
               "float32): float64 results (NumPy, a float64 accumulator) are not.")
def test_float32(submission):
    case = hand_rollout()
    out = submission.gae_advantages(*case.clone(), 0.9, 0.8)
    as_pair(out, case)
    check_float32(out[0], "advantages")
    check_float32(out[1], "returns")
