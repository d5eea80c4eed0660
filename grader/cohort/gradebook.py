"""The batch gradebook: one CSV row per submission, written the moment it is graded.

A batch of thousands of submissions runs for hours, so nothing waits for the end. Each finished
submission is appended as one row (``submission, student, notebook, <one column per exercise>,
total, possible, status, message``), flushed and fsynced, and its full report (every check, for
``grader stats``) as one line of a JSON-lines sidecar, ``grades.reports.jsonl`` next to
``grades.csv``. A kill therefore loses at most the submissions in flight, and
``grader check --resume`` skips every submission already in the CSV.

Why a sidecar: per-check pass rates need per-check data, and a CSV with a column per check of
every notebook would be unreadable for the person who opens it in a spreadsheet. The CSV stays
the instructor's table; the sidecar is the machine's.

Every cell is student-controlled text (a file name, a student's name, a message quoting their
code), and the CSV is opened in a spreadsheet: a cell that a spreadsheet would read as a formula
(a leading ``= + - @``, tab or carriage return) is written with a leading ``'`` (OWASP's advice
against CSV injection), which :func:`read_rows` takes off again.

A kill can tear the last line. On resume a last line without its newline is cut off (that
submission is graded again), and a batch that needs exercise columns the file lacks rewrites
the header, the old rows kept, through a temporary file and an atomic rename.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from pathlib import Path

HEAD = ("submission", "student", "notebook")
TAIL = ("total", "possible", "status", "message")
STATUSES = ("graded", "duplicate", "unreadable", "unknown_notebook", "grader_error")


FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def cell(value: str) -> str:
    """``value`` safe for a spreadsheet: a leading ``'`` where it would start a formula."""
    return "'" + value if value.startswith(FORMULA_START) else value


def uncell(value: str) -> str:
    return value[1:] if value.startswith("'") and value[1:].startswith(FORMULA_START) else value


def sidecar(path: Path) -> Path:
    """Where the full reports of gradebook ``path`` go: ``grades.csv`` -> ``grades.reports.jsonl``."""
    return Path(path).with_suffix(".reports.jsonl")


def key(submission: str | Path) -> str:
    """How a submission is recognised on resume: its absolute path."""
    return os.path.abspath(submission)


def _cut_torn_tail(path: Path) -> None:
    if not path.is_file() or path.stat().st_size == 0:
        return
    data = path.read_bytes()
    if not data.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


def read_rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """Header and rows of an existing gradebook (a torn last line is ignored)."""
    text = Path(path).read_text(encoding="utf-8")
    if not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    reader = csv.reader(io.StringIO(text))
    rows = list(reader)
    if not rows:
        return [], []
    header = rows[0]
    return header, [{k: uncell(v) for k, v in zip(header, r)} for r in rows[1:] if r]


class Gradebook:
    """Append-only CSV plus its JSON-lines sidecar. ``exercises``: the columns this batch needs,
    in order. ``resume``: keep what the file holds (else start it afresh)."""

    def __init__(self, path: str | Path, exercises: list[str], resume: bool = False):
        self.path = Path(path)
        self.reports_path = sidecar(self.path)
        self.done: set[str] = set()
        header = [*HEAD, *exercises, *TAIL]
        if resume and self.path.is_file() and self.path.stat().st_size:
            _cut_torn_tail(self.path)
            _cut_torn_tail(self.reports_path)
            old_header, rows = read_rows(self.path)
            if old_header[:len(HEAD)] != list(HEAD) or old_header[-len(TAIL):] != list(TAIL):
                raise ValueError(f"{self.path}: not a gradebook written by `grader check` "
                                 f"(its header is {','.join(old_header[:6])}...); name a new file")
            self.done = {key(r["submission"]) for r in rows}
            old_ex = old_header[len(HEAD):-len(TAIL)]
            self.exercises = old_ex + [e for e in exercises if e not in old_ex]
            if self.exercises != old_ex:
                self._rewrite(rows)
        else:
            self.exercises = list(exercises)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.path, "w", newline="", encoding="utf-8") as f:
                csv.writer(f).writerow(header)
            self.reports_path.write_text("")
        self._csv = open(self.path, "a", newline="", encoding="utf-8")
        self._jsonl = open(self.reports_path, "a", encoding="utf-8")

    @property
    def header(self) -> list[str]:
        return [*HEAD, *self.exercises, *TAIL]

    def _rewrite(self, rows: list[dict[str, str]]) -> None:
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", dir=self.path.parent)  # O_EXCL, unguessable
        try:
            with open(fd, "w", newline="", encoding="utf-8") as f:
                w = csv.writer(f)
                w.writerow(self.header)
                for r in rows:
                    w.writerow([cell(r.get(c, "")) for c in self.header])
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            os.unlink(tmp)
            raise

    def append(self, report, student: str, status: str, message: str) -> None:
        """Record one finished submission (a :class:`grader.judging.runner.SubmissionReport`), durably."""
        assert status in STATUSES, status
        data = report.to_dict()
        data.update(student=student, status=status, message=message)
        self._jsonl.write(json.dumps(data) + "\n")  # first: a row in the CSV always has its report
        self._jsonl.flush()
        os.fsync(self._jsonl.fileno())
        pts = {e.name: f"{e.points:g}" for e in report.exercises}
        possible = f"{report.possible:g}" if report.notebook else ""
        row = [cell(report.path), cell(student), report.notebook or "", *(pts.get(e, "") for e in self.exercises),
               f"{report.points:g}", possible, status, cell(message)]
        buf = io.StringIO()
        csv.writer(buf).writerow(row)
        self._csv.write(buf.getvalue())  # one write per row: a kill tears at most this line
        self._csv.flush()
        os.fsync(self._csv.fileno())
        self.done.add(key(report.path))

    def close(self) -> None:
        self._csv.close()
        self._jsonl.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def read_reports(path: Path) -> list[dict]:
    """The reports of a sidecar (``.jsonl``) or of ``grader check --json`` output (``.json``),
    the last report of each submission kept."""
    text = Path(path).read_text(encoding="utf-8")
    if Path(path).suffix == ".jsonl":
        reports = []
        for line in text.splitlines():
            try:
                reports.append(json.loads(line))
            except json.JSONDecodeError:
                continue  # a torn last line
    else:
        reports = json.loads(text)
        if isinstance(reports, dict):
            reports = [reports]
    latest = {key(r["path"]): r for r in reports if isinstance(r, dict) and "path" in r}
    return list(latest.values())
