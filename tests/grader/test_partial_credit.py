"""The rule of partial credit (grader/judging/runner.py: partial_credit), proven on the catalogue itself:
for every exercise of every notebook, an answer that fails any check of its equation keeps at
most half of the exercise's points, its property checks do not count, and the report says why;
an answer that fails only property checks loses only those. (That each realistic wrong equation
is caught by a check of the equation: tests/grader/test_buggy_answers.py.)"""

import json

import pytest

from grader.checks import check_title
from grader.authoring.registry import load_suite, suite_keys
from grader.cohort.report import format_json, format_text
from grader.judging.runner import CHECK_STATUSES, CheckResult, ExerciseReport, SubmissionReport, partial_credit

SUITES = [load_suite(k, extended=True) for k in suite_keys()]
EXERCISES = [(s, ex) for s in SUITES for ex in s.exercises]


def _graded(suite, exercise, failing: set[str]) -> list[CheckResult]:
    """The verdicts of an answer that fails ``failing`` and passes every other check (a learning
    check did not run if anything else failed: the judge gates it)."""
    out = []
    for c in suite.checks_for(exercise):
        if c.name in failing:
            status = "failed"
        elif c.spec.after_others and failing:
            status = "not_run"
        else:
            status = "passed"
        out.append(CheckResult(c.name, c.spec.points if status == "passed" else 0.0, c.spec.points,
                               c.spec.visibility, status, "" if status == "passed" else c.spec.message))
    return out


@pytest.mark.parametrize("suite, exercise", EXERCISES, ids=[ex for _, ex in EXERCISES])
def test_failing_any_equation_check_keeps_at_most_half(suite, exercise):
    equation = suite.equation_checks_for(exercise)
    total = suite.points_for(exercise)
    for wrong in equation:
        results = _graded(suite, exercise, {wrong})
        why = partial_credit(suite, exercise, results)
        assert sum(r.points for r in results) <= total / 2 + 1e-9, (exercise, wrong)
        assert "not every check of the equation passed" in why
        for r in results:
            if r.name not in equation and r.status != "not_run":
                assert r.status == "not_counted" and r.points == 0, (exercise, r.name)
                assert r.feedback.startswith("counts once your values are right")
                assert check_title(wrong) in r.feedback  # it names the check of the equation that failed
            if r.status == "passed" and r.points < r.possible:
                assert "at most half" in r.feedback


@pytest.mark.parametrize("suite, exercise", EXERCISES, ids=[ex for _, ex in EXERCISES])
def test_failing_only_property_checks_costs_only_them(suite, exercise):
    equation = set(suite.equation_checks_for(exercise))
    for c in suite.checks_for(exercise):
        if c.name in equation:
            continue
        results = _graded(suite, exercise, {c.name})
        assert partial_credit(suite, exercise, results) == ""
        lost = suite.points_for(exercise) - sum(r.points for r in results)
        learning = sum(o.spec.points for o in suite.checks_for(exercise) if o.spec.after_others and o is not c)
        assert lost == c.spec.points + learning, (exercise, c.name)


@pytest.mark.parametrize("suite, exercise", EXERCISES, ids=[ex for _, ex in EXERCISES])
def test_a_right_answer_keeps_every_point(suite, exercise):
    results = _graded(suite, exercise, set())
    assert partial_credit(suite, exercise, results) == ""
    assert sum(r.points for r in results) == suite.points_for(exercise)


def test_scaled_shares_add_up_to_exactly_half():
    suite = load_suite("nb01_mdp")
    results = _graded(suite, "policy_evaluation", {"test_matches_exact_solution_on_random_mdps"})
    partial_credit(suite, "policy_evaluation", results)
    assert round(sum(r.points for r in results), 9) == 5.5  # of 11; the equation checks that passed hold 8
    assert all(r.points == round(r.points, 2) for r in results)  # hundredths of a point


def test_the_report_says_why_a_check_did_not_count():
    suite = load_suite("nb01_mdp")
    results = _graded(suite, "bellman_optimality_backup", {"test_terminal_states"})
    why = partial_credit(suite, "bellman_optimality_backup", results)
    ex = ExerciseReport("bellman_optimality_backup", "graded", f"6/7 checks passed; {why}", results)
    report = SubmissionReport("01_mdp-alice.ipynb", "01_mdp", "", [ex])
    text = format_text(report)
    assert "[NOT COUNTED] contraction (hidden, 0/1)" in text
    assert "counts once your values are right (the checks of the equation that did not pass: terminal states)" in text
    assert "not every check of the equation passed (terminal states): at most half of the points, and 2 property " \
        "checks not counted" in text
    (data,) = json.loads(format_json([report]))
    assert {c["status"] for c in data["exercises"][0]["checks"]} == {"passed", "failed", "not_counted"}
    assert data["points"] <= 6


def test_check_in_the_notebook_says_a_property_waits_for_the_equation():
    import numpy as np

    from grader.authoring.notebook import check

    def ou_noise_step(x, kappa, x_bar, sigma, dt, rng):  # mean reversion without dt: a wrong equation
        return x + kappa * (x_bar - x) + sigma * np.sqrt(dt) * rng.standard_normal(x.shape)

    report = check("ou_noise_step", {"ou_noise_step": ou_noise_step, "np": np})
    text = repr(report)
    assert "FAIL  mean reversion without noise" in text
    assert "ok    x is left unchanged  (counts once your values are right: see the failures)" in text


def test_cohort_stats_count_a_check_not_counted_as_passed():
    from grader.cohort.stats import cohort_stats, format_stats

    suite = load_suite("nb01_mdp")
    reports = []
    for i, failing in enumerate([{"test_terminal_states"}, set()]):
        exercises = []
        for name in suite.exercises:
            results = _graded(suite, name, failing if name == "bellman_optimality_backup" else set())
            partial_credit(suite, name, results)
            exercises.append(ExerciseReport(name, "graded", "", results))
        reports.append(SubmissionReport(f"01_mdp-s{i}.ipynb", "01_mdp", "", exercises).to_dict())
    (nb,) = cohort_stats(reports).notebooks
    contraction = nb.checks["bellman_optimality_backup", "test_contraction"]
    assert contraction.passed == contraction.judged == 2 and contraction.wrong == 0
    assert "passed by 100% of 2 (1 not counted)" in format_stats(cohort_stats(reports))


def test_every_consumer_knows_every_status():
    from grader.cohort import report, stats
    from grader.judging.protocol import STATUSES

    assert set(report._MARK) == set(CHECK_STATUSES)
    assert set(stats.JUDGED) | {"not_implemented", "not_run"} == set(CHECK_STATUSES)
    assert set(CHECK_STATUSES) - set(STATUSES) == {"not_counted"}  # the grader's own, never a judge's record
