"""The grades of everything the grader's tests grade, as text, to compare two trees line for line.

A refactor of the grader must not move a grade. Run this in both trees and diff the outputs:

    .venv/bin/python benchmarks/grade_fingerprint.py > /tmp/grades-before.txt    # old tree
    .venv/bin/python benchmarks/grade_fingerprint.py > /tmp/grades-after.txt     # new tree
    diff /tmp/grades-before.txt /tmp/grades-after.txt                            # must be empty

What is graded: every solved notebook (``grader solve``), every untouched student notebook, and every
bug case and correct alternative of tests/grader/test_buggy_answers.py and buggy_nb*.py, each as its
own ``.py`` submission. Everything goes through ``grader check --json`` in this process (the batch
pipeline: plan, one judge per exercise, points), the command line's own interface, so the script
reads the same on either side of a move of the grader's modules. Printed per exercise: points,
status and summary, then each check's status, points and feedback, then what the student's code
printed (as the report shows it). No timing is printed: a grade never depends on speed.

``--only NN`` (repeatable) restricts it to notebooks NN; ``--jobs`` (default 2) sets the pool.
Grading everything is CPU-heavy: several minutes of CPU for the solved notebooks alone.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "grader"))  # the bug cases are data of the tests


def cases():
    """(name, notebook, source) of every bug case and correct alternative, in the tests' order."""
    import test_buggy_answers as t

    for notebook, exercise, bug, source, _ in t.BUGS:
        yield f"bug {notebook} {exercise}: {bug}", notebook, exercise, t.PRELUDES[notebook] + textwrap.dedent(source)
    for i, (notebook, exercise, source) in enumerate(t.CORRECT):
        yield f"correct {notebook} {exercise} #{i}", notebook, exercise, t.PRELUDES[notebook] + textwrap.dedent(source)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", action="append", default=[], help="notebook number, e.g. 03 (repeatable)")
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args(argv)
    keep = (lambda nb: nb[:2] in args.only) if args.only else (lambda nb: True)

    from grader.cli import main as grader_main

    with tempfile.TemporaryDirectory(prefix="grade-fingerprint-") as tmp:
        tmp = Path(tmp)
        solved = tmp / "solved"
        with contextlib.redirect_stdout(io.StringIO()):
            assert grader_main(["solve", "--out", str(solved)]) == 0
        names: dict[str, str] = {}  # submission path -> what this script calls it
        only_exercise: dict[str, str] = {}  # a bug case's submission -> the exercise it is about
        for nb in sorted(solved.glob("*.ipynb")):
            if keep(nb.stem):
                names[str(nb)] = f"solved {nb.stem}"
        for nb in sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb")):
            if keep(nb.stem):
                names[str(nb)] = f"stub {nb.stem}"
        for i, (name, notebook, exercise, source) in enumerate(cases()):
            if not keep(notebook):
                continue
            path = tmp / "cases" / f"{i:03d}" / f"{notebook}.py"
            path.parent.mkdir(parents=True)
            path.write_text(source)
            names[str(path)] = name
            only_exercise[str(path)] = exercise
        # one `grader check` per notebook, printed as each is done (a long run shows its progress)
        by_notebook: dict[str, list[str]] = {}
        for path in names:  # every submission's file name starts with its notebook's number
            by_notebook.setdefault(Path(path).stem[:2], []).append(path)
        for group in sorted(by_notebook):
            out = io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
                grader_main(["check", *by_notebook[group], "--json", "--jobs", str(args.jobs)])
            by_path = {r["path"]: r for r in json.loads(out.getvalue())}
            for path in by_notebook[group]:
                _print(names[path], by_path[path], only_exercise.get(path), str(tmp))
            sys.stdout.flush()
    return 0


def _print(name: str, r: dict, only: str | None, tmp: str) -> None:
    print(f"=== {name}: notebook {r['notebook']}: {r['points']:g} / {r['possible']:g}"
          + (f"  error: {r['error'].replace(tmp, 'TMP')}" if r["error"] else ""))
    for ex in r["exercises"]:
        if only is not None and ex["name"] != only:
            print(f"  {ex['name']}: {ex['points']:g} / {ex['possible']:g} {ex['status']}")
            continue
        print(f"  {ex['name']}: {ex['points']:g} / {ex['possible']:g} {ex['status']} -- {ex['summary'].replace(tmp, 'TMP')}")
        for c in ex["checks"]:
            print(f"    {c['name']} {c['status']} {c['points']:g}/{c['possible']:g} {c['visibility']}"
                  + (f": {c['feedback'].replace(tmp, 'TMP')}" if c["feedback"] else ""))
        for line in ex["output"].splitlines():
            print(f"    | {line.replace(tmp, 'TMP')}")


if __name__ == "__main__":
    sys.exit(main())
