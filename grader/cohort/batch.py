"""Grade a batch: every exercise of every submission in one flat pool over all cores.

``grader check`` hands this module files, globs and folders. :func:`plan` turns them into
submissions, each with the notebook it answers and the student who handed it in, and a message
for every argument that yields nothing (an empty folder, a glob that matches no file).
:func:`grade_batch` then grades *submission x exercise* jobs on ``jobs`` threads -- each job is
one judge process (:func:`grader.judging.runner.grade_exercise`), so threads are enough -- and calls
``on_done`` the moment a submission's last exercise is in, so that the gradebook is written as
the batch goes (:mod:`grader.cohort.gradebook`).

Jobs are queued submission by submission, and at most ``2 x jobs`` of them wait at a time: the
cores stay busy, and only a few submissions are ever in flight, which bounds what a kill loses.

Who handed it in: in a folder of the batch, one folder per student, that folder
(``subs/Alice Smith_123/bob-01_mdp.ipynb`` -> Alice Smith_123: a file name is the student's to
choose, the folder is the instructor's export); otherwise the file name without the notebook's
name (``01_mdp-alice.ipynb`` -> alice), failing that the folder it is in. Two files of one student
for one notebook are both graded and both flagged ``duplicate``; the instructor picks one.
"""

from __future__ import annotations

import dataclasses
import glob
import os
import re
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

from grader.authoring.registry import Suite
from grader.judging.extract import Submission
from grader.judging.protocol import CheckStatus, ExerciseStatus
from grader.judging.runner import ExerciseReport, SubmissionReport, all_failed, grade_exercise, open_submission

SUFFIXES = (".ipynb", ".py")


@dataclass(frozen=True)
class Item:
    """One submission of a batch."""

    path: Path
    suite: Suite | None  # None: it answers no known notebook
    student: str
    duplicate_of: tuple[str, ...] = ()  # the other files of this student for this notebook
    # What :func:`plan` read: the parsed exercises, or the report of a file that cannot be graded (the
    # grading step uses it, so that each file is parsed once); None: read it when grading.
    opened: Submission | SubmissionReport | None = None


@dataclass
class Plan:
    items: list[Item]
    messages: list[str]  # arguments that gave nothing to grade, for the person at the terminal


def default_jobs() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _hidden(path: Path, root: Path) -> bool:
    """Inside a dot-folder (``.ipynb_checkpoints``, ``.git``) or ``__pycache__``, below ``root``."""
    return any(part.startswith(".") or part == "__pycache__" for part in path.relative_to(root).parts[:-1])


def _folder(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.suffix in SUFFIXES and p.is_file() and not _hidden(p, root))


def discover(args: Iterable[str]) -> tuple[list[Path], list[str]]:
    """Files from file names, globs and folders (searched recursively for .ipynb and .py files),
    each once, in the order given; and a message for each argument that yields none."""
    files: list[Path] = []
    messages: list[str] = []
    for arg in args:
        path = Path(arg)
        if path.is_dir():
            found = _folder(path)
            if not found:
                messages.append(f"{arg}: no .ipynb or .py file in this folder or below it; nothing to grade there")
        elif not path.exists() and glob.has_magic(arg):
            found = []
            for match in sorted(glob.glob(arg, recursive=True)):
                m = Path(match)
                found.extend(_folder(m) if m.is_dir() else [m] if m.suffix in SUFFIXES else [])
            if not found:
                messages.append(f"{arg}: no .ipynb or .py file matches this pattern")
        else:
            found = [path]  # a missing or odd file gets its own row, with the reason
        files.extend(found)
    seen: set[str] = set()
    unique = []
    for f in files:
        real = os.path.realpath(f)
        if real not in seen:
            seen.add(real)
            unique.append(f)
    return unique, messages


def student_of(path: Path, suite: Suite | None) -> str:
    stem = path.stem
    if suite is not None:
        stem = stem.replace(suite.notebook, "", 1)
    name = re.sub(r"^[\s_.\-]+|[\s_.\-]+$", "", stem)
    if name:
        return name
    return path.resolve().parent.name


def student_folder(path: Path, roots: Iterable[Path]) -> str | None:
    """The folder that names the student of ``path``: the first one below a folder the batch was
    given (``subs/Alice Smith_123/bob-01_mdp.ipynb`` -> ``Alice Smith_123``), or None for a file
    directly in it, or named on its own."""
    for root in roots:
        try:
            rel = path.relative_to(root)
        except ValueError:
            continue
        if len(rel.parts) >= 2:
            return rel.parts[0]
    return None


