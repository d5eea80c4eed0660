"""Grade submissions: extraction, one judge per exercise, points.

Points are awarded here, in the grader's process, from the catalogue
(:mod:`grader.authoring.registry`) and the validated records of the exercise's judge, the
trusted process that ran the checks on what the student's functions did (see
:mod:`grader.judging.protocol`): a check earns its points only if every record for it
says ``passed``, and then only as far as the rule of partial credit allows
(:func:`partial_credit`: a wrong equation keeps at most half of its exercise).
A problem with one exercise -- a stub, a syntax error, a crash, a timeout, a
hostile cell -- costs that exercise only; a problem with the file costs that
submission only.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from fractions import Fraction
from pathlib import Path

from grader.checks import check_title, time_scale
from grader.judging.extract import Exercise, Status, Submission, SubmissionError, parse_submission
from grader.judging.printed import describe as describe_output
from grader.authoring.registry import Suite, load_suite, suite_for_notebook, suite_keys
from grader.judging.launcher import run_judge
from grader.judging.protocol import CheckStatus, ExerciseStatus


# What a check's line in a report can say. The judge's records carry the first six
# (grader.judging.protocol.STATUSES); "not_counted" is decided here, by partial_credit: the check passed, but it
# tests a property of an exercise whose equation is wrong, so it earns nothing yet.
CHECK_STATUSES = tuple(CheckStatus)


@dataclass
class CheckResult:
    name: str
    points: float  # earned
    possible: float
    visibility: str
    status: str  # passed / failed / error / timeout / not_implemented / not_run / not_counted (see CHECK_STATUSES)
    feedback: str = ""  # what the student reads; empty when passed


@dataclass
class ExerciseReport:
    name: str
    status: str  # graded / missing / not_implemented / syntax_error / load_error / stopped / unreadable
    # / sandbox_error (the grader could not lock the student in: its problem, not the student's)
    summary: str  # one line for the student
    checks: list[CheckResult] = field(default_factory=list)
    output: str = ""  # what the student's code printed during the checks, cut, with a note (grader.judging.printed)

    @property
    def points(self) -> float:
        return sum(c.points for c in self.checks)

    @property
    def possible(self) -> float:
        return sum(c.possible for c in self.checks)


@dataclass
class SubmissionReport:
    path: str
    notebook: str | None
    error: str = ""  # set when the file could not be graded at all (its exercises then score 0, "unreadable")
    exercises: list[ExerciseReport] = field(default_factory=list)

    @property
    def points(self) -> float:
        return sum(e.points for e in self.exercises)

    @property
    def possible(self) -> float:
        return sum(e.possible for e in self.exercises)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["points"], d["possible"] = self.points, self.possible
        for e, ed in zip(self.exercises, d["exercises"]):
            ed["points"], ed["possible"] = e.points, e.possible
        return d


def identify_suite(path: Path, notebook: str | None, extended: bool | None = None) -> Suite | None:
    """Which notebook a submission answers: its metadata, else its file name
    (``01_mdp.ipynb``, ``01_mdp-alice.ipynb``, ``alice_01_mdp.py``)."""
    suite = suite_for_notebook(notebook, extended) if notebook else None
    if suite is not None:
        return suite
    for key in suite_keys():
        if key[2:] in path.stem:
            return load_suite(key, extended)
    return None


def open_submission(path: str | Path, notebook: str | None = None, extended: bool | None = None
                    ) -> tuple[Suite | None, Submission | None, SubmissionReport | None]:
    """Which suite ``path`` answers and its parsed exercises, or the report of a file that cannot
    be graded (``(suite, None, report)``; ``suite`` is None when no notebook is known). Never raises.

    An unreadable file whose notebook is known (from its name or ``notebook``) scores 0 of that
    notebook's possible points, every check "not run" with the reason -- never 0 of 0, so that a
    gradebook's totals and a cohort's pass rates count it."""
    path = Path(path)
    try:
        parsed, problem = parse_submission(path), ""
    except SubmissionError as err:  # the file decides nothing then; its name may still tell the notebook
        parsed, problem = None, str(err)
    meta_notebook = notebook if notebook is not None else parsed.notebook if parsed is not None else None
    suite = identify_suite(path, meta_notebook, extended)
    if suite is None:
        known = ", ".join(k[2:] for k in suite_keys())
        return None, None, SubmissionReport(str(path), None, f"{path}: cannot tell which notebook this answers "
                                            f"(name the file after one of: {known}, or pass --notebook)")
    if parsed is None:
        return suite, None, unreadable_report(path, suite, problem)
    return suite, parsed.locate(suite.exercises), None


def unreadable_report(path: str | Path, suite: Suite, reason: str) -> SubmissionReport:
    """0 of ``suite``'s possible points, with ``reason`` on every exercise."""
    report = SubmissionReport(str(path), suite.notebook, reason)
    report.exercises = [ExerciseReport(name, ExerciseStatus.UNREADABLE, reason, all_failed(suite, name, CheckStatus.NOT_RUN, reason))
                        for name in suite.exercises]
    return report


