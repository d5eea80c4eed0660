"""Grade submissions: extraction, one judge per exercise, points.

Points are awarded here, in the grader's process, from the catalogue
(:mod:`grader.registry`) and the validated records of the exercise's judge, the
trusted process that ran the checks on what the student's functions did (see
:mod:`grader.protocol`): a check earns its points only if every record for it
says ``passed``. A problem with one exercise -- a stub, a syntax error, a crash,
a timeout, a hostile cell -- costs that exercise only; a problem with the file
costs that submission only.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

from grader.checks import time_scale
from grader.extract import Exercise, Status, Submission, SubmissionError, read_submission
from grader.printed import describe as describe_output
from grader.registry import Suite, load_suite, suite_for_notebook, suite_keys
from grader.sandbox import run_judge


@dataclass
class CheckResult:
    name: str
    points: float  # earned
    possible: float
    visibility: str
    status: str  # passed / failed / error / timeout / not_implemented / not_run
    feedback: str = ""  # what the student reads; empty when passed


@dataclass
class ExerciseReport:
    name: str
    status: str  # graded / missing / not_implemented / syntax_error / load_error / stopped / unreadable
    # / sandbox_error (the grader could not lock the student in: its problem, not the student's)
    summary: str  # one line for the student
    checks: list[CheckResult] = field(default_factory=list)
    output: str = ""  # what the student's code printed during the checks, cut, with a note (grader.printed)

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
    meta_notebook = _peek_notebook(path) if notebook is None else notebook
    suite = identify_suite(path, meta_notebook, extended)
    if suite is None:
        known = ", ".join(k[2:] for k in suite_keys())
        return None, None, SubmissionReport(str(path), None, f"{path}: cannot tell which notebook this answers "
                                            f"(name the file after one of: {known}, or pass --notebook)")
    try:
        return suite, read_submission(path, suite.exercises), None
    except SubmissionError as err:
        return suite, None, unreadable_report(path, suite, str(err))


def unreadable_report(path: str | Path, suite: Suite, reason: str) -> SubmissionReport:
    """0 of ``suite``'s possible points, with ``reason`` on every exercise."""
    report = SubmissionReport(str(path), suite.notebook, reason)
    report.exercises = [ExerciseReport(name, "unreadable", reason, _all_failed(suite, name, "not_run", reason))
                        for name in suite.exercises]
    return report


def grade(path: str | Path, notebook: str | None = None, jobs: int = 2,
          extended: bool | None = None) -> SubmissionReport:
    """Grade one file; never raises for a bad submission. ``extended`` adds the extended tier
    (default: ``GRADER_EXTENDED``). A batch uses :func:`grader.batch.grade_batch` instead, which
    pools the exercises of every submission."""
    suite, sub, failed = open_submission(path, notebook, extended)
    if failed is not None:
        return failed
    report = SubmissionReport(str(path), suite.notebook)
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        report.exercises = list(pool.map(lambda name: grade_exercise(suite, sub, sub.exercises[name]),
                                         suite.exercises))
    return report


def _peek_notebook(path: Path) -> str | None:
    if path.suffix != ".ipynb" or not path.is_file():
        return None
    try:
        return read_submission(path, ()).notebook
    except SubmissionError:
        return None


def _all_failed(suite: Suite, name: str, status: str, feedback: str) -> list[CheckResult]:
    return [CheckResult(c.name, 0.0, c.spec.points, c.spec.visibility, status, feedback)
            for c in suite.checks_for(name)]


def grade_exercise(suite: Suite, sub: Submission, ex: Exercise) -> ExerciseReport:
    name = ex.name
    if ex.status is Status.MISSING:
        msg = f"no function `{name}` found in the submission"
        return ExerciseReport(name, "missing", msg, _all_failed(suite, name, "not_run", msg))
    if ex.status is Status.NOT_IMPLEMENTED:
        msg = "not implemented (the function still raises NotImplementedError)"
        return ExerciseReport(name, "not_implemented", msg, _all_failed(suite, name, "not_implemented", msg))
    if ex.status is Status.SYNTAX_ERROR:
        msg = f"{ex.error} in {ex.where}; fix it and run the cell before submitting"
        return ExerciseReport(name, "syntax_error", msg, _all_failed(suite, name, "not_run", msg))

    checks = suite.checks_for(name)
    scale = time_scale()
    outcome = run_judge(suite.path, name, ex.source, sub.imports, {c.name for c in checks},
                        cpu_s=scale * sum(c.spec.timeout for c in checks), memory_mb=suite.memory_limit_mb,
                        time_scale=scale)
    if outcome.sandbox_error:
        msg = f"not graded: the grader could not lock in the student process ({outcome.load_error})"
        return ExerciseReport(name, "sandbox_error", msg, _all_failed(suite, name, "not_run", msg))
    if not outcome.loaded:
        why = outcome.load_error or outcome.stopped or "the grader stopped before running any check"
        msg = f"your cell ({ex.where}) could not be run on its own: {why}"
        return ExerciseReport(name, "load_error", msg, _all_failed(suite, name, "not_run", msg))

    by_check: dict[str, list[dict]] = {}
    for rec in outcome.records:
        by_check.setdefault(rec["check"], []).append(rec)
    stopped = outcome.stopped
    if not stopped and any(r["status"] == "timeout" for r in outcome.records):
        stopped = "not run, because an earlier check of this exercise timed out"
    results = [_verdict(c, by_check.get(c.name, []), stopped) for c in checks]
    if "backstop" in outcome.stopped:  # the check that was running then timed out; it did not fail
        running = next((r for r in results if r.status == "not_run"), None)
        if running is not None:
            running.status = "timeout"
    passed = sum(r.status == "passed" for r in results)
    summary = f"{passed}/{len(results)} checks passed"
    if outcome.stopped:
        summary += f"; {outcome.stopped}"
    output = "\n".join(describe_output(outcome.printed)) if outcome.printed else ""
    return ExerciseReport(name, "stopped" if outcome.stopped else "graded", summary, results, output)


def _verdict(check, records: list[dict], stopped: str) -> CheckResult:
    spec = check.spec
    if not records:
        why = stopped or "the check did not run"
        return CheckResult(check.name, 0.0, spec.points, spec.visibility, "not_run",
                           f"{spec.message} [not completed: {why}]")
    bad = [r for r in records if r["status"] != "passed"]
    if not bad:
        return CheckResult(check.name, spec.points, spec.points, spec.visibility, "passed")
    worst = bad[0]
    if worst["status"] == "not_implemented":
        return CheckResult(check.name, 0.0, spec.points, spec.visibility, "not_implemented",
                           "not implemented (raises NotImplementedError)")
    if worst["status"] == "not_run":
        return CheckResult(check.name, 0.0, spec.points, spec.visibility, "not_run",
                           f"{spec.message} [{worst['detail']}]")
    feedback = spec.message
    show_detail = worst["detail"] and (spec.visibility == "public" or worst["hint"])
    if show_detail:
        feedback += f" [{worst['detail']}]"
    return CheckResult(check.name, 0.0, spec.points, spec.visibility, worst["status"], feedback)
