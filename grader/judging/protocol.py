"""The grader's protocol, owned here and imported by both sides.

Three processes grade one exercise:

* the **grader** (:mod:`grader.judging.launcher`, :mod:`grader.judging.runner`): reads the catalogue, starts one
  judge per exercise, turns the judge's records into points;
* the **judge** (:mod:`grader.judging.judge`): trusted; runs the checks (pytest) with the reference
  solutions, never executes submitted code, and reports every outcome as a record;
* the **student process** (:mod:`grader.judging.student`): runs the submitted cell and answers calls,
  with plain data (:mod:`grader.judging.wire`); nothing it says is a verdict.

Grader -> judge: one JSON :class:`Job` on the judge's stdin. Judge -> grader: JSON lines on the
judge's stdout (the judge moves pytest's own output to a log file first): an event
``{"event": "loaded" | "load_error" | "sandbox_error", "detail"}``, then one record per check,
``{"check", "status", "detail", "hint"}``, and last, if the student's code printed during the checks,
``{"output": ...}`` (see :mod:`grader.judging.printed`). The student process has neither pipe.

Time. A check's ``timeout`` is CPU time of the student's code in that check, counted by the
judge; ``BACKSTOP_FACTOR`` times it, in wall-clock seconds, is a backstop that load never
reaches; either ends the check as ``timeout``, with the reason, never as ``failed``.
"""

from __future__ import annotations

import json
from enum import StrEnum
from dataclasses import asdict, dataclass, fields



class CheckStatus(StrEnum):
    """What a check's line in a report says (the same strings on the wire, in JSON and in CSV)."""

    PASSED = "passed"
    FAILED = "failed"
    ERROR = "error"
    TIMEOUT = "timeout"
    NOT_IMPLEMENTED = "not_implemented"
    NOT_RUN = "not_run"
    NOT_COUNTED = "not_counted"  # decided by the grader's rule of partial credit, never by a judge


class ExerciseStatus(StrEnum):
    """What became of an exercise as a whole."""

    GRADED = "graded"
    MISSING = "missing"
    NOT_IMPLEMENTED = "not_implemented"
    SYNTAX_ERROR = "syntax_error"
    LOAD_ERROR = "load_error"
    STOPPED = "stopped"
    UNREADABLE = "unreadable"
    SANDBOX_ERROR = "sandbox_error"  # the grader could not lock the student in: its problem, not the student's


class Event(StrEnum):
    """The student process's start-up message, as the judge passes it on."""

    LOADED = "loaded"
    LOAD_ERROR = "load_error"
    SANDBOX_ERROR = "sandbox_error"


STATUSES = tuple(s for s in CheckStatus if s is not CheckStatus.NOT_COUNTED)  # what a judge's record may say
EVENTS = tuple(Event)
DETAIL_CHARS = 600
MAX_RECORDS = 2000
MAX_RESULT_BYTES = 1 << 20
BACKSTOP_FACTOR = 10.0  # wall-clock backstop = this x the CPU budget (a machine at load 10 still passes)
# Start-up: the CPU time the student process may spend on its imports and the exercise's cell, and the
# wall time any start-up may take on a loaded machine -- the judge server's imports, a student process
# ready to serve, and the margin of a judge's backstop over its checks' budgets. One wall time for all three.
STARTUP_CPU_S = 60.0
STARTUP_S = 120.0


class CheckTimeout(BaseException):
    """A check ran out of time (a BaseException, so that no ``except Exception`` swallows it)."""


class StudentError(Exception):
    """The student's code raised, or its process failed, during a call; the text is for the student."""

    def __init__(self, text: str, line: int | None = None):
        super().__init__(text)
        self.line = line


class EvidenceError(StudentError):
    """What the student process reported about a call (a gradient, a watched module's calls) is not
    what the judge observes when it checks it: the check that made the call fails with this text."""


@dataclass(frozen=True)
class Job:
    """What the grader asks of one judge: run ``checks`` of ``exercise`` on ``source``."""

    suite_path: str  # grader/suites/nbNN_x
    exercise: str
    source: str  # the exercise cell's definitions (see grader/judging/extract.py)
    imports: list[str]  # the notebook's import statements
    checks: list[str]  # the check names to run (the grader picks the tier)
    memory_mb: int  # address-space limit of the student process
    cpu_s: float  # the student process's total CPU limit (sum of the checks' budgets)
    time_scale: float = 1.0  # factor on every budget (GRADER_TIME_SCALE)

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> "Job":
        data = json.loads(text)
        return cls(**{f.name: data[f.name] for f in fields(cls) if f.name in data})


def record(check: str, status: str, detail: str = "", hint: bool = False) -> dict:
    assert status in STATUSES, status
    return {"check": check, "status": status, "detail": clip(detail), "hint": bool(hint)}


def clip(text: str) -> str:
    text = text.strip()
    return text if len(text) <= DETAIL_CHARS else text[:DETAIL_CHARS] + " ..."


def text(value) -> str:
    return value[:DETAIL_CHARS] if isinstance(value, str) else ""


def parse_output(raw: bytes) -> dict | None:
    """The judge's record of what the student's code printed, validated (None if there is none)."""
    from grader.judging.printed import parse_record

    for line in raw[:MAX_RESULT_BYTES].decode("utf-8", "replace").splitlines()[-MAX_RECORDS:]:
        if line.startswith('{"output"'):
            try:
                return parse_record(json.loads(line).get("output"))
            except (json.JSONDecodeError, AttributeError):
                return None
    return None


def parse_records(raw: bytes, check_names: set[str]) -> tuple[dict | None, list[dict]]:
    """The first event and the check records in the judge's output, validated: unknown checks
    and statuses are dropped, strings clipped."""
    event, records = None, []
    for line in raw[:MAX_RESULT_BYTES].decode("utf-8", "replace").splitlines()[:MAX_RECORDS]:
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if not isinstance(rec, dict):
            continue
        if rec.get("event") in EVENTS and event is None:
            event = {"event": rec["event"], "detail": text(rec.get("detail"))}
        elif rec.get("check") in check_names and rec.get("status") in STATUSES:
            records.append({"check": rec["check"], "status": rec["status"], "detail": text(rec.get("detail")),
                            "hint": rec.get("hint") is True})
    return event, records
