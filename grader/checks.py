"""How a check is declared: points, visibility and the student-facing message,
once, on the check itself.

    @check(exercise="greedy_policy", points=2, visibility="hidden",
           message="Your greedy policy is not optimal on FrozenLake ...")
    def test_greedy_policy_is_optimal_on_frozenlake(submission, reference): ...

A check is an ordinary pytest test. ``submission.<exercise>`` is the student's
function (or the reference solution when the suite is run on its own),
``reference`` the solutions module (hidden checks only: the student bundle has
no solutions). The decorator's arguments must be literals: the grader reads
them from the source without importing the suite (see ``grader/authoring/registry.py``).

Failure messages. ``message`` is what a student reads when the check fails.
For a public check the report adds the assertion's own text; for a hidden
check it never does (it could reveal expected values), except for a
:class:`Hint`, which a check raises deliberately with text that is safe to
show: ``raise Hint("you returned shape (16, 4); expected one value per state")``.
"""

from __future__ import annotations

import os

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, TypeVar

F = TypeVar("F", bound=Callable)

Visibility = Literal["public", "hidden"]
Tier = Literal["standard", "extended"]
DEFAULT_TIMEOUT_S = 5.0
TIME_SCALE_ENV_VAR = "GRADER_TIME_SCALE"
EXTENDED_ENV_VAR = "GRADER_EXTENDED"


def extended_tier() -> bool:
    """Whether the extended tier is graded too (``GRADER_EXTENDED=1``, ``grader check --extended``)."""
    return os.environ.get(EXTENDED_ENV_VAR, "").strip().lower() in ("1", "true", "yes")


def time_scale() -> float:
    """Factor on every check's time limit (``GRADER_TIME_SCALE``, default 1), for
    machines slower than the one the limits were measured on."""
    try:
        return max(0.1, float(os.environ.get(TIME_SCALE_ENV_VAR, "1")))
    except ValueError:
        return 1.0


@dataclass(frozen=True)
class CheckSpec:
    exercise: str
    points: float
    visibility: Visibility
    message: str
    timeout: float = DEFAULT_TIMEOUT_S  # CPU seconds of the student's code in this check (see grader/judging/protocol.py)
    after_others: bool = False  # run last, and only if every other check of the exercise passed
    tier: Tier = "standard"  # "extended": longer checks, graded only when asked for


class Hint(AssertionError):
    """A failure whose text is written for students and shown even for hidden checks."""


def check(*, exercise: str, points: float, visibility: Visibility, message: str,
          timeout: float = DEFAULT_TIMEOUT_S, after_others: bool = False,
          tier: Tier = "standard") -> Callable[[F], F]:
    """Declare a pytest test as a graded check (see the module docstring).

    ``after_others=True`` is for expensive checks (training an agent): they run
    after the exercise's other checks and are not run, scoring 0, unless all
    of those passed -- a learning check cannot pass with wrong arithmetic anyway,
    and a student should fix the cheap, specific failures first.

    ``tier="extended"`` marks a check too long for routine grading (minutes of
    training): the grader leaves it out, and its points out of the totals,
    unless asked for with ``grader check --extended``.
    """
    if visibility not in ("public", "hidden"):
        raise ValueError(f"visibility must be 'public' or 'hidden', got {visibility!r}")
    if tier not in ("standard", "extended"):
        raise ValueError(f"tier must be 'standard' or 'extended', got {tier!r}")
    if points <= 0:
        raise ValueError("a check must be worth a positive number of points")
    spec = CheckSpec(exercise, float(points), visibility, message, float(timeout), bool(after_others), tier)

    def decorate(fn: F) -> F:
        fn.__check__ = spec
        return fn

    return decorate


def check_title(check_name: str) -> str:
    """A check's name as reports write it: ``test_terminal_states`` -> "terminal states"."""
    return check_name.removeprefix("test_").replace("_", " ")


def calls(fn: Callable, arg_tuples) -> list:
    """``[fn(*args) for args in arg_tuples]``, in order. When graded, ``fn`` runs in the student
    process and this is one round trip instead of one per call: use it for checks that call a
    function thousands of times (sampling, schedules). Arguments shared between the tuples (an rng)
    are the same object in every call, as in the loop."""
    arg_tuples = list(arg_tuples)
    many = getattr(fn, "map", None)
    return many(arg_tuples) if many is not None else [fn(*args) for args in arg_tuples]
