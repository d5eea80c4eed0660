"""The judge: runs one exercise's checks, trusted, on a submission it never executes.

Started by :mod:`grader.judging.launcher` as ``python -m grader.judging.judge``: a :class:`grader.judging.protocol.Job`
on stdin, records on stdout (pytest's own output goes to a log file). The judge imports the
suite and the reference solutions, starts the student process (:mod:`grader.judging.studentproc`), and runs
pytest with :class:`grader.judging.pytest_plugin.GraderPlugin`: every ``submission.<name>(...)`` in a
check is a call into the student process, whose answer comes back as plain data, so every
verdict is computed here, from what the student's function did.

The judge makes itself non-dumpable (a process of the same user can then neither trace it nor
open its file descriptors) and a child subreaper (so that whatever the student process forks
comes back to it, to be killed).
"""

from __future__ import annotations

import importlib
import inspect
import json
import os
import resource
import sys
from pathlib import Path

from grader.judging import protocol
from grader.judging.spawn import PR_SET_CHILD_SUBREAPER, PR_SET_DUMPABLE, prctl
from grader.judging.protocol import Event



def harden() -> None:
    prctl(PR_SET_DUMPABLE, 0)
    prctl(PR_SET_CHILD_SUBREAPER, 1)
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def main(bytecode: str | None = None) -> None:
    """Run the job on stdin. ``bytecode``: a private folder (a warm judge's: its server's home) where the
    judge may cache compiled modules, the suite's assertion-rewritten checks among them (pytest honours
    ``sys.pycache_prefix``), once the student process is forked: it keeps writing none."""
    job = protocol.Job.from_json(sys.stdin.read())
    harden()
    records = os.fdopen(os.dup(1), "w", buffering=1, encoding="utf-8")
    log = os.open(os.environ.get("GRADER_JUDGE_LOG", os.devnull), os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
    os.dup2(log, 1)
    os.dup2(log, 2)

    def emit(rec: dict) -> None:
        records.write(json.dumps(rec) + "\n")
        records.flush()

    from grader.judging.proxies import Functions
    from grader.judging.studentproc import StudentProcess

    if any("torch" in statement for statement in job.imports):
        import torch  # noqa: F401 -- imported once, here, for both processes (the fork below inherits it)
    student = StudentProcess(job.exercise, job.source, job.imports, memory_mb=job.memory_mb, cpu_s=job.cpu_s,
                             notebook=Path(job.suite_path).name)
    # Forked now, while this process holds nothing secret (no suite, no solutions, no records pipe:
    # the child closes every descriptor but its own two); it starts while the judge imports the rest.
    student.spawn(fork=True)
    if bytecode:  # about a fifth of a small exercise's grading is compiling and rewriting the suite
        sys.pycache_prefix, sys.dont_write_bytecode = bytecode, False
    try:
        import pytest

        from grader.judging.pytest_plugin import GraderPlugin, pytest_args

        reference = importlib.import_module(f"solutions.{Path(job.suite_path).name}")
        event = student.wait_started()
        emit({"event": event["event"], "detail": event.get("detail", "")})
        if event["event"] != Event.LOADED:
            return
        plugin = GraderPlugin(job.exercise, None, emit, reference=reference, only=set(job.checks),
                              student=student, scale=job.time_scale)
        suite = importlib.import_module(f"grader.suites.{Path(job.suite_path).name}")
        fn = getattr(reference, job.exercise, None)
        parameters = tuple(inspect.signature(fn).parameters) if callable(fn) else ()
        plugin.functions = Functions(student, plugin.wall_left, parameters,
                                     tuple(getattr(suite, "MAY_MODIFY", {}).get(job.exercise, ())))
        pytest.main(pytest_args(job.suite_path), plugins=[plugin])
    finally:
        student.stop()
        printed = student.printed.record()
        if printed is not None:  # what the student's code printed during the checks (grader.judging.printed)
            emit({"output": printed})
        records.close()
    os._exit(0)  # do not wait for anything a check left running


if __name__ == "__main__":
    main()
