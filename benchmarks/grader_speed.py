"""How long grading takes: per exercise (judge and student-process start-up included) and per notebook.

    .venv/bin/python benchmarks/grader_speed.py

A script, not a test: timings depend on the machine. Targets (issue #2): one
exercise whose checks train nothing <= 3 s; a notebook's whole suite <= 60 s.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from grader.authoring import build
from grader.judging.extract import read_submission
from grader.authoring.registry import load_suite
from grader.judging.runner import grade, grade_exercise


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        solved = build.write_solved(build.student_notebooks(), Path(tmp))
        for path in solved:
            suite = load_suite("nb" + path.stem)
            sub = read_submission(path, suite.exercises)
            print(f"{suite.notebook}")
            for name in suite.exercises:
                t0 = time.perf_counter()
                report = grade_exercise(suite, sub, sub.exercises[name])
                trains = any(c.spec.timeout > 5 for c in suite.checks_for(name))
                print(f"  {name:28s} {time.perf_counter() - t0:5.2f} s  {report.points:g}/{report.possible:g}"
                      f"{'  (includes a learning check)' if trains else ''}")
            for jobs in (1, 2):
                t0 = time.perf_counter()
                report = grade(path, jobs=jobs)
                print(f"  whole suite, {jobs} exercise(s) at a time: {time.perf_counter() - t0:5.2f} s "
                      f"({report.points:g}/{report.possible:g})")


if __name__ == "__main__":
    main()
