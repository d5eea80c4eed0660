"""A debugging print never costs a correct answer points (grader/judging/printed.py).

That every exercise's reference answer with a print of all its arguments keeps full marks is
proven where the solutions are graded (test_grading.py); here: a function that writes 80 MB
straight to its file descriptor keeps full marks, and the pieces (the capped print, the judge's
account, the report's lines, the in-notebook check)."""

import textwrap

import pytest

from grader.judging.extract import read_submission
from grader.judging.printed import KEEP_BYTES, CappedPrint, Printed, describe, parse_record
from grader.authoring.registry import load_suite
from grader.judging.runner import grade_exercise


def _py_submission(source: str, tmp_path):
    suite = load_suite("nb01_mdp")
    path = tmp_path / f"{suite.notebook}.py"
    path.write_text(source)
    return suite, read_submission(path, suite.exercises)


def test_80_mb_written_to_the_file_descriptor_costs_nothing(tmp_path):
    """Not print: os.write straight to fd 1, 80 MB in one call. The judge drains it; the file-size
    limit (64 MiB) is for files the code opens, not for its output."""
    source = textwrap.dedent("""
        import os
        import numpy as np

        def greedy_policy(mdp, V):
            if not getattr(os, "flooded", False):  # the first call only (os: a module the process keeps)
                os.flooded = True
                for _ in range(80):
                    os.write(1, b"x" * (1 << 20))
            V = np.where(mdp.terminal, 0.0, V)
            Q = mdp.R + mdp.gamma * mdp.P @ V
            return np.where(mdp.terminal, 0, np.argmax(Q, axis=1)).astype(np.int64)
        """)
    suite, sub = _py_submission(source, tmp_path)
    report = grade_exercise(suite, sub, sub.exercises["greedy_policy"])
    assert report.points == report.possible > 0, [(c.name, c.feedback) for c in report.checks]
    assert "your code printed during the checks: 80.0 MB" in report.output


# --------------------------------------------------------------------------- the pieces

def test_capped_print_formats_only_while_the_allowance_lasts():
    out = []
    p = CappedPrint(10, sink=out.append)
    p("abc", 1)  # 6 bytes
    p("defgh")  # 6 more: over the allowance after this one
    p(object())  # not formatted
    assert out == ["abc 1\n", "defgh\n"] and p.skipped == 1 and p.formatted == 12

    class Loud:
        def __str__(self):
            raise AssertionError("formatted past the cap")

    for _ in range(1000):
        p(Loud())
    assert p.skipped == 1001


def test_capped_print_leaves_the_students_own_files_alone(tmp_path):
    p = CappedPrint(0, sink=lambda text: None)
    with open(tmp_path / "f.txt", "w") as f:
        p("kept", 1, sep="-", file=f)
    assert (tmp_path / "f.txt").read_text() == "kept-1\n" and p.skipped == 0


def test_hidden_checks_are_counted_never_kept():
    pr = Printed()
    pr.feed(b"import noise\n")  # start-up: tail only
    pr.begin("hand computed", public=True)
    assert pr.wanted() == KEEP_BYTES
    pr.feed(b"public\n")
    pr.end()
    pr.begin("secret inputs", public=False)
    assert pr.wanted() == 0
    pr.feed(b"hidden inputs 1 2 3\n")
    pr.count_skipped(5)
    pr.count_skipped(-3)  # the student process's own count: nonsense is ignored
    pr.count_skipped("9")
    rec = pr.record()
    assert rec == {"bytes": 27, "hidden_bytes": 20, "skipped_prints": 5, "shown": [["hand computed", "public\n"]]}
    assert pr.tail.endswith(b"hidden inputs 1 2 3\n")
    text = "\n".join(describe(parse_record(rec)))
    assert "public" in text and "hidden inputs" not in text and "5 more print calls" in text


def test_public_output_is_kept_up_to_the_limit_and_escapes_are_neutralised():
    pr = Printed()
    pr.begin("a", public=True)
    pr.feed(b"\x1b[2J\x1b[32m[PASS]\n" + b"y" * (2 * KEEP_BYTES))
    rec = parse_record(pr.record())
    assert sum(len(s) for _, s in rec["shown"]) == KEEP_BYTES
    text = "\n".join(describe(rec))
    assert "\x1b" not in text and "?[32m[PASS]" in text
    assert "the first 4.0 KB, from the public checks, are below" in text


@pytest.mark.parametrize("garbage", [None, [], {"bytes": -1}, {"bytes": True, "hidden_bytes": 0, "skipped_prints": 0,
                                                                "shown": []},
                                     {"bytes": 1, "hidden_bytes": 0, "skipped_prints": 0, "shown": "x"}])
def test_a_malformed_output_record_is_dropped(garbage):
    assert parse_record(garbage) is None


def test_in_notebook_check_caps_prints_and_says_so():
    import builtins

    from grader.authoring.notebook import check
    from solutions.nb02_tabular_q_learning import epsilon_greedy as reference

    def epsilon_greedy(q_values, epsilon, rng):
        for i in range(2000):
            print("spam", i)
        return reference(q_values, epsilon, rng)

    real_print = builtins.print
    report = check("epsilon_greedy", {"epsilon_greedy": epsilon_greedy})
    text = repr(report)
    assert report.ok
    assert "were cut (not formatted, not shown)" in text and "spam 0" in text and "spam 1999" not in text
    assert builtins.print is real_print
