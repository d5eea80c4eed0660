"""Reports: text for people, JSON for machines, a CSV gradebook for batches."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from grader.runner import SubmissionReport

_MARK = {"passed": "PASS", "failed": "FAIL", "error": "ERROR", "timeout": "TIMEOUT",
         "not_implemented": "TODO", "not_run": "----"}


def _title(check_name: str) -> str:
    return check_name.removeprefix("test_").replace("_", " ")


def _pts(x: float) -> str:
    return f"{x:g}"


def format_text(report: SubmissionReport, verbose: bool = True) -> str:
    lines = []
    head = f"{report.path}"
    if report.error:
        return f"{head}\n  not graded: {report.error}\n  0 points\n"
    lines.append(f"{head} -- notebook {report.notebook}: {_pts(report.points)} / {_pts(report.possible)} points")
    for ex in report.exercises:
        lines.append(f"\n  {ex.name}: {_pts(ex.points)} / {_pts(ex.possible)}  ({ex.summary})")
        if not verbose or ex.status in ("missing", "not_implemented", "syntax_error", "load_error"):
            continue
        for c in ex.checks:
            lines.append(f"    [{_MARK.get(c.status, c.status)}] {_title(c.name)} ({c.visibility}, "
                         f"{_pts(c.points)}/{_pts(c.possible)})")
            if c.feedback:
                lines.append(f"           {c.feedback}")
    return "\n".join(lines) + "\n"


def format_json(reports: list[SubmissionReport]) -> str:
    return json.dumps([r.to_dict() for r in reports], indent=2)


def write_gradebook(reports: list[SubmissionReport], path: Path) -> None:
    """One row per submission: a column per exercise, the total, and any error."""
    exercises: list[str] = []
    for r in reports:
        for e in r.exercises:
            if e.name not in exercises:
                exercises.append(e.name)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["submission", "notebook", *exercises, "total", "possible", "error"])
        for r in reports:
            pts = {e.name: _pts(e.points) for e in r.exercises}
            w.writerow([r.path, r.notebook or "", *(pts.get(e, "") for e in exercises),
                        _pts(r.points), _pts(r.possible), r.error])
