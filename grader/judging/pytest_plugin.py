"""The pytest plugin that runs one exercise's checks and records their outcomes.

Used twice: in the judge (hidden and public checks; ``submission`` calls the student's
functions in the student process, see :mod:`grader.judging.studentproc`) and by the in-notebook ``check()``
(public checks only, on the notebook's own functions, in the student's own kernel). It selects
the checks, runs the expensive ones last and only after the others passed, gives each its time
budget, and turns every outcome into a plain record (:func:`grader.judging.protocol.record`).
"""

from __future__ import annotations

import signal
import time
import traceback
from collections.abc import Callable

import pytest

from grader.judging import protocol
from grader.checks import CheckSpec, Hint, check_title, time_scale
from grader.judging.protocol import CheckStatus

# Where the plugin puts what the suites' fixtures hand out: the functions under test, the solutions.
SUBMISSION_KEY = pytest.StashKey[object]()
REFERENCE_KEY = pytest.StashKey[object]()


def spec_of(item: pytest.Item) -> CheckSpec | None:
    return getattr(getattr(item, "function", None), "__check__", None)


class NamespaceFunctions:
    """``submission.<name>`` in the student's kernel: the notebook's own functions; a missing one
    reads as not implemented."""

    def __init__(self, namespace: dict):
        self._namespace = namespace

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self._namespace[name]
        except KeyError:
            raise NotImplementedError(name) from None


