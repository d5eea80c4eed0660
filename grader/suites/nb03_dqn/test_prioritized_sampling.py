"""Checks for ``prioritized_sampling(td_errors, alpha, beta, eps) -> (probs, weights)``."""

import numpy as np

from grader.checks import Hint, check
from grader.suites.nb03_dqn.cases import as_probs_weights, check_prioritised, show


def _sample(submission, td_errors, alpha, beta, **kw):
    td_errors = np.asarray(td_errors, dtype=np.float64)
    return as_probs_weights(submission.prioritized_sampling(td_errors.copy(), alpha, beta, **kw), len(td_errors))


def _td_errors(n: int, seed: int) -> np.ndarray:
    """Heavy-tailed TD errors of both signs, a few exactly zero (never replayed without the eps)."""
    rng = np.random.default_rng(seed)
    td = rng.standard_t(df=3, size=n)
    td[rng.choice(n, size=max(1, n // 20), replace=False)] = 0.0
    return td


@check(exercise="prioritized_sampling", points=2, visibility="public",
       message="TD errors [1, -3] with alpha = 1, beta = 1: priorities |delta| + eps = [1, 3], probabilities "
               "P = [0.25, 0.75]; N * P = [0.5, 1.5], so the weights (N P)^(-beta) = [2, 2/3], divided by "
               "their maximum, are [1, 1/3].")
def test_hand_computed(submission):
    probs, weights = _sample(submission, [1.0, -3.0], 1.0, 1.0)
    assert np.allclose(probs, [0.25, 0.75], atol=1e-5), f"your probs = {show(probs)}"
    assert np.allclose(weights, [1.0, 1 / 3], atol=1e-5), f"your weights = {show(weights)}"


@check(exercise="prioritized_sampling", points=1, visibility="public",
       message="eps goes inside the power: p_i = |delta_i| + eps, then P(i) = p_i^alpha / sum_k p_k^alpha. TD "
               "errors [0, 3] with eps = 1, alpha = 0.5, beta = 1: priorities [1, 4], p^alpha = [1, 2], P = "
               "[1/3, 2/3]; N * P = [2/3, 4/3], weights [1.5, 0.75] / 1.5 = [1, 0.5]. Adding eps after the "
               "power (|delta|^alpha + eps = [1, 2.732]) gives P = [0.268, 0.732].")
def test_eps_inside_the_power(submission):
    probs, weights = _sample(submission, [0.0, 3.0], 0.5, 1.0, eps=1.0)
    assert np.allclose(probs, [1 / 3, 2 / 3], atol=1e-5), f"your probs = {show(probs)}"
    assert np.allclose(weights, [1.0, 0.5], atol=1e-5), f"your weights = {show(weights)}"


@check(exercise="prioritized_sampling", points=1, visibility="public",
       message="The probabilities must be non-negative and sum to 1, and the importance weights must lie in "
               "(0, 1] with a maximum of exactly 1 (divide them by their maximum); td_errors must not be "
               "modified. A larger |delta| must give a larger probability and a smaller weight.")
def test_normalised(submission):
    td = _td_errors(200, seed=0)
    given = td.copy()
    out = submission.prioritized_sampling(given, 0.6, 0.4)
    if not np.array_equal(given, td):
        raise Hint("td_errors was modified in place")
    probs, weights = as_probs_weights(out, len(td))
    assert np.all(probs >= 0) and abs(probs.sum() - 1) < 1e-9, "probabilities"
    if abs(weights.max() - 1) > 1e-9:
        raise Hint(f"the largest weight is {weights.max():.4g}; normalise the weights by their maximum")
    assert np.all(weights > 0), "weights"
    check_prioritised(td, probs, weights)  # a uniform answer is normalised too, but it is no prioritisation


@check(exercise="prioritized_sampling", points=1, visibility="hidden",
       message="alpha = 0 must give uniform sampling (P = 1/N for every transition), and beta = 0 must give "
               "weights that are all 1 (no correction), while with alpha > 0 the probabilities still grow "
               "with |delta|.")
def test_alpha_zero_uniform_beta_zero_ones(submission):
    td = _td_errors(50, seed=1)
    probs, _ = _sample(submission, td, 0.0, 0.4)
    np.testing.assert_allclose(probs, np.full(len(td), 1 / len(td)), rtol=1e-9)
    probs, weights = _sample(submission, td, 0.6, 0.0)
    np.testing.assert_allclose(weights, np.ones(len(td)), rtol=1e-9)
    check_prioritised(td, probs)  # uniform probabilities and unit weights are right for alpha = 0, beta = 0 only


@check(exercise="prioritized_sampling", points=1, visibility="hidden",
       message="A TD error of -2 is as surprising as one of +2: the priority is |delta| + eps, so flipping "
               "the sign of the TD errors must change neither the probabilities nor the weights.")
def test_sign_does_not_matter(submission):
    td = _td_errors(50, seed=2)
    probs, weights = _sample(submission, td, 0.6, 0.4)
    for a, b in zip((probs, weights), _sample(submission, -td, 0.6, 0.4)):
        np.testing.assert_allclose(a, b, rtol=1e-9)
    check_prioritised(td, probs, weights)  # zeros, or a uniform answer, ignore the sign too


@check(exercise="prioritized_sampling", points=2, visibility="hidden",
       message="Your probabilities differ from P(i) = p_i^alpha / sum_k p_k^alpha with p_i = |delta_i| + eps "
               "(check alpha, the eps, which keeps a zero-error transition replayable, and the sum over all N).")
def test_probabilities_match_reference(submission, reference):
    for seed, n in enumerate((10, 257, 1000)):
        td = _td_errors(n, seed=10 + seed)
        for alpha in (0.3, 0.6, 1.0):
            for eps in (1e-6, 0.01):
                probs, _ = _sample(submission, td, alpha, 0.4, eps=eps)
                expected, _ = reference.prioritized_sampling(td.copy(), alpha, 0.4, eps=eps)
                np.testing.assert_allclose(probs, expected, rtol=1e-6, atol=1e-12)


@check(exercise="prioritized_sampling", points=2, visibility="hidden",
       message="Your importance weights differ from w_i = (N * P(i))^(-beta) / max_k (N * P(k))^(-beta), "
               "computed from the sampling probabilities P (alpha enters through P only; do not apply it "
               "again, and do not compute the weights from the raw priorities).")
def test_weights_match_reference(submission, reference):
    for seed, n in enumerate((10, 257, 1000)):
        td = _td_errors(n, seed=20 + seed)
        for alpha, beta in ((0.6, 0.4), (0.6, 1.0), (0.3, 0.7)):
            _, weights = _sample(submission, td, alpha, beta)
            _, expected = reference.prioritized_sampling(td.copy(), alpha, beta)
            np.testing.assert_allclose(weights, expected, rtol=1e-6, atol=1e-12)