def plan(args: Iterable[str], notebook: str | None = None, extended: bool | None = None) -> Plan:
    args = list(args)
    files, messages = discover(args)
    roots = [Path(a) for a in args if Path(a).is_dir()]
    items = []
    for f in files:
        suite, sub, failed = open_submission(f, notebook if notebook else None, extended)
        items.append(Item(f, suite, student_folder(f, roots) or student_of(f, suite), opened=sub or failed))
    groups: dict[tuple[str, str], list[int]] = defaultdict(list)
    for i, it in enumerate(items):
        if it.suite is not None:
            groups[(it.student, it.suite.notebook)].append(i)
    for idx in groups.values():
        if len(idx) > 1:
            for i in idx:
                others = tuple(str(items[j].path) for j in idx if j != i)
                items[i] = dataclasses.replace(items[i], duplicate_of=others)
    return Plan(items, messages)


def status_of(report: SubmissionReport, item: Item) -> tuple[str, str]:
    """The gradebook's ``status`` and ``message`` of a finished submission."""
    if report.notebook is None:
        return "unknown_notebook", report.error
    if report.error:
        return "unreadable", report.error
    broken = [e for e in report.exercises if e.status == ExerciseStatus.SANDBOX_ERROR]
    if broken:
        return "grader_error", "; ".join(f"{e.name}: {e.summary}" for e in broken) + \
            " -- the grader's problem, not the student's: fix the set-up and grade this submission again"
    if item.duplicate_of:
        return "duplicate", (f"{item.student} handed in {len(item.duplicate_of) + 1} files for {report.notebook} "
                             f"(also {', '.join(item.duplicate_of)}); each is graded, keep one")
    return "graded", ""


def _crashed(suite: Suite, name: str, err: BaseException) -> ExerciseReport:
    """A grader bug must not cost the batch: the exercise is reported as not graded."""
    msg = f"not graded: the grader failed on this exercise ({type(err).__name__}: {err})"
    return ExerciseReport(name, ExerciseStatus.SANDBOX_ERROR, msg, all_failed(suite, name, CheckStatus.NOT_RUN, msg))


def grade_batch(items: list[Item], jobs: int | None = None, extended: bool | None = None,
                on_done: Callable[[SubmissionReport, Item], None] | None = None) -> list[SubmissionReport]:
    """Grade ``items``; ``on_done(report, item)`` is called (in this thread) as each submission
    completes, in completion order. Returns the reports in the order of ``items``."""
    jobs = max(1, jobs or default_jobs())
    reports: list[SubmissionReport | None] = [None] * len(items)
    pending: dict[int, dict] = {}  # submission index -> exercises still out
    running: dict[Future, tuple[int, str]] = {}

    def finish(i: int, report: SubmissionReport) -> None:
        reports[i] = report
        if on_done is not None:
            on_done(report, items[i])

    def collect(done: set[Future]) -> None:
        for fut in done:
            i, name = running.pop(fut)
            state = pending[i]
            try:
                state["results"][name] = fut.result()
            except Exception as err:  # noqa: BLE001 -- reported on the exercise, the batch goes on
                state["results"][name] = _crashed(state["suite"], name, err)
            if len(state["results"]) == len(state["suite"].exercises):
                del pending[i]
                report = state["report"]
                report.exercises = [state["results"][n] for n in state["suite"].exercises]
                finish(i, report)

    pool = ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="grader")
    try:
        for i, item in enumerate(items):
            if item.opened is not None and extended is None:  # as plan read it (the tier plan loaded)
                sub = item.opened if isinstance(item.opened, Submission) else None
                suite, failed = item.suite, None if sub is not None else item.opened
            else:
                notebook = item.suite.notebook if item.suite is not None else None
                suite, sub, failed = open_submission(item.path, notebook, extended)
            if failed is not None:
                finish(i, failed)
                continue
            pending[i] = {"suite": suite, "results": {},
                          "report": SubmissionReport(str(item.path), suite.notebook)}
            for name in suite.exercises:
                while len(running) >= 2 * jobs:
                    done, _ = wait(running, return_when=FIRST_COMPLETED)
                    collect(done)
                running[pool.submit(grade_exercise, suite, sub, sub.exercises[name])] = (i, name)
        while running:
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            collect(done)
    finally:
        pool.shutdown(wait=not running, cancel_futures=True)  # interrupted: drop what is queued
    return [r for r in reports if r is not None]


def summary_counts(statuses: Iterable[str]) -> str:
    counts = Counter(statuses)
    return ", ".join(f"{n} {s.replace('_', ' ')}" for s, n in counts.most_common())
