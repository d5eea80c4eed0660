"""What the student's code prints while it is graded: kept with a bound, and never a cost.

Students leave debugging prints in their functions, and a learning check calls a function tens of
thousands of times. Two mechanisms make that free:

* In the student process (and in the in-notebook ``check()``), ``print`` is a :class:`CappedPrint`:
  it formats its arguments only while the judge still wants output -- the first ``KEEP_BYTES`` of
  what is printed during the *public* checks -- and past that only counts the call. A print of a
  Q-table in every update then costs a function call, not the formatting of 100 000 arrays, so it
  cannot push a correct answer over its CPU budget. ``print(..., file=f)`` to a file of the
  student's own is left alone.
* The student process's stdout and stderr are one pipe that the judge drains whenever it waits
  for an answer (:mod:`grader.judging.studentproc`), keeping what :class:`Printed` decides and counting the rest,
  so a write (``sys.stdout.write``, a library's C code) never fails and never waits for long. The
  size limit on files stays for the files the code opens itself.

Nothing here is evidence: the counts the student process reports (print calls it did not format)
only shape that student's own message. What is printed during a hidden check is counted, never
shown: it could carry the check's inputs.
"""

from __future__ import annotations

import builtins
import os
import re
import sys

KEEP_BYTES = 4096  # of the public checks' output, shown in the report
TAIL_BYTES = 400  # of everything, for the message when the process dies (its last line)
MAX_SEGMENTS = 20

_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")


def printable(text: str) -> str:
    """``text`` with control characters (terminal escapes included) shown as ``?``; newlines and tabs kept."""
    return _CONTROL.sub("?", text)


class CappedPrint:
    """``print`` for code under test: formats and writes while ``allowance`` (bytes) lasts, then
    counts the calls it skips in ``skipped``. ``sink`` (default: the stream print would use) takes
    the formatted text."""

    def __init__(self, allowance: int = 0, sink=None):
        self.allowance = allowance
        self.skipped = 0
        self.formatted = 0  # bytes
        self.sink = sink
        self.real = builtins.print

    def __call__(self, *args, sep=" ", end="\n", file=None, flush=False):
        if file is not None and file is not sys.stdout and file is not sys.stderr:
            return self.real(*args, sep=sep, end=end, file=file, flush=flush)
        if self.allowance <= 0:
            self.skipped += 1
            return None
        text = ((" " if sep is None else sep).join(map(str, args))) + ("\n" if end is None else end)
        n = len(text.encode("utf-8", "replace"))
        self.allowance -= n
        self.formatted += n
        if self.sink is not None:
            return self.sink(text)
        return self.real(text, end="", file=file, flush=flush)


class Printed:
    """The judge's account of what the student process printed, check by check."""

    def __init__(self):
        self.bytes = 0  # received during checks, public and hidden
        self.hidden_bytes = 0
        self.skipped = 0  # print calls the student process did not format (its own count)
        self.segments: list[list] = []  # [check title, kept bytes], public checks only, in order
        self.tail = b""
        self._check: tuple[str, bool] | None = None  # (title, public) of the running check

    def begin(self, title: str, public: bool) -> None:
        self._check = (title, public)

    def end(self) -> None:
        self._check = None

    @property
    def kept(self) -> int:
        return sum(len(seg[1]) for seg in self.segments)

    def wanted(self) -> int:
        """How many bytes of print output the running call may still format."""
        if self._check is None or not self._check[1]:
            return 0
        return max(0, KEEP_BYTES - self.kept)

    def feed(self, data: bytes) -> None:
        self.tail = (self.tail + data)[-TAIL_BYTES:]
        if self._check is None:  # start-up: the imports' noise; only the tail is kept
            return
        self.bytes += len(data)
        title, public = self._check
        if not public:
            self.hidden_bytes += len(data)
            return
        room = KEEP_BYTES - self.kept
        if room <= 0:
            return
        if not self.segments or self.segments[-1][0] != title:
            if len(self.segments) >= MAX_SEGMENTS:
                return
            self.segments.append([title, b""])
        self.segments[-1][1] += data[:room]

    def count_skipped(self, n) -> None:
        if isinstance(n, int) and not isinstance(n, bool) and 0 < n < 1 << 62:
            self.skipped += n

    def record(self) -> dict | None:
        """What the judge reports to the grader (None: nothing was printed during the checks)."""
        if not self.bytes and not self.skipped:
            return None
        return {"bytes": self.bytes, "hidden_bytes": self.hidden_bytes, "skipped_prints": self.skipped,
                "shown": [[t, s.decode("utf-8", "replace")] for t, s in self.segments]}


def drain(fd: int, printed: Printed) -> bool:
    """Read what is waiting on the (non-blocking) pipe ``fd`` into ``printed``; False at end of file."""
    while True:
        try:
            data = os.read(fd, 1 << 20)
        except (BlockingIOError, InterruptedError):
            return True
        except OSError:
            return False
        if not data:
            return False
        printed.feed(data)


def parse_record(rec) -> dict | None:
    """The judge's output record, validated (the grader's side; the judge is trusted, this is belt and braces)."""
    if not isinstance(rec, dict):
        return None
    nums = {k: rec.get(k) for k in ("bytes", "hidden_bytes", "skipped_prints")}
    if not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 1 << 62 for v in nums.values()):
        return None
    shown = rec.get("shown")
    if not isinstance(shown, list):
        return None
    segments, room = [], KEEP_BYTES
    for seg in shown[:MAX_SEGMENTS]:
        if isinstance(seg, list) and len(seg) == 2 and all(isinstance(s, str) for s in seg) and room > 0:
            segments.append([seg[0][:120], seg[1][:room]])
            room -= len(seg[1][:room])
    return {**nums, "shown": segments}


def size(n: int) -> str:
    for unit, scale in (("GB", 1 << 30), ("MB", 1 << 20), ("KB", 1 << 10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} bytes"


def describe(rec: dict, max_lines: int = 12) -> list[str]:
    """The lines a report shows for ``rec`` (see :func:`parse_record`): what was printed, whether it
    was cut, and its first ``max_lines`` lines, control characters removed."""
    kept = sum(len(s.encode()) for _, s in rec["shown"])
    amount = size(rec["bytes"]) if rec["bytes"] else ""
    if rec["skipped_prints"]:
        n = rec["skipped_prints"]
        amount += (", then " if amount else "") + f"{n:,} more print call{'s' if n != 1 else ''} that were cut " \
                                                  "(not formatted, not shown)"
    cut = rec["skipped_prints"] > 0 or rec["bytes"] > kept
    if not kept:
        where = "none of it is shown: it came during hidden checks, whose inputs stay hidden"
    elif cut:
        where = f"the first {size(kept)}, from the public checks, are below"
    else:
        where = "it is below"
    lines = [f"your code printed during the checks: {amount}; {where}. "
             "Printing costs no points, but remove debugging prints before you hand in."]
    total = 0
    for title, text in rec["shown"]:
        body = printable(text).rstrip("\n").splitlines()
        room = max_lines - total
        total += len(body)
        if room > 0:
            lines.append(f"  during '{title}':")
            lines += [f"  | {ln[:160]}" for ln in body[:room]]
    if total > max_lines:
        lines.append(f"  | ... ({total - max_lines} more line{'s' if total - max_lines != 1 else ''})")
    return lines
