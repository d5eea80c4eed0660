"""Checks for ``ou_noise_step(x, kappa, x_bar, sigma, dt, rng) -> x_next``.

One step from a fixed x is Gaussian with mean x + kappa (x_bar - x) dt and variance
sigma^2 dt in every dimension. The statistical checks use fixed seeds and
N = 4000 steps, with a tolerance of 5 standard errors per statistic (mean:
sqrt(sigma^2 dt / N); variance: sigma^2 dt sqrt(2 / (N - 1))), so a correct
answer fails with probability < 1e-5 whatever its way of drawing z.
"""

import numpy as np

from grader.checks import Hint, calls, check

N = 4000
X = np.array([1.0, -0.5, 0.0, 2.0, -1.5, 0.3])  # a different current noise in each dimension


def _step(submission, x, kappa, x_bar, sigma, dt, rng):
    return _valid(submission.ou_noise_step(x, kappa, x_bar, sigma, dt, rng), x)


def _valid(out, x):
    out = np.asarray(out, dtype=float) if isinstance(out, (np.ndarray, list, tuple)) else out
    if not isinstance(out, np.ndarray) or out.shape != x.shape:
        shape = out.shape if isinstance(out, np.ndarray) else type(out).__name__
        raise Hint(f"returned {shape}; expected an array of the same shape as x, {x.shape}: one value per "
                   "action dimension")
    if not np.all(np.isfinite(out)):
        raise Hint("returned values that contain nan or inf; expected a finite x_next")
    return out


def _steps(submission, x, kappa, x_bar, sigma, dt, seed, n=N):
    rng = np.random.default_rng(seed)
    outs = calls(submission.ou_noise_step, [(x.copy(), kappa, x_bar, sigma, dt, rng) for _ in range(n)])
    return np.stack([_valid(out, x) for out in outs])  # (n, act_dim)


@check(exercise="ou_noise_step", points=2, visibility="public",
       message="With sigma = 0 one step is the mean reversion alone: x' = x + kappa * (x_bar - x) * dt. From "
               "x = [1, -2, 0.5] with kappa = 0.15, x_bar = 0.5, dt = 0.1 that is [0.9925, -1.9625, 0.5].")
def test_mean_reversion_without_noise(submission):
    x = np.array([1.0, -2.0, 0.5])
    out = _step(submission, x, 0.15, 0.5, 0.0, 0.1, np.random.default_rng(0))
    np.testing.assert_allclose(out, [0.9925, -1.9625, 0.5], atol=1e-12)


@check(exercise="ou_noise_step", points=1, visibility="public",
       message="The noise term is sigma * sqrt(dt) * z: its variance over a step of length dt is sigma^2 * dt. "
               "From x = 0 (= x_bar, so there is no pull) with sigma = 0.5 and dt = 0.04, one step in 4000 action "
               "dimensions must have a standard deviation of about 0.5 * sqrt(0.04) = 0.1 (sigma * dt gives "
               "0.02, sigma alone 0.5).")
def test_noise_scale_is_sigma_sqrt_dt(submission):
    x = np.zeros(4000)  # one draw per dimension: 4000 independent samples of one step
    out = _step(submission, x, 0.15, 0.0, 0.5, 0.04, np.random.default_rng(11))
    std = out.std(ddof=1)
    if std == 0:
        raise Hint("x_next is the same in every dimension: draw one standard normal per dimension, "
                   "rng.standard_normal(x.shape)")
    # 5 standard errors of a sample std (0.1 / sqrt(2 * 3999) = 0.0011): a right answer fails with p < 1e-6
    assert abs(std - 0.1) < 5 * 0.1 / np.sqrt(2 * (len(x) - 1)), f"your step's standard deviation = {std:.4g}"


@check(exercise="ou_noise_step", points=1, visibility="public",
       message="Return a new array and leave x unchanged: `x += ...` (or x[:] = ...) overwrites the "
               "caller's noise state. Write x_next = x + ... instead. (This check counts once x_next is one "
               "small step away from x.)")
def test_x_is_left_unchanged(submission):
    x = X.copy()
    out = _step(submission, x, 0.15, 0.0, 0.2, 0.01, np.random.default_rng(1))
    np.testing.assert_array_equal(x, X)
    # leaving x alone counts only for a step: x_next moves, but only a little (by about sigma * sqrt(dt) = 0.02)
    if np.array_equal(out, X) or np.abs(out - X).max() > 1.0:
        raise Hint(f"x_next = {np.round(out, 3).tolist()} from x = {X.tolist()} (kappa = 0.15, x_bar = 0, sigma = 0.2, "
                   "dt = 0.01): one step must move x a little (by about sigma * sqrt(dt) = 0.02), neither leave it "
                   "as it is nor jump away")


@check(exercise="ou_noise_step", points=3, visibility="hidden",
       message="Over many steps from the same x, x' should have mean x + kappa * (x_bar - x) * dt and variance "
               "sigma^2 * dt in every dimension: the noise term is sigma * sqrt(dt) * z with z ~ N(0, 1) "
               "(sigma * z or sigma * dt * z give the wrong variance; check the mean-reversion term too).")
def test_one_step_mean_and_variance(submission):
    kappa, x_bar, sigma, dt = 2.0, 0.3, 0.4, 0.05
    steps = _steps(submission, X, kappa, x_bar, sigma, dt, seed=2)
    mean, var = X + kappa * (x_bar - X) * dt, sigma**2 * dt
    got_mean, got_var = steps.mean(axis=0), steps.var(axis=0, ddof=1)
    if np.any(np.abs(got_var - var) > 5 * var * np.sqrt(2 / (N - 1))):
        raise Hint(f"the variance of one step is about {got_var.mean():.3g} per dimension; "
                   f"expected sigma^2 * dt = {var:.3g}")
    if np.any(np.abs(got_mean - mean) > 5 * np.sqrt(var / N)):
        raise Hint("the mean of one step is off: expected x + kappa * (x_bar - x) * dt in every dimension")


@check(exercise="ou_noise_step", points=1, visibility="hidden",
       message="Each action dimension needs its own standard normal draw (rng.standard_normal(x.shape)); "
               "one scalar draw shared by all dimensions moves them in lockstep.")
def test_independent_noise_per_dimension(submission):
    steps = _steps(submission, np.zeros(6), 0.15, 0.0, 1.0, 0.01, seed=3)
    if np.any(steps.std(axis=0) == 0):
        raise Hint("x_next is the same on every call in some action dimension: no noise was added there")
    corr = np.corrcoef(steps.T)[np.triu_indices(6, k=1)]
    assert np.all(np.abs(corr) < 5 / np.sqrt(N))
    _step(submission, np.zeros(1), 0.15, 0.0, 1.0, 0.01, np.random.default_rng(4))  # and a 1-dim action


@check(exercise="ou_noise_step", points=1, visibility="hidden",
       message="Draw z from the rng argument (rng.standard_normal), not from np.random or a generator "
               "created inside the function: the same seed must give the same noise, and successive calls "
               "must give new noise.")
def test_uses_the_given_rng(submission):
    runs = []
    for _ in range(2):
        rng = np.random.default_rng(5)
        x, path = X.copy(), []
        for _ in range(5):
            x = _step(submission, x, 0.15, 0.0, 0.2, 0.01, rng)
            path.append(x)
        runs.append(np.stack(path))
    np.testing.assert_array_equal(runs[0], runs[1])
    rng = np.random.default_rng(7)
    first, second = (_step(submission, X.copy(), 0.15, 0.0, 0.2, 0.01, rng) for _ in range(2))
    assert not np.allclose(first, second), "two calls with one rng gave the same noise"
