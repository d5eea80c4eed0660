"""What the student's world costs: every solved notebook graded in the world and under the older
lock-in (``grader check --unsafe``: no new root, network or PID namespace), side by side.

    .venv/bin/python benchmarks/world_cost.py [--repeats 3] [--jobs 2] [NN ...]

First each way grades notebook 01 once, to start its judge server. Then, for each notebook (all ten
by default), the two ways are graded in turn, ``--repeats`` times each, the way that goes first
alternating from one round to the next; the script prints the median wall time of each way and their
ratio, then the sum over the notebooks. Both ways must give full marks.
A script, not a test: timings depend on the machine; run it on a quiet one, or read the ratio only.
Target: the world at most 10% slower than the older lock-in.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from grader.authoring import build
from grader.judging.runner import grade
from grader.judging.world import UNSAFE_ENV

WAYS = ("world", "unsafe")


def graded_in(way: str, path: Path, jobs: int) -> tuple[float, float, float]:
    """Grade ``path`` the ``way`` given; (wall seconds, points, possible)."""
    if way == "unsafe":
        os.environ[UNSAFE_ENV] = "1"
    else:
        os.environ.pop(UNSAFE_ENV, None)
    t0 = time.perf_counter()
    report = grade(path, jobs=jobs)
    return time.perf_counter() - t0, report.points, report.possible


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebooks", nargs="*", help="two-digit numbers (default: all)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=2, help="exercises graded at once")
    parser.add_argument("--unsafe-first", action="store_true", help="the older lock-in goes first in odd rounds")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        solved = build.write_solved(build.student_notebooks(), Path(tmp))
        solved = [p for p in solved if not args.notebooks or p.stem[:2] in args.notebooks]
        totals = dict.fromkeys(WAYS, 0.0)
        print(f"{'notebook':24s} {'world s':>9s} {'unsafe s':>9s} {'ratio':>6s}")
        first = build.write_solved([build.student_notebooks()[0]], Path(tmp) / "warm-up")[0]
        for way in WAYS:  # each way's judge server started
            graded_in(way, first, args.jobs)
        rounds = 1 if args.unsafe_first else 0
        for path in solved:
            times = {way: [] for way in WAYS}
            for _ in range(args.repeats):
                rounds += 1
                for way in (WAYS if rounds % 2 else WAYS[::-1]):
                    wall, points, possible = graded_in(way, path, args.jobs)
                    assert points == possible, f"{path.stem}, {way}: {points:g}/{possible:g}"
                    times[way].append(wall)
            median = {way: statistics.median(times[way]) for way in WAYS}
            for way in WAYS:
                totals[way] += median[way]
            print(f"{path.stem:24s} {median['world']:9.1f} {median['unsafe']:9.1f} "
                  f"{median['world'] / median['unsafe']:6.2f}", flush=True)
        print(f"{'sum':24s} {totals['world']:9.1f} {totals['unsafe']:9.1f} "
              f"{totals['world'] / totals['unsafe']:6.2f}")


if __name__ == "__main__":
    main()