def grade(path: str | Path, notebook: str | None = None, jobs: int = 2,
          extended: bool | None = None) -> SubmissionReport:
    """Grade one file; never raises for a bad submission. ``extended`` adds the extended tier
    (default: ``GRADER_EXTENDED``). A batch uses :func:`grader.cohort.batch.grade_batch` instead, which
    pools the exercises of every submission."""
    suite, sub, failed = open_submission(path, notebook, extended)
    if failed is not None:
        return failed
    report = SubmissionReport(str(path), suite.notebook)
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        report.exercises = list(pool.map(lambda name: grade_exercise(suite, sub, sub.exercises[name]),
                                         suite.exercises))
    return report


def all_failed(suite: Suite, name: str, status: CheckStatus, feedback: str) -> list[CheckResult]:
    """Every check of exercise ``name``, 0 points, with ``status`` and ``feedback``."""
    return [CheckResult(c.name, 0.0, c.spec.points, c.spec.visibility, status, feedback)
            for c in suite.checks_for(name)]


def grade_exercise(suite: Suite, sub: Submission, ex: Exercise) -> ExerciseReport:
    name = ex.name
    if ex.status is Status.MISSING:
        msg = f"no function `{name}` found in the submission"
        return ExerciseReport(name, ExerciseStatus.MISSING, msg, all_failed(suite, name, CheckStatus.NOT_RUN, msg))
    if ex.status is Status.NOT_IMPLEMENTED:
        msg = "not implemented (the function still raises NotImplementedError)"
        return ExerciseReport(name, ExerciseStatus.NOT_IMPLEMENTED, msg, all_failed(suite, name, CheckStatus.NOT_IMPLEMENTED, msg))
    if ex.status is Status.SYNTAX_ERROR:
        msg = f"{ex.error} in {ex.where}; fix it and run the cell before submitting"
        return ExerciseReport(name, ExerciseStatus.SYNTAX_ERROR, msg, all_failed(suite, name, CheckStatus.NOT_RUN, msg))

    checks = suite.checks_for(name)
    scale = time_scale()
    outcome = run_judge(suite.path, name, ex.source, sub.imports, {c.name for c in checks},
                        cpu_s=scale * sum(c.spec.timeout for c in checks), memory_mb=suite.memory_limit_mb,
                        time_scale=scale)
    if outcome.sandbox_error:
        msg = f"not graded: the grader could not lock in the student process ({outcome.load_error})"
        return ExerciseReport(name, ExerciseStatus.SANDBOX_ERROR, msg, all_failed(suite, name, CheckStatus.NOT_RUN, msg))
    if not outcome.loaded:
        why = outcome.load_error or outcome.stopped or "the grader stopped before running any check"
        msg = f"your cell ({ex.where}) could not be run on its own: {why}"
        return ExerciseReport(name, ExerciseStatus.LOAD_ERROR, msg, all_failed(suite, name, CheckStatus.NOT_RUN, msg))

    by_check: dict[str, list[dict]] = {}
    for rec in outcome.records:
        by_check.setdefault(rec["check"], []).append(rec)
    stopped = outcome.stopped
    if not stopped and any(r["status"] == CheckStatus.TIMEOUT for r in outcome.records):
        stopped = "not run, because an earlier check of this exercise timed out"
    results = [_verdict(c, by_check.get(c.name, []), stopped) for c in checks]
    if outcome.backstop:  # the check that was running then timed out; it did not fail
        running = next((r for r in results if r.status == CheckStatus.NOT_RUN), None)
        if running is not None:
            running.status = CheckStatus.TIMEOUT
    passed = sum(r.status == CheckStatus.PASSED for r in results)  # as the judge saw them, before partial credit
    summary = f"{passed}/{len(results)} checks passed"
    why = partial_credit(suite, name, results)
    if why:
        summary += f"; {why}"
    if outcome.stopped:
        summary += f"; {outcome.stopped}"
    output = "\n".join(describe_output(outcome.printed)) if outcome.printed else ""
    return ExerciseReport(name, ExerciseStatus.STOPPED if outcome.stopped else "graded", summary, results, output)


