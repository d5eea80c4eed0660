"""Batch throughput: submissions per minute on 1 and on 2 (or more) jobs, and the ratio.

    .venv/bin/python benchmarks/grader_batch.py [--jobs 1 2] [--keep DIR]

A script, not a test: the numbers depend on the machine and on what else runs on it, so it
prints the load average (``/proc/loadavg``) before and after each run. The batch is 40
submissions of the two cheap notebooks (01, 02), mixed as a real hand-in is: solved notebooks
(``grader solve``), wrong answers (the bugs of ``tests/grader/test_buggy_answers.py``, one per
submission, in an otherwise solved notebook), untouched stubs (``notebooks/``), corrupt JSON and
syntax errors. It checks that every run gives the same grades, and prints the cohort statistics
of the batch (``grader stats``).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import nbformat

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests" / "grader"))

from grader.authoring import build  # noqa: E402
from grader.cli import main as grader_main  # noqa: E402
from grader.cohort.gradebook import read_rows  # noqa: E402
from grader.authoring.registry import load_suite  # noqa: E402

# notebook -> (solved, buggy, stubs, corrupt JSON, syntax errors): 30 + 10 = 40 submissions
MIX = {"01_mdp": (10, 8, 6, 3, 3), "02_tabular_q_learning": (2, 2, 3, 1, 2)}


def make_batch(out: Path) -> dict[str, int]:
    from test_buggy_answers import BUGS

    out.mkdir(parents=True, exist_ok=True)
    kinds: dict[str, int] = {}
    n = 0
    for stem, (solved, buggy, stubs, corrupt, syntax) in MIX.items():
        nb_path = REPO / "notebooks" / f"{stem}.ipynb"
        suite = load_suite("nb" + stem)
        bugs = [b for b in BUGS if b[0] == stem]

        def write(kind: str, nb=None, text: str | None = None) -> None:
            nonlocal n
            n += 1
            path = out / f"{stem}-student{n:02d}.ipynb"
            nbformat.write(nb, path) if nb is not None else path.write_text(text)
            kinds[kind] = kinds.get(kind, 0) + 1

        for _ in range(solved):
            write("solved", build.solved_notebook(nb_path))
        for i in range(buggy):
            _, exercise, _, source, _ = bugs[i % len(bugs)]
            nb = build.solved_notebook(nb_path)
            nb.cells[build.exercise_cells(nb, suite.exercises)[exercise]].source = textwrap.dedent(source).strip()
            write("buggy", nb)
        for _ in range(stubs):
            write("stub", text=nb_path.read_text())
        for _ in range(corrupt):
            write("corrupt JSON", text=nb_path.read_text()[:400])
        for i in range(syntax):
            nb = build.solved_notebook(nb_path)
            name = suite.exercises[i % len(suite.exercises)]
            cell = nb.cells[build.exercise_cells(nb, suite.exercises)[name]]
            cell.source = cell.source.replace("):", ":", 1)  # def f(a, b: -> a syntax error
            write("syntax error", nb)
    return kinds


def loadavg() -> str:
    path = Path("/proc/loadavg")
    return " ".join(path.read_text().split()[:3]) if path.exists() else "?"


def run(subs: Path, jobs: int, book: Path) -> float:
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        status = grader_main(["check", str(subs), "--jobs", str(jobs), "--gradebook", str(book), "--brief"])
    assert status == 0
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--keep", help="write the batch and gradebooks here instead of a temporary folder")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="grader-batch-") as tmp:
        root = Path(args.keep or tmp)
        kinds = make_batch(root / "subs")
        total = sum(kinds.values())
        print(f"batch: {total} submissions ({', '.join(f'{v} {k}' for k, v in kinds.items())})")
        times, books = {}, {}
        for jobs in args.jobs:
            books[jobs] = root / f"grades-{jobs}.csv"
            before = loadavg()
            times[jobs] = run(root / "subs", jobs, books[jobs])
            print(f"  --jobs {jobs}: {times[jobs]:6.1f} s  {60 * total / times[jobs]:5.1f} submissions/minute  "
                  f"(load average before {before}, after {loadavg()})")
        base = args.jobs[0]
        rows = {j: sorted(map(sorted, (r.items() for r in read_rows(books[j])[1]))) for j in args.jobs}
        for jobs in args.jobs[1:]:
            same = rows[jobs] == rows[base]
            print(f"  ratio --jobs {jobs} / --jobs {base}: {times[jobs] / times[base]:.2f}  "
                  f"(identical grades: {same})")
        print()
        with contextlib.redirect_stdout(buf := io.StringIO()):
            grader_main(["stats", str(books[args.jobs[-1]])])
        print(buf.getvalue())


if __name__ == "__main__":
    main()
