"""Inside Gradescope: grade ``ROOT/submission`` and write ``ROOT/results/results.json``.

Run by the autograder's ``run_autograder`` (:mod:`grader.cohort.gradescope`) as
``python -m grader.cohort.gradescope_run --root /autograder --notebook 01_mdp``. The assignment is one
notebook, so every ``.ipynb``/``.py`` file handed in is graded as that notebook, whatever its
name or metadata says; when there are several, each is graded and the best one counts (the
output says so). Nothing handed in, or nothing readable, scores 0 of the notebook's points with
the reason, one test per check, so that Gradescope shows what was expected.

``results.json`` follows Gradescope's documented format: top-level ``score``,
``execution_time`` (seconds) and ``output``; ``tests``, one per check, with ``name``, ``score``,
``max_score``, ``output`` and ``visibility`` -- ``visible`` for public checks,
``after_published`` for hidden ones, whose output is what the report shows for a hidden check
(its message, a ``Hint``, the student's own exception), never its source or expected values.
A check that partial credit did not count, or scaled down (:func:`grader.judging.runner.partial_credit`),
scores what the report gives it, with the report's reason as its output.
It is written last, atomically, by this (root) process: a submission cannot write it, and
whatever one might have put there is replaced.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from grader.cohort.batch import Item, default_jobs, discover, grade_batch, student_of
from grader.checks import check_title
from grader.judging.printed import printable
from grader.authoring.registry import Suite, suite_for_notebook
from grader.judging.runner import SubmissionReport, unreadable_report

VISIBILITY = {"public": "visible", "hidden": "after_published"}


def results(report: SubmissionReport, elapsed_s: float, notes: list[str]) -> dict:
    """The results.json of one graded submission."""
    tests = []
    for ex in report.exercises:
        for c in ex.checks:
            tests.append({"name": f"{ex.name}: {check_title(c.name)}", "score": c.points, "max_score": c.possible,
                          "output": printable(c.feedback) or ("passed" if c.status == "passed" else c.status),
                          "visibility": VISIBILITY[c.visibility]})
    lines = [f"{report.notebook}: {report.points:g} / {report.possible:g} points "
             f"({Path(report.path).name})", *notes]
    if report.error:
        lines.append(f"not graded: {Path(report.path).name}: {report.error.split(': ', 1)[-1]}")
    else:
        for ex in report.exercises:
            lines.append(f"  {ex.name}: {ex.points:g} / {ex.possible:g}  ({ex.summary})")
            lines += [f"    {ln}" for ln in ex.output.splitlines()]
    # Plain text, never HTML or Markdown: file names and messages are the student's (Gradescope's
    # default "simple_format" renders some HTML).
    return {"score": report.points, "execution_time": round(elapsed_s), "output": printable("\n".join(lines)),
            "output_format": "text", "test_output_format": "text", "test_name_format": "text", "tests": tests}


def grade_submission(folder: Path, suite: Suite) -> tuple[SubmissionReport, list[str]]:
    files, _ = discover([str(folder)]) if folder.is_dir() else ([], [])
    if not files:
        return unreadable_report(folder / f"{suite.notebook}.ipynb", suite,
                                 "no .ipynb or .py file in the submission: upload your notebook"), []
    items = [Item(f, suite, student_of(f, suite)) for f in files]
    reports = grade_batch(items, jobs=default_jobs())
    best = max(reports, key=lambda r: (r.points, not r.error))
    notes = []
    if len(reports) > 1:
        notes.append(f"{len(reports)} files handed in; each was graded as {suite.notebook} and the best counts: "
                     + ", ".join(f"{Path(r.path).name} {r.points:g}" for r in reports))
    return best, notes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m grader.cohort.gradescope_run")
    parser.add_argument("--root", default=os.environ.get("AUTOGRADER_ROOT", "/autograder"))
    parser.add_argument("--notebook", required=True)
    args = parser.parse_args(argv)
    suite = suite_for_notebook(args.notebook)
    if suite is None:
        print(f"no grader suite for notebook {args.notebook!r} in this autograder", file=sys.stderr)
        return 2
    root = Path(args.root)
    t0 = time.monotonic()
    report, notes = grade_submission(root / "submission", suite)
    data = results(report, time.monotonic() - t0, notes)
    out = root / "results" / "results.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".results-{os.getpid()}.json")
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, out)
    print(data["output"])  # stdout: the instructor's log on Gradescope
    return 0


if __name__ == "__main__":
    sys.exit(main())
