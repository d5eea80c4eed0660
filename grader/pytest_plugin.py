"""The pytest plugin that runs one exercise's checks and records their outcomes.

Used twice: by the sandboxed worker (hidden and public checks, outcomes
written as JSON lines for the grader's process to judge) and by the in-notebook
``check()`` (public checks only, outcomes kept in memory). It selects the
checks, gives each its time limit, and turns every outcome into a plain
record ``{"check", "status", "detail", "hint"}`` -- strings and a bool, nothing
that needs unpickling.
"""

from __future__ import annotations

import signal
import traceback
from collections.abc import Callable

import pytest

from grader.checks import CheckSpec, Hint, time_scale

STATUSES = ("passed", "failed", "error", "timeout", "not_implemented")
DETAIL_CHARS = 600


class CheckTimeout(BaseException):
    """Raised in the worker when a check overruns its time limit (a BaseException,
    so that a student's ``except Exception`` cannot swallow it)."""


def spec_of(item: pytest.Item) -> CheckSpec | None:
    return getattr(getattr(item, "function", None), "__check__", None)


class GraderPlugin:
    def __init__(self, exercise: str, namespace: dict, sink: Callable[[dict], None], *,
                 public_only: bool = False, student_file: str = "", reference=None,
                 only: set[str] | None = None):
        self.exercise = exercise
        self.namespace = namespace
        self.sink = sink
        self.public_only = public_only
        self.student_file = student_file  # code-object filename of the student's cell
        self.reference = reference  # the solutions module, loaded before the student's code ran
        self.all_passed = True  # so far, in this run
        self.only = only  # the check names the grader asked for (None: every check of the exercise)

    def pytest_configure(self, config: pytest.Config) -> None:
        config._grader_namespace = self.namespace  # read by the `submission` fixture
        config._grader_reference = self.reference  # read by the `reference` fixture

    def pytest_collection_modifyitems(self, session, config, items: list[pytest.Item]) -> None:
        keep, drop = [], []
        for item in items:
            spec = spec_of(item)
            wanted = spec is not None and spec.exercise == self.exercise and \
                (spec.visibility == "public" or not self.public_only) and \
                (self.only is None or item.function.__name__ in self.only)
            (keep if wanted else drop).append(item)
        if drop:
            config.hook.pytest_deselected(items=drop)
        keep.sort(key=lambda item: spec_of(item).after_others)  # stable: file order otherwise
        items[:] = keep

    def pytest_runtest_setup(self, item: pytest.Item) -> None:
        if spec_of(item).after_others and not self.all_passed:
            raise Hint("not run: it needs every other check of this exercise to pass first")

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_call(self, item: pytest.Item):
        limit = spec_of(item).timeout * time_scale()

        def on_alarm(signum, frame):
            raise CheckTimeout(f"timed out after {limit:g} s")

        previous = signal.signal(signal.SIGALRM, on_alarm)
        signal.setitimer(signal.ITIMER_REAL, limit)
        try:
            return (yield)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_makereport(self, item: pytest.Item, call: pytest.CallInfo):
        report = yield
        if call.when == "call" or (call.when == "setup" and report.failed):
            record = self._record(item, call)
            self.all_passed &= record["status"] == "passed"
            self.sink(record)
            if record["status"] == "timeout":  # the next checks would most likely loop too
                item.session.shouldstop = "a check timed out"
        return report

    def _record(self, item: pytest.Item, call: pytest.CallInfo) -> dict:
        name = item.function.__name__
        if call.excinfo is None:
            return {"check": name, "status": "passed", "detail": "", "hint": False}
        exc = call.excinfo.value
        if isinstance(exc, NotImplementedError):
            return {"check": name, "status": "not_implemented", "detail": "", "hint": False}
        if isinstance(exc, CheckTimeout):
            return {"check": name, "status": "timeout", "detail": str(exc), "hint": True}
        if isinstance(exc, Hint):
            return {"check": name, "status": "failed", "detail": _clip(str(exc)), "hint": True}
        if isinstance(exc, AssertionError):
            return {"check": name, "status": "failed", "detail": _clip(str(exc).split("\nassert ")[0]),
                    "hint": False}
        # Any other exception: most often raised by the student's code. Its type and
        # message are the student's own, and the line in their cell helps them.
        where = self._student_line(call.excinfo.tb)
        text = f"{type(exc).__name__}: {exc}".strip()
        return {"check": name, "status": "error", "detail": _clip(text + where), "hint": True}

    def _student_line(self, tb) -> str:
        lines = [f.lineno for f in traceback.extract_tb(tb) if f.filename == self.student_file]
        return f" (line {lines[-1]} of your code)" if lines else ""


def _clip(text: str) -> str:
    text = text.strip()
    return text if len(text) <= DETAIL_CHARS else text[:DETAIL_CHARS] + " ..."


def pytest_args(suite_path: str) -> list[str]:
    """Arguments for an in-process pytest run of one suite: quiet and self-contained."""
    return [suite_path, "-q", "-p", "no:cacheprovider", "-p", "no:nbval", "-o", "addopts=",
            "--import-mode=importlib", "-W", "ignore::DeprecationWarning", "--no-header", "-rN"]
