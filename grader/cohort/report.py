"""Reports: text for people, JSON for machines (the CSV gradebook: :mod:`grader.cohort.gradebook`)."""

from __future__ import annotations

import json
from pathlib import Path

from grader.checks import check_title
from grader.judging.printed import printable
from grader.judging.runner import SubmissionReport
from grader.judging.protocol import CheckStatus, ExerciseStatus

_MARK = {CheckStatus.PASSED: "PASS", CheckStatus.FAILED: "FAIL", CheckStatus.ERROR: "ERROR",
         CheckStatus.TIMEOUT: "TIMEOUT", CheckStatus.NOT_IMPLEMENTED: "TODO", CheckStatus.NOT_RUN: "----",
         CheckStatus.NOT_COUNTED: "NOT COUNTED"}

# Exercises whose checks did not run: their report has no line per check.
_UNJUDGED = (ExerciseStatus.MISSING, ExerciseStatus.NOT_IMPLEMENTED, ExerciseStatus.SYNTAX_ERROR,
             ExerciseStatus.LOAD_ERROR, ExerciseStatus.SANDBOX_ERROR)


def _pts(x: float) -> str:
    return f"{x:g}"


def _quoted(text: str, indent: str) -> str:
    """Student-controlled ``text`` (a file name, an exception message) for a terminal: control
    characters shown as ``?`` (no escape sequence can rewrite the report), and every line after
    the first indented, so that no line of it can pass for a line of the report."""
    return printable(text).replace("\n", "\n" + indent)


def format_text(report: SubmissionReport, verbose: bool = True) -> str:
    lines = []
    head = _quoted(report.path, "    ")
    if report.error:
        out_of = f" / {_pts(report.possible)}" if report.notebook else ""
        return f"{head}\n  not graded: {_quoted(report.error, '      ')}\n  0{out_of} points\n"
    lines.append(f"{head} -- notebook {report.notebook}: {_pts(report.points)} / {_pts(report.possible)} points")
    for ex in report.exercises:
        lines.append(f"\n  {ex.name}: {_pts(ex.points)} / {_pts(ex.possible)}  ({_quoted(ex.summary, '      ')})")
        if not verbose or ex.status in _UNJUDGED:
            continue
        for c in ex.checks:
            lines.append(f"    [{_MARK.get(c.status, c.status)}] {check_title(c.name)} ({c.visibility}, "
                         f"{_pts(c.points)}/{_pts(c.possible)})")
            if c.feedback:
                lines.append(f"           {_quoted(c.feedback, ' ' * 11)}")
        if ex.output:
            lines += [f"    {ln}" for ln in ex.output.splitlines()]
    return "\n".join(lines) + "\n"


def format_json(reports: list) -> str:
    """``grader check --json``: the reports (:class:`SubmissionReport` or their dicts), as a JSON list."""
    return json.dumps([r.to_dict() if isinstance(r, SubmissionReport) else r for r in reports], indent=2)