class GraderPlugin:
    """``functions`` is what checks see as ``submission``: a namespace dict (the kernel, or the
    solutions) or a :class:`grader.judging.studentproc.Functions` (the judge). ``student`` (judge only) is the
    :class:`grader.judging.studentproc.StudentProcess` whose CPU time each check's budget counts."""

    def __init__(self, exercise: str, functions, sink: Callable[[dict], None], *,
                 public_only: bool = False, reference=None, only: set[str] | None = None,
                 student=None, student_file: str = "", scale: float | None = None):
        self.exercise = exercise
        self.functions = NamespaceFunctions(functions) if isinstance(functions, dict) else functions
        self.sink = sink
        self.public_only = public_only
        self.reference = reference  # the solutions module (judge), or None
        self.only = only  # the check names the grader asked for (None: every check of the exercise)
        self.student = student
        self.student_file = student_file
        self.scale = scale  # factor on every budget: the job's (judge), else GRADER_TIME_SCALE
        self.all_passed = True  # so far, in this run
        self.deadline = float("inf")  # wall-clock backstop of the running check (monotonic)

    @property
    def _judging(self) -> bool:
        """In the judge (the student's functions behind a proxy), not in the student's kernel."""
        return not isinstance(self.functions, NamespaceFunctions) and self.functions is not None

    def wall_left(self) -> float:
        return max(0.1, self.deadline - time.monotonic())

    def pytest_configure(self, config: pytest.Config) -> None:
        config.stash[SUBMISSION_KEY] = self.functions
        if self.reference is not None:
            config.stash[REFERENCE_KEY] = self.reference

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
            raise _NotRun("not run: it needs every other check of this exercise to pass first")

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_call(self, item: pytest.Item):
        if self._judging:
            self.functions.forbidden_changes()  # what earlier checks did is not this check's
            getattr(self.functions, "_evidence", {}).clear()  # nor its count of losses verified
        if self.student is None:  # the student's own kernel: interruptible as usual
            return (yield)
        budget = spec_of(item).timeout * (time_scale() if self.scale is None else self.scale)
        backstop = budget * protocol.BACKSTOP_FACTOR
        self.student.begin_check(budget, check_title(item.function.__name__), spec_of(item).visibility == "public")
        self.deadline = time.monotonic() + backstop

        def on_alarm(signum, frame):
            raise protocol.CheckTimeout(f"no result after {backstop:g} s of wall time (the backstop, "
                               f"{protocol.BACKSTOP_FACTOR:g} x the check's budget)")

        previous = signal.signal(signal.SIGALRM, on_alarm)
        signal.setitimer(signal.ITIMER_REAL, backstop)
        try:
            return (yield)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
            self.deadline = float("inf")
            self.student.drain_output()
            self.student.printed.end()

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_makereport(self, item: pytest.Item, call: pytest.CallInfo):
        report = yield
        if call.when == "call" or (call.when == "setup" and report.failed):
            record = self._record(item, call)
            changed = self.functions.forbidden_changes() if self._judging else []
            if changed and record["status"] == CheckStatus.PASSED:
                record = protocol.record(record["check"], CheckStatus.FAILED, "your function changed its argument"
                                         f"{'s' if len(changed) > 1 else ''} {', '.join(f'`{c}`' for c in changed)} "
                                         "in place; a check counts only for calls that leave it as it was", hint=True)
            self.all_passed &= record["status"] == CheckStatus.PASSED
            self.sink(record)
            if record["status"] == CheckStatus.TIMEOUT:  # the next checks would most likely loop too
                item.session.shouldstop = "a check timed out"
        return report

    def _record(self, item: pytest.Item, call: pytest.CallInfo) -> dict:
        name = item.function.__name__
        if call.excinfo is None:
            return protocol.record(name, CheckStatus.PASSED)
        exc = call.excinfo.value
        if isinstance(exc, _NotRun):
            return protocol.record(name, CheckStatus.NOT_RUN, str(exc), hint=True)
        if isinstance(exc, NotImplementedError):
            return protocol.record(name, CheckStatus.NOT_IMPLEMENTED)
        if isinstance(exc, protocol.CheckTimeout):
            return protocol.record(name, CheckStatus.TIMEOUT, str(exc), hint=True)
        if isinstance(exc, protocol.StudentError):  # the student's own exception, with its line in their cell
            where = f" (line {exc.line} of your code)" if exc.line else ""
            return protocol.record(name, CheckStatus.ERROR, f"{exc}{where}", hint=True)
        if isinstance(exc, Hint):
            return protocol.record(name, CheckStatus.FAILED, str(exc), hint=True)
        if isinstance(exc, AssertionError):
            return protocol.record(name, CheckStatus.FAILED, self._with_call(clean_assertion(str(exc))))
        if self.student is not None:  # the check could not use what the student's function returned
            return protocol.record(name, CheckStatus.FAILED, self._with_call(f"{type(exc).__name__}: {exc}"))
        # In the kernel: most often raised by the student's code; its type, message and line help.
        where = self._student_line(call.excinfo.tb)
        return protocol.record(name, CheckStatus.ERROR, f"{type(exc).__name__}: {exc}".strip() + where, hint=True)

    def _with_call(self, detail: str) -> str:
        log = getattr(self.functions, "_log", None)
        if log:
            detail = (detail + "\n" if detail else "") + f"your last call: {log[-1]}"
            log.clear()
        return detail

    def _student_line(self, tb) -> str:
        if not self.student_file:
            return ""
        lines = [f.lineno for f in traceback.extract_tb(tb) if f.filename == self.student_file]
        return f" (line {lines[-1]} of your code)" if lines else ""


class _NotRun(Hint):
    """A check that did not run (its exercise's other checks failed)."""


def clean_assertion(text: str) -> str:
    """An assertion's text without pytest's introspection: the check's own message if it has one,
    else the first ``assert`` line, never the ``where ...`` lines that show the grader's objects."""
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    if not lines:
        return ""
    if not lines[0].startswith("assert "):  # a message given in the check: keep it, up to pytest's part
        out = []
        for ln in lines:
            if ln.startswith("assert "):
                break
            out.append(ln)
        return "\n".join(out)
    first = lines[0]
    return "" if "object at 0x" in first or "<" in first else first


def pytest_args(suite_path: str) -> list[str]:
    """Arguments for an in-process pytest run of one suite: quiet and self-contained."""
    return [suite_path, "-q", "-p", "no:cacheprovider", "-p", "no:nbval", "-o", "addopts=",
            "--import-mode=importlib", "-W", "ignore::DeprecationWarning", "--no-header", "-rN"]