def partial_credit(suite: Suite, exercise: str, results: list[CheckResult]) -> str:
    """The rule of partial credit, applied in place to an exercise's verdicts; returns what the
    exercise's summary line says about it ("" when the equation is right).

    The exercise's checks are of its equation (``EQUATION_CHECKS`` in the suite) or of a property
    around it. While any check of the equation has not passed, (1) a property check that passed
    earns nothing and reads ``not_counted``, "counts once your values are right"; (2) the checks of
    the equation that passed keep at most half of the exercise's points between them, scaled down in
    proportion (to hundredths of a point) where they would hold more. So an answer wrong in its
    equation keeps at most half the exercise, and one right in its equation and wrong in a detail
    loses only the checks of that detail. Learning checks are property checks that the judge has
    already gated (``after_others``): they did not run unless every other check passed."""
    equation = set(suite.equation_checks_for(exercise))
    wrong = [r for r in results if r.name in equation and r.status != CheckStatus.PASSED]
    if not wrong:
        return ""
    failed = ", ".join(check_title(r.name) for r in wrong)
    held = 0
    for r in results:
        if r.name not in equation and r.status == CheckStatus.PASSED:
            r.status, r.points, held = CheckStatus.NOT_COUNTED, 0.0, held + 1
            r.feedback = f"counts once your values are right (the checks of the equation that did not pass: {failed})"
    half = Fraction(sum(r.possible for r in results)) / 2
    counted = [r for r in results if r.status == CheckStatus.PASSED]
    kept = sum(Fraction(r.points) for r in counted)
    if kept > half:
        for r, cents in zip(counted, _shares(half, [Fraction(r.points) for r in counted])):
            r.points = cents / 100
            r.feedback = (f"scaled to {r.points:g} of {r.possible:g}: while a check of the equation fails, the "
                          f"exercise keeps at most half of its points ({float(half):g} of {float(2 * half):g})")
    why = f"not every check of the equation passed ({failed}): at most half of the points"
    return why + (f", and {held} property check{'s' if held > 1 else ''} not counted" if held else "")


# The order in which a check's failing records are reported: the student's own error first, not run last.
_SEVERITY = (CheckStatus.ERROR, CheckStatus.FAILED, CheckStatus.TIMEOUT, CheckStatus.NOT_IMPLEMENTED, CheckStatus.NOT_RUN)


def _verdict(check, records: list[dict], stopped: str) -> CheckResult:
    spec = check.spec
    if not records:
        why = stopped or "the check did not run"
        return CheckResult(check.name, 0.0, spec.points, spec.visibility, CheckStatus.NOT_RUN,
                           f"{spec.message} [not completed: {why}]")
    bad = [r for r in records if r["status"] != CheckStatus.PASSED]
    if not bad:
        return CheckResult(check.name, spec.points, spec.points, spec.visibility, CheckStatus.PASSED)
    worst = min(bad, key=lambda r: _SEVERITY.index(r["status"]))  # what the check reports: its worst record
    if worst["status"] == CheckStatus.NOT_IMPLEMENTED:
        return CheckResult(check.name, 0.0, spec.points, spec.visibility, CheckStatus.NOT_IMPLEMENTED,
                           "not implemented (raises NotImplementedError)")
    if worst["status"] == CheckStatus.NOT_RUN:
        return CheckResult(check.name, 0.0, spec.points, spec.visibility, CheckStatus.NOT_RUN,
                           f"{spec.message} [{worst['detail']}]")
    feedback = spec.message
    show_detail = worst["detail"] and (spec.visibility == "public" or worst["hint"])
    if show_detail:
        feedback += f" [{worst['detail']}]"
    return CheckResult(check.name, 0.0, spec.points, spec.visibility, worst["status"], feedback)


def _shares(total: Fraction, weights: list[Fraction]) -> list[int]:
    """``total`` split in proportion to ``weights``, in hundredths, each share rounded down and the
    hundredths left over given to the largest remainders: the shares add up to ``total`` (rounded down
    to a hundredth), never more."""
    exact = [100 * total * w / sum(weights) for w in weights]
    cents = [math.floor(x) for x in exact]
    by_remainder = sorted(range(len(exact)), key=lambda i: exact[i] - cents[i], reverse=True)
    for i in by_remainder[:math.floor(100 * total) - sum(cents)]:
        cents[i] += 1
    return cents
