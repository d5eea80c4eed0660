"""Checks for ``n_step_advantages(rewards, values, next_values, terminated, truncated, gamma, n) ->
advantages``, every input (T, N)."""

import torch

from grader.checks import Hint, check
from grader.suites.common import check_float32
from grader.suites.nb09_a2c_gae.cases import (CARTPOLE, as_grid, assert_close, describe, episode_ends,
                                                 hand_rollout, real_rollout)


def _run(fn, case, gamma, n):
    return as_grid(fn(*case.clone(), gamma, n), case, "advantages")


@check(exercise="n_step_advantages", points=3, visibility="public", timeout=3,
       message="A^(n)_t = r_t + ... + gamma^(k-1) r_{t+k-1} + gamma^k (1 - terminated) V(s_{t+k}) - V(s_t), with "
               "k = n unless the episode or the rollout ends first. Here n = 2, gamma = 0.5. Column 0, t = 0: "
               "1 + 0.5 * 2 + 0.25 * V(s_2) - 10 = 1 + 1 + 3 - 10 = -5; t = 1: 2 + 0.5 * 3 + 0 (terminated at "
               "t = 2) - 11 = -7.5; t = 2: 3 - 12 = -9. Column 1, t = 0: 1 + 0.5 * 2 + 0.25 * 112 (truncated at "
               "t = 1: the real last state still counts) - 110 = -80; t = 4 (last row): 1 + 0.5 * 111 - 110 "
               "= -53.5.")
def test_hand_computed(submission):
    case = hand_rollout()
    adv = _run(submission.n_step_advantages, case, 0.5, 2)
    expected = torch.tensor([[-5.0, -7.5, -9.0, -5.0, -3.0], [-80.0, -53.0, -80.0, -53.0, -53.5]]).T
    assert torch.allclose(adv, expected), describe(adv, expected)


@check(exercise="n_step_advantages", points=2, visibility="public",
       message="The window stops at the step where the episode ends: it bootstraps there from next_values "
               "(the real last observation) if the episode was truncated, from 0 if it terminated, and never "
               "reads the next episode's rewards. (With a done flag, a truncated window would bootstrap from 0; "
               "without any flag, it would run into the next episode.)")
def test_stops_at_episode_ends(submission):
    case = real_rollout(CARTPOLE, seed=7)
    n, gamma = 6, 0.9
    adv = _run(submission.n_step_advantages, case, gamma, n)
    for t, i in episode_ends(case):
        if t == 0:
            continue
        s = t - 1  # the window from t - 1 has two steps: t - 1 and the ending step t
        expected = (case.rewards[s, i] + gamma * case.rewards[t, i]
                    + gamma ** 2 * (1 - case.terminated[t, i]) * case.next_values[t, i] - case.values[s, i])
        kind = "terminated" if case.terminated[t, i] else "truncated"
        assert torch.isclose(adv[s, i], expected, atol=1e-3), (
            f"column {i}: the episode ends ({kind}) at t = {t}; the advantage at t = {s} should use two rewards "
            f"and {'no bootstrap' if kind == 'terminated' else 'gamma^2 V(real last state)'}: expected "
            f"{expected.item():.4g}, yours {adv[s, i].item():.4g}")


@check(exercise="n_step_advantages", points=2, visibility="hidden",
       message="Your n-step advantages differ from the reference on real CartPole rollouts (terminations and "
               "truncations inside), for n = 1, 3, 8 and n longer than the rollout (the window then stops at the "
               "rollout's last row and bootstraps from next_values there).")
def test_matches_reference_on_cartpole(submission, reference):
    for seed, gamma, n in ((0, 0.99, 1), (3, 0.9, 3), (4, 0.97, 8), (5, 0.99, 100)):
        case = real_rollout(CARTPOLE, seed=seed)
        assert_close(_run(submission.n_step_advantages, case, gamma, n), _run(reference.n_step_advantages, case, gamma, n),
                     atol=1e-3)


@check(exercise="n_step_advantages", points=1, visibility="hidden",
       message="Bootstrap with gamma^k V(s_{t+k}) after k rewards (the exponent equals the number of rewards, "
               "not one more), and subtract V(s_t): with n = 1 the advantage is the TD error "
               "r_t + gamma (1 - terminated_t) V(s_{t+1}) - V(s_t). No gradient may flow through the result.")
def test_one_step_is_the_td_error(submission):
    case = real_rollout(CARTPOLE, seed=8)
    values = case.values.clone().requires_grad_(True)
    next_values = case.next_values.clone().requires_grad_(True)
    adv = submission.n_step_advantages(case.rewards, values, next_values, case.terminated, case.truncated, 0.9, 1)
    adv = as_grid(adv, case, "advantages")
    if adv.requires_grad:
        raise Hint("the advantages require grad (values and next_values came with requires_grad=True, as a "
                   "critic's outputs do): detach both (or compute under torch.no_grad())")
    assert_close(adv, case.rewards + 0.9 * (1 - case.terminated) * case.next_values - case.values)


@check(exercise="n_step_advantages", points=1, visibility="public", timeout=1,
       message="The advantages are a float32 tensor, as the docstring says (the rollout is float32): a float64 "
               "result (NumPy, a float64 accumulator) is not.")
def test_float32(submission):
    case = hand_rollout()
    adv = submission.n_step_advantages(*case.clone(), 0.9, 2)
    as_grid(adv, case, "advantages")
    check_float32(adv, "advantages")
