"""Checks for ``linear_epsilon(step, eps_start, eps_end, decay_steps) -> epsilon``."""

import numpy as np

from grader.checks import Hint, calls, check
from grader.suites.nb03_dqn.cases import as_epsilon

# (eps_start, eps_end, decay_steps): the course default, and decay lengths that do not divide the steps
SCHEDULES = [(1.0, 0.05, 10_000), (1.0, 0.1, 7), (0.5, 0.02, 3), (0.9, 0.0, 1_000), (0.3, 0.3, 50)]


def _eps(submission, step, start, end, decay):
    return _finite(submission.linear_epsilon(step, start, end, decay), step)


def _finite(value, step) -> float:
    eps = as_epsilon(value)
    if not np.isfinite(eps):
        raise Hint(f"returned {eps} at step {step}; expected a finite epsilon between eps_end and eps_start")
    return eps


def _schedule(submission, steps, start, end, decay) -> np.ndarray:
    """epsilon at each of ``steps``, one call each (in one round trip when graded)."""
    outs = calls(submission.linear_epsilon, [(step, start, end, decay) for step in steps])
    return np.array([_finite(v, step) for v, step in zip(outs, steps)])


@check(exercise="linear_epsilon", points=1, visibility="public",
       message="epsilon must start at eps_start (step 0) and reach eps_end exactly at step decay_steps: "
               "with eps_start = 1, eps_end = 0.05 and decay_steps = 10000, epsilon(0) = 1 and "
               "epsilon(10000) = 0.05.")
def test_endpoints(submission):
    assert abs(_eps(submission, 0, 1.0, 0.05, 10_000) - 1.0) < 1e-9, "step 0"
    assert abs(_eps(submission, 10_000, 1.0, 0.05, 10_000) - 0.05) < 1e-9, "step decay_steps"


@check(exercise="linear_epsilon", points=1, visibility="public",
       message="epsilon falls in a straight line: half-way through the decay (step 5000 of 10000, "
               "eps_start = 1, eps_end = 0.05) it is (1 + 0.05) / 2 = 0.525, and at step 2500 it is "
               "1 - 0.25 * 0.95 = 0.7625. Use a float division step / decay_steps, not //.")
def test_midpoint(submission):
    assert abs(_eps(submission, 5_000, 1.0, 0.05, 10_000) - 0.525) < 1e-9
    assert abs(_eps(submission, 2_500, 1.0, 0.05, 10_000) - 0.7625) < 1e-9


@check(exercise="linear_epsilon", points=1, visibility="public",
       message="After decay_steps epsilon stays at eps_end: with eps_start = 1, eps_end = 0.05 and decay_steps = "
               "10000, epsilon(20000) = 0.05, not 1 - 2 * 0.95 = -0.9 (a negative epsilon never explores). Clip "
               "the fraction of the decay at 1: min(step / decay_steps, 1).")
def test_stays_at_eps_end(submission):
    eps0 = _eps(submission, 0, 1.0, 0.05, 10_000)
    if abs(eps0 - 1.0) > 1e-9:  # a constant eps_end stays at eps_end too, but it is no schedule
        raise Hint(f"epsilon(0) = {eps0:.6g}; the schedule must start at eps_start = 1 (staying at eps_end "
                   "afterwards counts once it does)")
    for step in (10_001, 20_000, 1_000_000):
        eps = _eps(submission, step, 1.0, 0.05, 10_000)
        assert abs(eps - 0.05) < 1e-9, f"your epsilon({step}) = {eps:.6g}"


@check(exercise="linear_epsilon", points=2, visibility="hidden",
       message="After decay_steps, epsilon must stay at eps_end for ever (neither keep falling below it "
               "nor creep back up): clip the fraction of the decay at 1, min(step / decay_steps, 1). (This "
               "check counts once the schedule starts at eps_start.)")
def test_flat_after_decay(submission):
    for start, end, decay in SCHEDULES:
        eps0 = _eps(submission, 0, start, end, decay)
        if abs(eps0 - start) > 1e-9:  # a constant eps_end is flat too, but it is no schedule
            raise Hint(f"epsilon(0) = {eps0:.6g} with eps_start = {start}, eps_end = {end}: the schedule must start "
                       "at eps_start (the flat part after decay_steps counts once it does)")
        for step in (decay, decay + 1, 2 * decay + 3, 10 * decay, 10**7):
            eps = _eps(submission, step, start, end, decay)
            if abs(eps - end) > 1e-9:
                raise Hint(f"epsilon({step}) = {eps:.6g} with eps_start = {start}, eps_end = {end}, "
                           f"decay_steps = {decay}; expected {end}")


@check(exercise="linear_epsilon", points=1, visibility="hidden",
       message="epsilon should never increase with the step and should stay between eps_end and eps_start, "
               "going from eps_start (step 0) down to eps_end.")
def test_monotone_and_bounded(submission):
    for start, end, decay in SCHEDULES:
        values = _schedule(submission, range(0, 3 * decay + 2), start, end, decay)
        assert np.all(np.diff(values) <= 1e-12), "increases"
        assert np.all((values >= end - 1e-12) & (values <= start + 1e-12)), "out of bounds"
        # a constant is monotone and bounded too: the schedule must also go from eps_start to eps_end
        if abs(values[0] - start) > 1e-9 or abs(values[-1] - end) > 1e-9:
            raise Hint(f"with eps_start = {start}, eps_end = {end}, decay_steps = {decay} your epsilon goes from "
                       f"{values[0]:.6g} (step 0) to {values[-1]:.6g} (step {len(values) - 1}); expected from "
                       "eps_start to eps_end")


@check(exercise="linear_epsilon", points=1, visibility="hidden",
       message="Your schedule differs from the straight line eps_start + min(step / decay_steps, 1) * "
               "(eps_end - eps_start) at some steps (also when decay_steps does not divide the step, "
               "e.g. step 2 of 7; an exponential decay is not linear).")
def test_matches_reference(submission, reference):
    for start, end, decay in SCHEDULES:
        steps = sorted(set(range(0, min(decay, 40) + 1)) | {1, decay // 3, decay // 2, decay - 1, decay})
        for step, mine in zip(steps, _schedule(submission, steps, start, end, decay)):
            assert abs(mine - reference.linear_epsilon(step, start, end, decay)) < 1e-9, (step, start, end, decay)
