"""``grader``: grade submissions and build notebooks.

    grader check PATH...            grade files, globs and folders (recursively *.ipynb, *.py) in one
                                    pool of submission x exercise jobs (--jobs, default: all cores);
                                    --gradebook CSV written as it goes, --resume, --json, --stats,
                                    --similarity (the similarity report of the same files, after it)
    grader similarity PATH...       which submissions share their answers: per exercise, pairs ranked by
                                    similarity, and answers close to the reference solution; writes
                                    similarity.csv and similarity.html in --out (default similarity/)
    grader stats BOOK_OR_JSON       cohort analytics: score distributions, per-check pass rates, the
                                    most frequent failures (--plot PNG)
    grader gradescope NB --out DIR  write DIR/autograder.zip, Gradescope's autograder for notebook NB
    grader doctor [--record]        compare this environment with the course's (versions, rollout
                                    fingerprints, MuJoCo rendering, the course package)
    grader solve [NOTEBOOK...]      write solved notebooks (default: all) to build/solved/
    grader stubs [--write] [NB...]  check (or rewrite) the student stubs against solutions/
    grader list                     the suites, their exercises and points
    grader bundle OUT [--through NN]  write the student bundle (no solutions, no hidden checks;
                                    notebooks 01..NN and no course module answering an open one)

Exit status of ``check``: 0 when grading ran -- an unreadable or broken submission is graded
too, with 0 of its notebook's points and the reason --, 2 on a usage error (nothing to grade,
--resume without --gradebook, a gradebook that is not one), 130 when interrupted. It does not
say whether a student passed. ``doctor``: 0 when everything matches, 1 when something differs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from grader.authoring import build
from grader.checks import EXTENDED_ENV_VAR, TIME_SCALE_ENV_VAR
from grader.authoring.registry import load_suite, suite_keys


def _cmd_check(args) -> int:
    from grader.cohort.batch import default_jobs, grade_batch, plan, status_of, summary_counts
    from grader.cohort.gradebook import Gradebook, key, read_reports
    from grader.cohort.progress import Progress
    from grader.cohort.report import format_json, format_text

    if args.time_scale:
        os.environ[TIME_SCALE_ENV_VAR] = str(args.time_scale)
    if args.extended:
        os.environ[EXTENDED_ENV_VAR] = "1"
    if args.resume and not args.gradebook:
        print("grader check: --resume needs --gradebook FILE (the gradebook to continue)", file=sys.stderr)
        return 2
    if args.jobs is not None and args.jobs < 1:
        print("grader check: --jobs must be at least 1", file=sys.stderr)
        return 2
    from grader.judging import world

    if args.unsafe:
        os.environ[world.UNSAFE_ENV] = "1"
        print("grader check: --unsafe: submitted code runs without the whitelisted world (grader.judging.world)",
              file=sys.stderr)
    else:
        ok, why = world.available()
        if not ok:
            print(f"grader check: this machine does not let the grader isolate submitted code ({why}); "
                  "refusing to grade (--unsafe grades with less isolation)", file=sys.stderr)
            return 2
    batch = plan(args.paths, notebook=args.notebook)
    for message in batch.messages:
        print(message, file=sys.stderr)
    if not batch.items:
        print("grader check: nothing to grade", file=sys.stderr)
        return 2
    book = None
    if args.gradebook:
        exercises = list(dict.fromkeys(ex for it in batch.items if it.suite for ex in it.suite.exercises))
        try:
            book = Gradebook(args.gradebook, exercises, resume=args.resume)
        except ValueError as err:
            print(f"grader check: {err}", file=sys.stderr)
            return 2
    todo = [it for it in batch.items if book is None or key(it.path) not in book.done]
    if book is not None and args.resume:
        print(f"resuming {args.gradebook}: {len(batch.items) - len(todo)} of {len(batch.items)} submissions "
              "already graded", file=sys.stderr)
    progress = Progress(len(todo), enabled=False if args.json else None)
    statuses: list[str] = []

    def on_done(report, item) -> None:
        status, message = status_of(report, item)
        statuses.append(status)
        if book is not None:
            book.append(report, item.student, status, message)
        if not args.json:
            progress.clear()
            print(format_text(report, verbose=not args.brief) + (f"  [{status}] {message}\n" if status ==
                                                                   "duplicate" else ""), flush=True)
        progress.advance(status not in ("graded", "duplicate"))

    try:
        reports = grade_batch(todo, jobs=args.jobs or default_jobs(), on_done=on_done)
    except KeyboardInterrupt:
        progress.close()
        where = f"; {len(book.done)} submissions are in {args.gradebook}: add --resume to go on" if book else ""
        print(f"interrupted after {len(statuses)} of {len(todo)} submissions{where}", file=sys.stderr)
        return 130
    finally:
        if book is not None:
            book.close()
    progress.close()
    every = [r.to_dict() for r in reports]
    if book is not None and args.resume:  # the submissions graded before, from the gradebook's reports
        every = read_reports(book.reports_path)
    if args.json:
        print(format_json(every))
    if len(todo) > 1 or book is not None:
        print(f"{len(todo)} submissions: {summary_counts(statuses)}"
              + (f"; gradebook: {args.gradebook}" if book else ""), file=sys.stderr)
    if args.stats:
        from grader.cohort.stats import cohort_stats, format_stats

        print(format_stats(cohort_stats(every)), file=sys.stderr if args.json else sys.stdout)
    if args.similarity:  # beside the gradebook (grades.csv -> grades.similarity/), else in similarity/
        out = Path(args.gradebook).with_suffix(".similarity") if args.gradebook else Path("similarity")
        _similarity(args.paths, args.notebook, out, file=sys.stderr if args.json else sys.stdout)
    return 0


def _similarity(paths, notebook, out: Path, threshold: float | None = None, file=None):
    from grader.cohort.similarity import THRESHOLD, similarity_report
    from grader.cohort.similarity_report import format_summary, write_report

    report = similarity_report(paths, notebook=notebook, threshold=THRESHOLD if threshold is None else threshold)
    csv_path, html_path = write_report(report, out)
    print(format_summary(report) + f"similarity report: {html_path} (open it in a browser), {csv_path}",
          file=file or sys.stdout)
    return report


def _cmd_similarity(args) -> int:
    if not 0 < args.threshold <= 1:
        print("grader similarity: --threshold must be in (0, 1]", file=sys.stderr)
        return 2
    report = _similarity(args.paths, args.notebook, Path(args.out), args.threshold)
    if not report.answers:
        print("grader similarity: no answer to compare (every exercise missing, untouched or unreadable)",
              file=sys.stderr)
        return 2
    return 0


def _cmd_stats(args) -> int:
    from grader.cohort.stats import format_stats, load, plot

    path = Path(args.source)
    if not path.is_file():
        print(f"grader stats: {path}: no such file (a gradebook .csv, a `grader check --json` output, "
              "or a .reports.jsonl)", file=sys.stderr)
        return 2
    try:
        stats = load(path)
    except (ValueError, KeyError) as err:
        print(f"grader stats: {path}: cannot read it as a gradebook or reports ({err})", file=sys.stderr)
        return 2
    print(format_stats(stats, top=args.top), end="")
    if args.plot:
        print(f"histograms written to {plot(stats, args.plot)}", file=sys.stderr)
    return 0


def _cmd_gradescope(args) -> int:
    from grader.cohort.gradescope import write_autograder
    from grader.authoring.registry import suite_for_notebook

    stem = Path(args.notebook).stem
    suite = suite_for_notebook(stem)
    if suite is None:
        print(f"grader gradescope: no notebook {stem!r}; one of: {', '.join(k[2:] for k in suite_keys())}",
              file=sys.stderr)
        return 2
    print(write_autograder(suite, Path(args.out)))
    return 0


def _cmd_doctor(args) -> int:
    from grader import doctor

    if args.record:
        print(f"fingerprints recorded in {doctor.record()}")
        return 0
    findings = doctor.diagnose()
    print(doctor.format_findings(findings), end="")
    return 0 if all(f.ok for f in findings) else 1


def _cmd_solve(args) -> int:
    notebooks = [Path(p) for p in args.notebooks] or build.student_notebooks()
    for path in build.write_solved(notebooks, Path(args.out)):
        print(path)
    return 0


def _cmd_stubs(args) -> int:
    status = 0
    for nb in [Path(p) for p in args.notebooks] or build.student_notebooks():
        if args.write:
            build.write_stubs(nb)
            print(f"{nb.name}: stubs rewritten from solutions/")
            continue
        drift = build.stub_drift(nb)
        if drift:
            status = 1
            print(f"{nb.name}: stubs differ from solutions/ for {', '.join(drift)} "
                  "(run `grader stubs --write`)")
        else:
            print(f"{nb.name}: stubs match solutions/")
    return status


def _cmd_list(args) -> int:
    for key in suite_keys():
        suite = load_suite(key)
        extra = load_suite(key, extended=True).total_points - suite.total_points
        print(f"{suite.notebook}: {suite.total_points:g} points"
              + (f" (+{extra:g} in the extended tier, --extended)" if extra else ""))
        for ex in suite.exercises:
            checks = suite.checks_for(ex)
            public = sum(c.spec.visibility == "public" for c in checks)
            equation = [c for c in checks if c.name in suite.equation_checks_for(ex)]
            print(f"  {ex}: {suite.points_for(ex):g} points, {len(checks)} checks ({public} public; "
                  f"{len(equation)} of the equation, {sum(c.spec.points for c in equation):g} points)")
    return 0


def _cmd_bundle(args) -> int:
    from grader.authoring.bundle import write_bundle
    from grader.authoring.release import release

    try:
        rel = release(args.through, args.open_from) if args.through else None
    except ValueError as e:
        print(f"grader bundle: {e}", file=sys.stderr)
        return 2
    print(write_bundle(Path(args.out), args.through and rel.through, args.open_from and rel.first_open))
    if rel is not None:
        print(f"notebooks {rel.notebooks[0][:2]}-{rel.notebooks[-1][:2]}; withheld from course/: "
              + (", ".join(f"{m} ({why})" for m, why in rel.withheld.items()) or "nothing"))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="grader", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("check", help="grade submissions: files, globs, folders")
    p.add_argument("paths", nargs="+", help=".ipynb or .py files, globs, or folders (searched recursively)")
    p.add_argument("--notebook", help="which notebook they answer, e.g. 01_mdp (default: from each file)")
    p.add_argument("--json", action="store_true", help="print one JSON report for all submissions")
    p.add_argument("--gradebook", metavar="CSV",
                   help="write a gradebook as the batch goes (one row per submission; full reports "
                        "beside it in CSV's name .reports.jsonl)")
    p.add_argument("--resume", action="store_true",
                   help="skip the submissions already in --gradebook and append the rest (run it from the "
                        "same folder, with the same paths: submissions are recognised by their path)")
    p.add_argument("--stats", action="store_true", help="after the batch, print the cohort's statistics")
    p.add_argument("--brief", action="store_true", help="exercise totals only, no per-check lines")
    p.add_argument("--jobs", type=int, default=None,
                   help="exercises graded in parallel, over all submissions (default: the number of cores)")
    p.add_argument("--time-scale", type=float, metavar="X",
                   help="multiply every check's time limit by X, on a slow machine (default 1)")
    p.add_argument("--extended", action="store_true",
                   help="also grade the extended tier (checks that train for minutes; off by default)")
    p.add_argument("--similarity", action="store_true",
                   help="after the batch, the similarity report of the same files (beside --gradebook: "
                        "grades.csv -> grades.similarity/; else in similarity/)")
    p.add_argument("--unsafe", action="store_true",
                   help="grade even where the kernel refuses the namespaces that isolate submitted code "
                        "(less isolation: no private network, files or processes)")
    p.set_defaults(func=_cmd_check)
    from grader.cohort.similarity import THRESHOLD

    p = sub.add_parser("similarity", help="which submissions share their answers (a reason to look, not a verdict)")
    p.add_argument("paths", nargs="+", help=".ipynb or .py files, globs, or folders (searched recursively)")
    p.add_argument("--notebook", help="which notebook they answer, e.g. 01_mdp (default: from each file)")
    p.add_argument("--out", default="similarity", help="folder for similarity.csv and similarity.html "
                   "(default: similarity/)")
    p.add_argument("--threshold", type=float, default=THRESHOLD,
                   help=f"flag pairs at this similarity and above (default {THRESHOLD})")
    p.set_defaults(func=_cmd_similarity)
    p = sub.add_parser("stats", help="cohort analytics of a batch: scores, pass rates, frequent failures")
    p.add_argument("source", help="a gradebook .csv (its .reports.jsonl beside it), or `grader check --json` output")
    p.add_argument("--plot", metavar="PNG", help="also write a histogram of each exercise's scores")
    p.add_argument("--top", type=int, default=10, help="how many frequent failures to list (default 10)")
    p.set_defaults(func=_cmd_stats)
    p = sub.add_parser("gradescope", help="write a Gradescope autograder.zip for one notebook")
    p.add_argument("notebook", help="e.g. 01_mdp (or notebooks/01_mdp.ipynb)")
    p.add_argument("--out", required=True, help="folder for autograder.zip")
    p.set_defaults(func=_cmd_gradescope)
    p = sub.add_parser("doctor", help="compare this environment with the course's: versions, rollouts, rendering")
    p.add_argument("--record", action="store_true",
                   help="record this machine's rollout fingerprints in grader/fingerprints.json (instructors)")
    p.set_defaults(func=_cmd_doctor)
    p = sub.add_parser("solve", help="build solved notebooks from solutions/")
    p.add_argument("notebooks", nargs="*")
    p.add_argument("--out", default="build/solved")
    p.set_defaults(func=_cmd_solve)
    p = sub.add_parser("stubs", help="check the student stubs against solutions/")
    p.add_argument("notebooks", nargs="*", help="default: every notebook in notebooks/")
    p.add_argument("--write", action="store_true", help="rewrite the stubs instead of checking them")
    p.set_defaults(func=_cmd_stubs)
    p = sub.add_parser("list", help="list suites, exercises and points")
    p.set_defaults(func=_cmd_list)
    p = sub.add_parser("bundle", help="write the student bundle: no solutions, no hidden checks")
    p.add_argument("out", help="a new folder")
    p.add_argument("--through", metavar="NN", help="release notebooks 01..NN only (default: all)")
    p.add_argument("--open-from", metavar="KK", help="notebooks KK..NN are still open (default: NN alone); "
                   "a course module answering an open notebook's exercise is withheld")
    p.set_defaults(func=_cmd_bundle)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
