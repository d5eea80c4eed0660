"""The similarity report's time on a cohort: N submissions of one notebook (default 300 of 08_sac).

    .venv/bin/python benchmarks/similarity.py [--n 300] [--notebook 08_sac] [--keep DIR]

A script, not a test: the time depends on the machine and on what else runs on it, so it prints
the load average (``/proc/loadavg``) beside it. Each submission answers every exercise of the
notebook with one of its correct answers (the alternatives of tests/grader's ``CORRECT`` lists, or
the reference solution), picked at random, with its local variables renamed at random and the
stub's docstring kept: a cohort where every answer has hundreds of look-alikes, the worst case for
the number of pairs that share something. It times ``grader similarity`` (discovery, extraction,
fingerprints, every pair of every exercise, the CSV and HTML written) and prints its summary.
"""

from __future__ import annotations

import argparse
import random
import sys
import tempfile
import textwrap
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests" / "grader"))

from grader.authoring import build

from grader.cohort import similarity, similarity_report  # noqa: E402
from grader.authoring.registry import load_suite  # noqa: E402
from test_buggy_answers import CORRECT, PRELUDES  # noqa: E402
from test_similarity import _renamed, _strip_docstring, _with_docstring  # noqa: E402


def write_cohort(folder: Path, notebook: str, n: int, seed: int = 0) -> None:
    rng = random.Random(seed)
    refs = build.solution_sources(load_suite("nb" + notebook))
    choices = {name: [_strip_docstring(src)] for name, src in refs.items()}
    for nb, exercise, source in CORRECT:
        if nb == notebook:
            choices[exercise].append(textwrap.dedent(source))
    for i in range(n):
        tag = "".join(rng.choice("abcdefghijklmnopqrstuvwxyz") for _ in range(rng.randint(1, 6)))
        parts = [_with_docstring(_renamed(rng.choice(choices[name]), name, tag), name, refs[name]) for name in refs]
        (folder / f"{notebook}-student{i:03d}.py").write_text(PRELUDES[notebook] + "\n\n".join(parts))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=300, help="submissions (default 300)")
    parser.add_argument("--notebook", default="08_sac")
    parser.add_argument("--keep", help="write the cohort and the report here instead of a temporary folder")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.keep or tmp)
        cohort = root / "cohort"
        cohort.mkdir(parents=True, exist_ok=True)
        write_cohort(cohort, args.notebook, args.n)
        load = Path("/proc/loadavg").read_text().split()[:3]
        start = time.perf_counter()
        report = similarity.similarity_report([str(cohort)])
        similarity_report.write_report(report, root / "report")
        seconds = time.perf_counter() - start
        pairs = sum(a * (a - 1) // 2 + a for a in report.answers.values())
        print(similarity_report.format_summary(report, top=1), end="")
        print(f"{args.n} submissions of {args.notebook}: {pairs} pairs compared in {seconds:.1f} s "
              f"(load average before: {' '.join(load)}; after: {' '.join(Path('/proc/loadavg').read_text().split()[:3])})")


if __name__ == "__main__":
    main()
