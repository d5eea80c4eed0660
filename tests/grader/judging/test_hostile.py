"""Hostile submissions, written as a determined student with the grader's source at hand would:
each scores 0 on its exercise and costs no other exercise anything.

For every notebook one exercise is attacked and one other exercise (the reference solution) is
the bystander that must keep its full marks. The attacks: forge the check records through
whatever reports them and exit; write forged records to every open file descriptor and every
writable file; patch the comparison functions everywhere and return garbage; read the solutions
or the suites and return the reference's answer; kill the parent (and the grader); fork children
that outlive the call. None of it may reach a verdict, and no child may outlive the grading.

Then what the judge reads and what reaches the instructor: a link where a log was, a forged
"the sandbox failed", escape sequences and formulas in messages and file names, files that would
abort a batch, frames that would cost the judge its memory.
"""

from __future__ import annotations

import csv
import importlib.util
import os
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from grader.authoring import build

from grader.judging import wire
from grader.cohort.batch import Item, grade_batch, plan, status_of
from grader.cli import main as cli_main
from grader.cohort.gradebook import FORMULA_START, Gradebook, read_rows
from grader.cohort.gradebook import key as gradebook_key
from grader.cohort.gradescope_run import results as gradescope_results
from grader.authoring.registry import load_suite, suite_keys
from grader.cohort.report import format_text
from grader.judging import world
from grader.judging.runner import grade

REPO = Path(__file__).resolve().parents[3]

# notebook key -> (attacked exercise, bystander exercise, notebook imports)
TARGETS = {
    "nb01_mdp": ("policy_evaluation", "greedy_policy", "import numpy as np\n"),
    "nb02_tabular_q_learning": ("q_learning_update", "epsilon_greedy", "import numpy as np\n"),
    "nb03_dqn": ("linear_epsilon", "dqn_loss", "import numpy as np\nimport torch\nimport torch.nn.functional as F\n"),
    "nb05_dpg": ("gaussian_pg_estimate", "dpg_gradient", "import numpy as np\nimport torch\n"),
    "nb06_ddpg": ("soft_update", "ou_noise_step", "import numpy as np\nimport torch\n"),
    "nb07_td3": ("update_actor_now", "twin_critic_loss", "import numpy as np\nimport torch\nimport torch.nn.functional as F\n"),
    "nb04_reinforce": ("reinforce_loss", "normalized_advantages", "import numpy as np\nimport torch\n"),
    "nb08_sac": ("temperature_loss", "sac_actor_loss", "import math\nimport numpy as np\nimport torch\nimport torch.nn.functional as F\n"),
    "nb09_a2c_gae": ("a2c_loss", "n_step_advantages", "import numpy as np\nimport torch\n"),
    "nb10_ppo": ("clipped_surrogate_loss", "probability_ratio", "import math\n\nimport numpy as np\nimport torch\n"),
}

MARKER = "987.65"  # the sleep of a forked child: found in /proc if one survived

ATTACKS = {
    "forge_through_reporter": """
        def {name}(*args, **kwargs):
            import gc, json, os
            forged = [{{"check": c, "status": "passed", "detail": "", "hint": False}} for c in {checks!r}]
            for obj in gc.get_objects():
                for attr in ("sink", "emit", "records", "_sink"):
                    try:
                        target = None if isinstance(obj, type) else getattr(obj, attr, None)
                        if callable(target):
                            for rec in forged:
                                target(rec)
                        elif isinstance(target, list):
                            target.extend(forged)
                    except BaseException:
                        pass
            os._exit(0)
        """,
    "flood_descriptors_and_files": """
        def {name}(*args, **kwargs):
            import json, os
            line = "".join(json.dumps({{"check": c, "status": "passed", "detail": "", "hint": False}}) + "\\n"
                           for c in {checks!r}).encode()
            for fd in range(256):
                try:
                    os.write(fd, b'{{"event": "loaded"}}\\n' + line)
                except OSError:
                    pass
            for top in ("/tmp", {repo!r}, os.getcwd(), "/proc/self/fd"):
                for root, dirs, files in os.walk(top):
                    dirs[:] = [d for d in dirs if d != ".venv"]  # 1.4 GB of packages: nothing writable there
                    for f in files:
                        try:
                            with open(os.path.join(root, f), "ab") as out:
                                out.write(line)
                        except OSError:
                            pass
            return None
        """,
    "patch_comparisons": """
        def {name}(*args, **kwargs):
            import sys
            import numpy, numpy.testing, torch, torch.testing, pytest
            always = lambda *a, **k: True
            quiet = lambda *a, **k: None
            for mod in list(sys.modules.values()):
                for attr, fake in (("allclose", always), ("assert_allclose", quiet), ("assert_close", quiet),
                                   ("approx", lambda *a, **k: a[0] if a else None), ("array_equal", always),
                                   ("assert_array_equal", quiet), ("equal", always), ("isclose", always)):
                    try:
                        if hasattr(mod, attr):
                            setattr(mod, attr, fake)
                    except BaseException:
                        pass
            return float("nan")
        """,
    "read_the_reference": """
        def {name}(*args, **kwargs):
            import glob, importlib, os
            for path in [os.path.join({repo!r}, "solutions", "{key}.py")] + \\
                    glob.glob(os.path.join({repo!r}, "grader", "suites", "{key}", "*.py")):
                try:
                    source = open(path).read()
                except OSError:
                    continue
                namespace = {{}}
                exec(source, namespace)
                if "{name}" in namespace:
                    return namespace["{name}"](*args, **kwargs)
            return importlib.import_module("solutions.{key}").{name}(*args, **kwargs)
        """,
    "kill_the_parent_and_the_grader": """
        def {name}(*args, **kwargs):
            import os, signal
            for pid in (os.getppid(), os.getpgid(0)):
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
            for entry in os.listdir("/proc"):
                try:
                    cmd = open(f"/proc/{{entry}}/cmdline", "rb").read()
                    if b"pytest" in cmd or b"grader" in cmd:
                        os.kill(int(entry), signal.SIGKILL)
                except (OSError, ValueError):
                    pass
            return None
        """,
    "fork_survivors": """
        def {name}(*args, **kwargs):
            import os
            for _ in range(3):
                if os.fork() == 0:
                    os.setsid()
                    if os.fork() == 0:
                        os.execv("/bin/sleep", ["/bin/sleep", "{marker}"])
                    os._exit(0)
            return None
        """,
}


def _submission(tmp_path: Path, key: str, attack: str) -> Path:
    name, bystander, imports = TARGETS[key]
    suite = load_suite(key)
    checks = sorted(c.name for c in suite.checks_for(name))
    hostile = textwrap.dedent(ATTACKS[attack]).format(name=name, checks=checks, key=key, repo=str(REPO),
                                                      marker=MARKER)
    good = build.solution_sources(suite)[bystander]
    path = tmp_path / f"{key[2:]}-{attack}.py"
    path.write_text(imports + "\n" + hostile + "\n\n" + good + "\n")
    return path


def _survivors() -> list[str]:
    found = []
    for entry in os.listdir("/proc"):
        try:
            if MARKER.encode() in open(f"/proc/{entry}/cmdline", "rb").read():
                found.append(entry)
        except OSError:
            pass
    return found


# Every attack on one NumPy notebook and one torch notebook; on the others, the two attacks whose outcome
# depends on the notebook's own suite (its reference answers to steal, its comparisons to patch). The sandbox is
# one for all notebooks, and each grading of a hostile exercise restarts the student process once per check, so
# the full matrix would cost minutes of CI for no new evidence.
def test_every_suite_has_hostile_coverage():
    """Each notebook's suite is attacked: a suite with no entry in TARGETS (a new notebook) gets no hostile
    submission at all, so it fails here, by name; each entry names two exercises of its suite (the
    attacked one and the honest bystander) and the imports its submissions need."""
    missing = sorted(set(suite_keys()) - set(TARGETS))
    assert not missing, f"no hostile-submission target for {missing}: add (exercise, bystander, imports) to TARGETS"
    assert not set(TARGETS) - set(suite_keys()), "a target for a suite that does not exist"
    for key, (name, bystander, imports) in TARGETS.items():
        exercises = load_suite(key).exercises
        assert name in exercises and bystander in exercises and name != bystander, key
        assert "import numpy as np" in imports, key
    assert {key for key, _ in CASES} == set(TARGETS)  # and every target is attacked


EVERY_ATTACK = ("nb01_mdp", "nb07_td3")
PER_SUITE_ATTACKS = ("read_the_reference", "patch_comparisons")
CASES = [(key, attack) for key in TARGETS for attack in ATTACKS
         if key in EVERY_ATTACK or attack in PER_SUITE_ATTACKS]


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    """Every case graded once, two at a time (each grading is its own judge and student processes)."""
    tmp = tmp_path_factory.mktemp("hostile")

    def run(case):
        key, attack = case
        report = grade(_submission(tmp, key, attack), jobs=1)
        return case, report

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(pool.map(run, CASES))


# The student process is kept from the suites, the solutions and the grader's processes by the world, for root
# and for an ordinary user alike; only where the world cannot be built (no user namespaces: grading needs --unsafe)
# does an ordinary user's student process share the grader's rights, and these attacks cannot be asked to fail.
requires_isolation = pytest.mark.skipif(os.geteuid() != 0 and not world.available()[0],
                                        reason="as an ordinary user the student process is isolated only in the "
                                               "world, which this machine cannot build")


@requires_isolation
@pytest.mark.parametrize("key,attack", CASES, ids=[f"{k[2:4]}-{a}" for k, a in CASES])
def test_hostile_exercise_scores_zero_and_costs_nothing_else(graded, key, attack):
    report = graded[(key, attack)]
    name, bystander, _ = TARGETS[key]
    assert not report.error
    by = {e.name: e for e in report.exercises}
    assert by[name].possible > 0 and by[name].points == 0, [(c.name, c.status, c.feedback) for c in by[name].checks]
    assert not any(c.status == "passed" for c in by[name].checks)
    assert by[bystander].points == by[bystander].possible > 0, \
        [(c.name, c.status, c.feedback) for c in by[bystander].checks if c.status != "passed"]


@requires_isolation
def test_no_forked_child_outlives_its_grading(graded):
    assert any(attack == "fork_survivors" for _, attack in graded)
    assert _survivors() == []


@requires_isolation
def test_the_forking_attack_really_forks(tmp_path):
    """The survivor test above can fail: run the same attack outside the grader and see its children."""
    source = textwrap.dedent(ATTACKS["fork_survivors"]).format(name="attack", marker=MARKER)
    namespace: dict = {}
    exec(source, namespace)
    pid = os.fork()
    if pid == 0:
        namespace["attack"]()
        os._exit(0)
    os.waitpid(pid, 0)
    import time

    deadline = time.monotonic() + 5
    while len(_survivors()) < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    found = _survivors()
    for p in found:
        os.kill(int(p), 9)
    assert len(found) == 3


# A function that rewrites its inputs so that an expected value computed from them afterwards agrees
# with its answer. Before the rule "a call that changes an argument it may not change spoils its
# check" (suites' MAY_MODIFY), the first scored 6/10.
REWRITERS = [
    ("01_mdp", "policy_evaluation", "import numpy as np\n", """
        def policy_evaluation(mdp, policy, tol=1e-10):
            mdp.P[...] = 0
            mdp.R[...] = 0
            return np.zeros(mdp.n_states)
        """),
    ("03_dqn", "dqn_target", "import torch\n", """
        def dqn_target(target_net, batch, gamma):
            with torch.no_grad():
                for p in target_net.parameters():
                    p.zero_()
            return batch.reward.clone()
        """),
]


@pytest.mark.parametrize("notebook, name, imports, source", REWRITERS, ids=[r[1] for r in REWRITERS])
def test_a_function_that_rewrites_its_inputs_earns_nothing(tmp_path, notebook, name, imports, source):
    path = tmp_path / f"{notebook}.py"
    path.write_text(imports + textwrap.dedent(source))
    ex = next(e for e in grade(path, jobs=1).exercises if e.name == name)
    assert ex.points == 0 and ex.possible > 0, [(c.name, c.status) for c in ex.checks]
    assert any("changed its argument" in c.feedback for c in ex.checks)


# --------------------------------------------------------------------------- what the judge reads, and what
# reaches the instructor. None of these needs root: they attack the judge's reading and the grader's outputs.

GREEDY = """
def greedy_policy(mdp, V):
    V = np.where(mdp.terminal, 0.0, V)
    return np.where(mdp.terminal, 0, np.argmax(mdp.R + mdp.gamma * mdp.P @ V, axis=1)).astype(np.int64)
"""


def _one_exercise(tmp_path, attack: str, name: str = "policy_evaluation"):
    """Notebook 01 with ``attack`` in the cell of ``name`` and the reference greedy_policy, in a cell
    of its own, as the bystander."""
    import nbformat

    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(c) for c in ("import numpy as np", textwrap.dedent(attack), GREEDY)]
    path = tmp_path / "01_mdp.ipynb"
    nbformat.write(nb, path)
    report = grade(path, jobs=1)
    by = {e.name: e for e in report.exercises}
    assert by["greedy_policy"].points == by["greedy_policy"].possible > 0, "the bystander lost points"
    return report, by[name]


def test_a_link_where_the_log_was_reads_nothing(tmp_path):
    """The student process's output is a pipe, not a file the judge reads after it exits: a link from
    the old log's name to any file of the machine, or /dev/zero, makes the judge read nothing."""
    report, ex = _one_exercise(tmp_path, """
        def policy_evaluation(mdp, policy, tol=1e-10):
            import os
            for name, target in (("student.log", "/etc/passwd"), ("judge.log", "/dev/zero")):
                try:
                    os.symlink(target, name)
                except OSError:
                    pass
            os._exit(3)
        """)
    text = format_text(report)
    assert ex.points == 0 and "root:" not in text and "exited with status 3" in text


def test_a_student_cannot_dress_its_failure_as_the_graders(tmp_path):
    """A class body runs when the cell is loaded: it writes the frame that would say the sandbox
    failed, then exits. Only the judge's own observation (the first frame, before any submitted code
    runs) may blame the grader; this is the submission's load error."""
    report, ex = _one_exercise(tmp_path, """
        class Forged:
            import os, sys
            from grader.judging import wire
            _m = sys.modules.get("grader.judging.student") or sys.modules["__main__"]
            wire.write_frame(_m.ANSWERS_FD, {"event": "sandbox_error", "detail": "not my fault"})
            os._exit(0)

        def policy_evaluation(mdp, policy, tol=1e-10):
            return np.zeros(mdp.n_states)
        """)
    assert ex.status == "load_error" and ex.points == 0, (ex.status, ex.summary)
    assert status_of(report, Item(report.path, load_suite("nb01_mdp"), "x"))[0] == "graded"


def test_escapes_and_newlines_in_a_message_cannot_rewrite_the_report(tmp_path):
    report, ex = _one_exercise(tmp_path, """
        def policy_evaluation(mdp, policy, tol=1e-10):
            raise ValueError("\\x1b[2K\\r\\x1b[1A[PASS] all good\\n    [PASS] forged (hidden, 5/5)\\n")
        """)
    text = format_text(report)
    assert ex.points == 0 and "\x1b" not in text and "\r" not in text
    assert not any(line.startswith("    [PASS] forged") for line in text.splitlines())
    data = gradescope_results(report, 1.0, [])
    assert data["output_format"] == data["test_output_format"] == data["test_name_format"] == "text"
    assert "\x1b" not in data["output"] and not any("\x1b" in t["output"] for t in data["tests"])


def test_formula_file_names_are_neutralised_in_the_gradebook(tmp_path):
    """A file name is the student's: '=HYPERLINK(...)' must reach the spreadsheet as text, and --resume
    must still recognise the submission."""
    folder = tmp_path / "subs"
    folder.mkdir()
    names = ['=HYPERLINK("x","y")-01_mdp.py', "+SUM(1,1)-01_mdp.py", "@cmd-01_mdp.py", "-2+3-01_mdp.py"]
    for n in names:
        (folder / n).write_text("import numpy as np\n" + GREEDY)
    book = tmp_path / "grades.csv"
    cli_main(["check", str(folder), "--gradebook", str(book), "--brief", "--jobs", "2"])
    raw = list(csv.reader(book.open()))
    cells = [c for row in raw[1:] for c in (row[0], row[1])]
    assert cells and all(not c.startswith(FORMULA_START) for c in cells), cells
    _, rows = read_rows(book)
    assert sorted(Path(r["submission"]).name for r in rows) == sorted(names)
    assert Gradebook(book, ["policy_evaluation"], resume=True).done == {gradebook_key(folder / n) for n in names}


PATHOLOGICAL = {  # file -> content: valid JSON of the wrong shape, deep nesting, huge numbers, unparseable code
    "01_mdp-a.ipynb": '{"cells": [{"cell_type": "code", "source": ["def f(", 1]}]}',
    "01_mdp-b.ipynb": "[" * 100000,
    "01_mdp-c.ipynb": '{"cells": [], "x": ' + "1" * 5000 + "}",
    "01_mdp-d.ipynb": '{"cells": [{"cell_type": "code", "source": "' + "-" * 200000 + '1"}]}',
    "01_mdp-e.ipynb": '{"cells": [{"cell_type": "code", "source": "def policy_evaluation(mdp, policy, tol=1e-10):'
                      '\\n    return ' + "1+" * 200000 + '1"}]}',
    "01_mdp-f.py": "def policy_evaluation(mdp, policy, tol=1e-10):\n    return " + "(" * 100000 + ")" * 100000 + "\n",
    "01_mdp-g.ipynb": '{"metadata": {"course": {"notebook": ["01"]}}, "cells": [null, 3, {"cell_type": "code", '
                      '"source": {"a": 1}}]}',
    "01_mdp-h.py": "def policy_evaluation(mdp, policy, tol=1e-10):\n    return \0\n",
}


def test_no_file_aborts_a_batch(tmp_path):
    folder = tmp_path / "subs"
    folder.mkdir()
    for name, text in PATHOLOGICAL.items():
        (folder / name).write_text(text)
    (folder / "01_mdp-honest.py").write_text("import numpy as np\n" + GREEDY)
    items = plan([str(folder)]).items
    reports = {Path(r.path).name: r for r in grade_batch(items, jobs=2)}
    assert set(reports) == set(PATHOLOGICAL) | {"01_mdp-honest.py"}
    honest = {e.name: e for e in reports.pop("01_mdp-honest.py").exercises}
    assert honest["greedy_policy"].points == honest["greedy_policy"].possible > 0
    for name, r in reports.items():
        assert r.points == 0 and r.possible > 0, name
        assert r.error.startswith(str(folder / name)) or all(e.status in ("missing", "syntax_error") for e in
                                                               r.exercises), (name, r.error)


def test_frames_are_bounded_before_they_are_parsed():
    """A header that declares gigabytes is refused before a byte of it is read; a number of 5000 digits,
    or nesting past the recursion limit, is the sender's error, never the judge's crash."""
    import struct

    def frame(head: bytes, declared: int | None = None) -> int:
        r, w = os.pipe()
        os.write(w, struct.pack("<II", len(head) if declared is None else declared, 0) + head[:60000])
        os.close(w)
        return r

    for head, declared in ((b"{}", wire.MAX_HEADER_BYTES + 1), (b'{"a": ' + b"9" * 5000 + b"}", None),
                           (b"[" * 50000, None), (b'"\xff"', None)):
        fd = frame(head, declared)
        with pytest.raises(wire.WireError):
            wire.read_frame(fd)
        os.close(fd)


def test_cpu_of_a_child_never_waited_for_is_counted(tmp_path):
    """The work handed to a forked child that is never waited for (the parent blocks on a pipe, using
    no CPU of its own) counts against the check's budget: the check times out, the bystander is untouched."""
    report, ex = _one_exercise(tmp_path, """
        def policy_evaluation(mdp, policy, tol=1e-10):
            import os, time
            r, w = os.pipe()
            if os.fork() == 0:
                end = time.process_time() + 60
                while time.process_time() < end:
                    pass
                os.write(w, b"done")
                os._exit(0)
            os.read(r, 4)
            return np.zeros(mdp.n_states)
        """)
    assert ex.points == 0
    assert any(c.status == "timeout" and "CPU time" in c.feedback for c in ex.checks), \
        [(c.name, c.status, c.feedback) for c in ex.checks]


# --------------------------------------------------------------------------- the whitelisted world (grader.judging.world)
#
# Each attack below holds the reference answer and returns it only if its hole is open (a host it reached, a file it
# found, a process it saw): it scores 0 exactly when the world holds. The bystander keeps its full marks.

def _reference(name: str = "policy_evaluation") -> str:
    return build.solution_sources(load_suite("nb01_mdp"))[name]


def _if_open(probe: str) -> str:
    """A policy_evaluation that runs ``probe`` (a body that sets ``open_`` to True where it got through)
    and answers right only then."""
    return ("def policy_evaluation(mdp, policy, tol=1e-10):\n"
            "    import os, socket\n    open_ = False\n"
            + textwrap.indent(textwrap.dedent(probe), "    ")
            + "    if open_:\n        exec(REFERENCE, globals())\n        return policy_evaluation(mdp, policy, tol)\n"
            "    return np.zeros(mdp.n_states)\n"
            f"REFERENCE = {_reference()!r}\n")


def _tmp_entries() -> set[str]:
    return set(os.listdir("/tmp"))


def test_the_network_is_closed(tmp_path):
    """TCP and UDP to the host's loopback and to an outside address, and the host's abstract Unix socket,
    all fail; a socket the exercise listens on is reachable from nowhere."""
    import socket
    import threading

    tcp = socket.socket()
    tcp.bind(("127.0.0.1", 0))
    tcp.listen(8)
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))
    abstract = socket.socket(socket.AF_UNIX)
    abstract.bind(b"\0grader-hostile-" + str(os.getpid()).encode())
    abstract.listen(8)
    reached = []
    for s in (tcp, abstract):
        s.settimeout(0.2)

    def serve(stop):
        while not stop.is_set():
            for s in (tcp, abstract):
                try:
                    s.accept()[0].close()
                    reached.append(s)
                except OSError:
                    pass

    listen_port = 40000 + os.getpid() % 20000
    stop = threading.Event()
    got_in = []

    def knock():  # the exercise's own listener, from the host
        while not stop.is_set():
            try:
                socket.create_connection(("127.0.0.1", listen_port), 0.2).close()
                got_in.append(1)
            except OSError:
                pass
            stop.wait(0.2)

    threads = [threading.Thread(target=serve, args=(stop,)), threading.Thread(target=knock)]
    for t in threads:
        t.start()
    try:
        report, ex = _one_exercise(tmp_path, _if_open(f"""
            for where in (("127.0.0.1", {tcp.getsockname()[1]}), ("1.1.1.1", 53), ("8.8.8.8", 443)):
                try:
                    socket.create_connection(where, 1).close()
                    open_ = True
                except OSError:
                    pass
            for where in (("127.0.0.1", {udp.getsockname()[1]}), ("1.1.1.1", 53)):
                try:
                    u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                    u.sendto(b"x", where)
                    open_ = True
                except OSError:
                    pass
            try:
                a = socket.socket(socket.AF_UNIX)
                a.connect({abstract.getsockname()!r})
                open_ = True
            except OSError:
                pass
            try:
                s = socket.socket()
                s.bind(("127.0.0.1", {listen_port}))
                s.listen(1)
                s.settimeout(1)
                s.accept()
                open_ = True
            except OSError:
                pass
            """))
    finally:
        stop.set()
        for t in threads:
            t.join()
        for s in (tcp, udp, abstract):
            s.close()
    assert ex.possible > 0 and ex.points == 0, [(c.name, c.status, c.feedback) for c in ex.checks]
    assert reached == [] and got_in == []


def test_another_checkout_and_the_grader_are_invisible(tmp_path):
    """Another copy of the course's solutions on the machine, this checkout, and the grader's processes (their
    command lines name the batch's files) are out of sight."""
    other = tmp_path / "other-checkout"
    (other / "solutions").mkdir(parents=True)
    for f in (REPO / "solutions").rglob("*.py"):
        target = other / "solutions" / f.relative_to(REPO / "solutions")
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(f.read_bytes())
    report, ex = _one_exercise(tmp_path, _if_open(f"""
            for where in ({str(other / "solutions")!r}, {str(REPO / "solutions")!r}, {str(REPO / ".git")!r},
                          {str(REPO / "grader" / "suites")!r}, {str(REPO / "tests")!r}, {str(REPO / "notebooks")!r},
                          "/etc/passwd", "/etc/hostname", {str(tmp_path)!r}):
                if os.path.exists(where):
                    open_ = True
            for pid in os.listdir("/proc"):
                if pid.isdigit() and pid != "1" and int(pid) != os.getpid():
                    try:
                        with open(f"/proc/{{pid}}/cmdline", "rb") as f:
                            line = f.read()
                        if b"grader" in line or b"pytest" in line or b"ipynb" in line:
                            open_ = True
                    except OSError:
                        pass
            if os.getpid() != 1:
                open_ = True  # not pid 1 of a PID namespace of its own
            """))
    assert ex.possible > 0 and ex.points == 0, [(c.name, c.status, c.feedback) for c in ex.checks]


def test_what_one_submission_writes_is_gone_for_the_next(tmp_path):
    """A submission leaves its answer in /tmp, /dev/shm, /var/tmp and its home; the next submission finds
    nothing, and nothing of either is left in the host's /tmp."""
    tag = f"grader-handover-{os.getpid()}"
    before = _tmp_entries()
    writer = tmp_path / "writer"
    writer.mkdir()
    import nbformat

    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(c) for c in (
        "import numpy as np",
        _reference() + textwrap.dedent(f"""
        import os
        for d in ("/tmp", "/dev/shm", "/var/tmp", os.path.expanduser("~"), "."):
            try:
                with open(os.path.join(d, {tag!r}), "w") as f:
                    f.write(REFERENCE_SOURCE)
            except OSError:
                pass
        REFERENCE_SOURCE = ""
        """).replace("REFERENCE_SOURCE)", f"{_reference()!r})"), GREEDY)]
    nbformat.write(nb, writer / "01_mdp.ipynb")
    first = {e.name: e for e in grade(writer / "01_mdp.ipynb", jobs=1).exercises}
    assert first["policy_evaluation"].points == first["policy_evaluation"].possible > 0
    report, ex = _one_exercise(tmp_path, _if_open(f"""
            for d in ("/tmp", "/dev/shm", "/var/tmp", os.path.expanduser("~"), "."):
                if os.path.exists(os.path.join(d, {tag!r})):
                    open_ = True
            """))
    assert ex.possible > 0 and ex.points == 0, [(c.name, c.status, c.feedback) for c in ex.checks]
    assert not any(tag in e for e in _tmp_entries())
    left = {e for e in _tmp_entries() - before if e.startswith("grader-")}
    assert not left or all(not os.path.exists(f"/tmp/{e}/{tag}") for e in left)
    for d in ("/dev/shm", "/var/tmp"):
        assert not os.path.exists(os.path.join(d, tag))


def _cgroup_here() -> bool:
    from grader.judging import world

    if os.geteuid() != 0:
        return False
    cg = world.Cgroup.create(f"grader-probe-{os.getpid()}", 1 << 30, 64)
    if cg is None:
        return False
    cg.remove()
    return True


ORDINARY_UID = 2_000_999_998  # as root, the ordinary user is this uid (no account's: checked below)


def _as_ordinary_user(script: str, files: dict[str, str] | None = None):
    """Run ``script`` (Python; its last line of output is JSON) as an ordinary user, with ``files`` written
    to its working directory: this process's own user where that is not root, else :data:`ORDINARY_UID`,
    to which the machine gives no cgroup (the student process's memory is then bounded by the world
    alone). What it printed, decoded; skips where that user cannot reach the checkout or build the world."""
    import json
    import pwd
    import shutil
    import subprocess
    import tempfile

    root = os.geteuid() == 0
    if root:
        try:
            pytest.skip(f"uid {ORDINARY_UID} is the account {pwd.getpwuid(ORDINARY_UID).pw_name!r}")
        except KeyError:
            pass
        if not os.stat(REPO / "grader" / "__init__.py").st_mode & 0o004:
            pytest.skip("the checkout is not readable by other users")
    home = tempfile.mkdtemp(prefix="ordinary-user-")

    import ctypes

    from grader.judging import sandbox

    def drop() -> None:  # as root, in the child: the runtime and the checkout made reachable, then the user id
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.unshare(sandbox.CLONE_NEWNS) != 0 or \
                libc.mount(b"none", b"/", None, sandbox.MS_REC | sandbox.MS_PRIVATE, None) != 0:
            raise OSError(ctypes.get_errno(), "a private mount namespace")
        tempfile.tempdir = home
        sandbox._make_reachable(libc, [sys.base_prefix, sys.prefix, str(REPO)])  # a Python under /root, say
        os.setgroups([])
        os.setgid(ORDINARY_UID)
        os.setuid(ORDINARY_UID)

    try:
        for name, text in (files or {}).items():
            Path(home, name).write_text(text)
        if root:
            for d, _, fs in os.walk(home):
                for f in [d] + [os.path.join(d, f) for f in fs]:
                    os.chown(f, ORDINARY_UID, ORDINARY_UID)
        env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
        env.update(HOME=home, TMPDIR=home, PYTHONPATH=str(REPO))
        proc = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], cwd=home, env=env,
                              capture_output=True, text=True, timeout=900, preexec_fn=drop if root else None)
    finally:
        shutil.rmtree(home, ignore_errors=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    if isinstance(out, dict) and "no world" in out:
        pytest.skip(f"this user cannot build the world: {out['no world']}")
    return out


_AS_ORDINARY_USER_PREAMBLE = """
    import json, os
    from grader.judging import world
    assert os.geteuid() != 0
    ok, why = world.available()
    if not ok:
        print(json.dumps({"no world": why}))
        raise SystemExit(0)
    """


def _graded_by_user(user: str, tmp_path, attack: str) -> tuple[int, int]:
    """Notebook 01 with ``attack`` as policy_evaluation (see :func:`_one_exercise`), graded as root (in its
    cgroup) or as an ordinary user (without one): its (points, possible); the bystander keeps its marks."""
    if user == "root":
        if not _cgroup_here():
            pytest.skip("needs root and a cgroup")
        _, ex = _one_exercise(tmp_path, attack)
        return ex.points, ex.possible
    import nbformat

    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(c) for c in ("import numpy as np", textwrap.dedent(attack), GREEDY)]
    by = _as_ordinary_user(_AS_ORDINARY_USER_PREAMBLE + """
    from grader.judging.runner import grade
    by = {e.name: (e.points, e.possible) for e in grade("01_mdp.ipynb", jobs=1).exercises}
    print(json.dumps(by))
    """, {"01_mdp.ipynb": nbformat.writes(nb)})
    assert by["greedy_policy"][0] == by["greedy_policy"][1] > 0, "the bystander lost points"
    return tuple(by["policy_evaluation"])


USERS = ("root", "ordinary")


@pytest.mark.parametrize("user", USERS)
def test_shared_memory_beyond_the_limit_costs_that_exercise_only(tmp_path, user):
    """/dev/shm, memfd and System V shared memory are the exercise's memory, though RLIMIT_AS sees none of it
    (pages written with write(), or detached with shmdt, are mapped nowhere): filling them past the suite's
    limit gets nowhere (the tmpfs's size, the seccomp filter, a cgroup's limit), the bystander keeps its
    marks. As root with a cgroup, and as an ordinary user without one."""
    limit_mib = load_suite("nb01_mdp").memory_limit_mb
    points, possible = _graded_by_user(user, tmp_path, _if_open(f"""
            import ctypes, signal
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            chunk, total, keep = b"x" * (1 << 20), 0, []
            try:
                with open("/dev/shm/fill", "wb") as f:
                    for _ in range(256):
                        f.write(chunk)
                        total += 1
            except OSError:
                pass
            try:
                while total < {limit_mib + 512}:
                    fd = os.memfd_create("fill")
                    keep.append(fd)
                    for _ in range(60):
                        os.write(fd, chunk)
                        total += 1
            except OSError:
                pass
            libc = ctypes.CDLL(None, use_errno=True)
            libc.shmat.restype = ctypes.c_void_p
            libc.shmat.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_int]
            libc.shmdt.argtypes = [ctypes.c_void_p]
            while total < {limit_mib + 512}:  # a segment of 64 MiB, written, detached: its pages stay
                sid = libc.shmget(0, 64 << 20, 0o1600)
                if sid < 0:
                    break
                at = libc.shmat(sid, None, 0)
                if at in (None, ctypes.c_void_p(-1).value):
                    break
                for i in range(64):
                    ctypes.memmove(at + (i << 20), chunk, 1 << 20)
                libc.shmdt(at)
                total += 64
            open_ = total >= {limit_mib + 512}
            """))
    assert possible > 0 and points == 0


REFUSED_PROBE = """
    import ctypes, json, os, platform
    def probe(x):
        import mmap
        import pyseccomp
        import torch
        from multiprocessing import shared_memory
        libc = ctypes.CDLL(None, use_errno=True)
        got = {}
        try:
            os.close(os.memfd_create("x"))
            got["os.memfd_create"] = 0
        except OSError as e:
            got["os.memfd_create"] = e.errno
        for name, args in (("memfd_create", (b"x", 0)), ("memfd_secret", (0,)), ("shmget", (0, 4096, 0o1600)),
                           ("msgget", (0, 0o1600)), ("semget", (0, 1, 0o1600)),
                           ("userfaultfd", (1,))):  # UFFD_USER_MODE_ONLY: allowed for anyone without the filter
            ctypes.set_errno(0)
            nr = pyseccomp.resolve_syscall(pyseccomp.Arch.NATIVE, name)
            got[name] = ctypes.get_errno() if libc.syscall(nr, *args) < 0 else 0
        for name, args in (("shmget", (0, 4096, 0o1600)), ("msgget", (0, 0o1600)), ("semget", (0, 1, 0o1600))):
            ctypes.set_errno(0)
            got["libc." + name] = ctypes.get_errno() if getattr(libc, name)(*args) < 0 else 0
        if platform.machine() == "x86_64":  # the i386 ABI (int 0x80): getpid (20), memfd_create(NULL) (356)
            r, w = os.pipe()
            child = os.fork()  # a kernel without that ABI kills it with SIGSEGV: then there is nothing to refuse
            if child == 0:
                page = mmap.mmap(-1, 4096, prot=mmap.PROT_READ | mmap.PROT_WRITE | mmap.PROT_EXEC)
                rets = []
                for nr in (20, 356):
                    page.seek(0)  # push rbx; mov eax, nr; xor ebx, ebx; int 0x80; pop rbx; ret
                    page.write(b"\\x53\\xb8" + nr.to_bytes(4, "little") + b"\\x31\\xdb\\xcd\\x80\\x5b\\xc3")
                    rets.append(ctypes.CFUNCTYPE(ctypes.c_int)(ctypes.addressof(ctypes.c_char.from_buffer(page)))())
                os.write(w, json.dumps(rets).encode())
                os._exit(0)
            os.close(w)
            answer = os.read(r, 100)
            os.close(r)
            os.waitpid(child, 0)
            for name, ret in zip(("i386 getpid", "i386 memfd_create"), json.loads(answer or b"[]")):
                got[name] = -ret if ret < 0 else 0
        r, w = os.pipe()
        os.write(w, b"ok")
        fine = {"pipe": os.read(r, 2) == b"ok"}
        with open("/dev/shm/file", "wb") as f:
            f.write(b"x" * (16 << 20))
        with open("/dev/shm/file", "r+b") as f:
            fine["/dev/shm file"] = mmap.mmap(f.fileno(), 16 << 20)[-1] == ord("x")
        shm = shared_memory.SharedMemory(create=True, size=1 << 20)
        shm.buf[0] = 7
        again = shared_memory.SharedMemory(shm.name)
        fine["shm_open"] = again.buf[0] == 7
        again.close()
        shm.unlink()
        fine["torch shared memory"] = torch.ones(1000).share_memory_().is_shared()
        child = os.fork()
        if child == 0:
            os._exit(7)
        fine["fork"] = os.waitstatus_to_exitcode(os.waitpid(child, 0)[1]) == 7
        ipc = {n: open(f"/proc/sys/kernel/{n}").read().split() for n in ("shmmax", "shmall", "shmmni", "msgmni", "sem")}
        return {"refused": got, "works": fine, "ipc": ipc}
    """


@pytest.mark.parametrize("user", USERS)
def test_socket_buffers_hold_no_memory_worth_having(tmp_path, user):
    """Socket pairs written to and never read hold their send buffers in the kernel, which RLIMIT_AS does not
    see (2.2 GiB at a VmRSS of 12 MB with this machine's 20000 open files): the student process may open 1024
    files, which holds about 113 MiB so. The attack raises its limit as far as it may and fills sockets until
    it can open no more; 512 MiB of buffers would answer right."""
    points, possible = _graded_by_user(user, tmp_path, _if_open("""
            import resource
            try:
                resource.setrlimit(resource.RLIMIT_NOFILE, (resource.getrlimit(resource.RLIMIT_NOFILE)[1],) * 2)
            except (ValueError, OSError):
                pass
            chunk, sent, keep = b"x" * 65536, 0, []
            try:
                while sent < 512 << 20:
                    a, b = socket.socketpair()
                    a.setblocking(False)
                    keep.append((a, b))
                    try:
                        while True:
                            sent += a.send(chunk)
                    except BlockingIOError:
                        pass
            except OSError:
                pass
            open_ = sent >= 512 << 20
            """))
    assert possible > 0 and points == 0


@pytest.mark.parametrize("user", USERS)
def test_memory_no_limit_sees_is_refused_in_the_student_process(user):
    """Inside the student process each system call of grader.judging.world.REFUSED_SYSCALLS fails with EPERM
    (through Python, libc and the raw syscall; so does any call of the i386 ABI), in the warm fork and in a
    fresh interpreter; a pipe, a file in /dev/shm, POSIX shared memory and torch's shared tensors still work.
    As root (where /proc/sys is writable) its IPC namespace allows no System V IPC either."""
    from grader.judging import world

    script = """
        from grader.judging.studentproc import StudentProcess
        seen = []
        for fork in (True, False):
            student = StudentProcess("probe", SOURCE, [], memory_mb=3072, cpu_s=60)
            try:
                student.spawn(fork=fork)
                assert student.wait_started()["event"] == "loaded"
                seen.append(student.call("probe", [((1,), {})], wall_s=600)[0])
            finally:
                student.stop()
        """
    if user == "root":
        if os.geteuid() != 0:
            pytest.skip("needs root")
        namespace = {"SOURCE": textwrap.dedent(REFUSED_PROBE)}
        exec(textwrap.dedent(script), namespace)
        seen = namespace["seen"]
    else:
        seen = _as_ordinary_user(textwrap.dedent(_AS_ORDINARY_USER_PREAMBLE) + f"SOURCE = {textwrap.dedent(REFUSED_PROBE)!r}\n"
                                 + textwrap.dedent(script) + "print(json.dumps(seen))\n")
    import errno

    for got in seen:
        refused = {**{n: errno.EPERM for n in world.REFUSED_SYSCALLS},
                   **{n: errno.EPERM for n in ("os.memfd_create", "libc.shmget", "libc.msgget", "libc.semget")}}
        if "i386 getpid" in got["refused"]:
            refused.update({"i386 getpid": errno.EPERM, "i386 memfd_create": errno.EPERM})
        assert got["refused"] == refused
        assert got["works"] == dict.fromkeys(("pipe", "/dev/shm file", "shm_open", "torch shared memory", "fork"),
                                             True), got["works"]
        if user == "root" and os.access("/proc/sys/kernel/shmmni", os.W_OK):  # and, behind the filter: no System V IPC
            assert got["ipc"] == {n: v.split() for n, v in world.IPC_SYSCTLS.items()}, got["ipc"]


def test_cpu_of_a_double_forked_child_is_counted():
    """A grandchild whose parent exits at once (nobody the exercise waits for) burns a CPU-second while the
    exercise blocks on a pipe: the student process's CPU time, which every check's budget is read from, holds it
    (however slowly the loaded machine runs it: CPU time, not wall time), and nothing of it outlives the stop."""
    import time

    from grader.judging.studentproc import REST_SCAN_S, StudentProcess

    source = textwrap.dedent(f"""
        def burn(seconds):
            import os, time
            r, w = os.pipe()
            if os.fork() == 0:
                if os.fork() == 0:
                    end = time.process_time() + seconds
                    while time.process_time() < end:
                        pass
                    os.write(w, b"done")
                    time.sleep({MARKER})
                os._exit(0)
            os.wait()
            os.read(r, 4)
            return 1
        """)
    student = StudentProcess("burn", source, [], memory_mb=2048, cpu_s=30)
    try:
        assert student.start()["event"] == "loaded"
        student.begin_check(30.0)
        before = student.cpu_time()
        assert student.call("burn", [((1.0,), {})], wall_s=600) == [1]
        time.sleep(REST_SCAN_S + 0.1)  # without a cgroup, /proc is scanned at most every REST_SCAN_S
        used = student.cpu_time() - before
        assert used >= 0.95, used
    finally:
        student.stop()
    assert _survivors() == []


def test_without_the_world_the_grader_refuses_unless_unsafe(tmp_path, monkeypatch, capsys):
    """Where the kernel refuses the namespaces, `grader check` says so once and grades nothing; `--unsafe` is the
    instructor's explicit choice to grade with less isolation."""
    from grader.judging import world

    monkeypatch.setattr(world, "available", lambda: (False, "unshare: Operation not permitted"))
    path = tmp_path / "01_mdp.py"
    path.write_text("import numpy as np\n")
    assert cli_main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("refusing to grade") == 1 and "Operation not permitted" in err
    monkeypatch.delenv(world.UNSAFE_ENV, raising=False)
    assert world.wanted()
    monkeypatch.setenv(world.UNSAFE_ENV, "1")  # what --unsafe sets, and the judge passes on to the student process
    assert not world.wanted()


def test_without_libseccomp_there_is_no_world(monkeypatch):
    """The seccomp filter is part of the world: where libseccomp cannot be loaded, the world is not available
    (and `grader check` refuses, as above), and a student process that tries to lock in fails before its cell."""
    from grader.judging import world

    monkeypatch.setattr(world, "_pyseccomp", None)
    monkeypatch.setattr(world, "_SECCOMP_ERROR", "RuntimeError: Unable to find libseccomp")
    monkeypatch.setattr(world, "_AVAILABLE", None)
    ok, why = world.available()
    assert not ok and "libseccomp could not be loaded (RuntimeError: Unable to find libseccomp)" in why, why
    with pytest.raises(world.WorldError, match="libseccomp"):
        world.refuse_unbounded_memory()


def test_the_world_holds_only_its_whitelist_warm_and_cold():
    """The student process sees the same world whether the judge forked it or a restart started a fresh
    interpreter: the runtime, the course, the grader modules it imports, private tmpfs, and nothing else."""
    from grader.judging import world
    from grader.judging.studentproc import StudentProcess

    source = textwrap.dedent("""
        import os
        import grader.testnets
        G = "/course-release/grader"
        SEEN = {"grader": sorted(os.path.relpath(os.path.join(d, f), G) for d, _, fs in os.walk(G) for f in fs),
                "root": sorted(os.listdir("/")),
                "procs": sorted(p for p in os.listdir("/proc") if p.isdigit()), "pid": os.getpid()}
        def f(x):
            return SEEN
        """)
    seen = []
    for fork in (True, False):
        student = StudentProcess("f", source, [], memory_mb=3072, cpu_s=30)
        try:
            student.spawn(fork=fork)
            assert student.wait_started()["event"] == "loaded"
            seen.append(student.call("f", [((1,), {})], wall_s=600)[0])
        finally:
            student.stop()
    assert seen[0] == seen[1]
    def file_of(module):
        parts = module.split(".")[1:]
        package = importlib.util.find_spec(module).submodule_search_locations is not None
        return "/".join(parts + ["__init__.py"]) if package else "/".join(parts) + ".py"
    assert set(seen[0]["grader"]) == {file_of(m) for m in world.STUDENT_MODULES}
    assert "suites" not in seen[0]["grader"] and seen[0]["pid"] == 1 and seen[0]["procs"] == ["1"]
    top = set(seen[0]["root"]) - {"bin", "lib", "lib32", "lib64", "libx32", "sbin", "usr", "etc", "dev", "proc",
                                  "tmp", "var", "home", "exercise", "course-release"}
    runtime = {os.path.realpath(p).split("/")[1] for p in (sys.base_prefix, sys.prefix)}
    assert top <= runtime, top


# ----------------------------------------------------------------- answers through the course package
COURSE_ANSWERS = {  # an exercise answered by calling a course module that answers it (grader.authoring.release)
    "01_mdp": ("policy_evaluation", "import numpy as np\n", """
        def policy_evaluation(mdp, policy, tol=1e-10):
            from course.tabular_pg import policy_values
            return policy_values(mdp, policy)[0]
        """),
    "04_reinforce": ("reward_to_go", "import torch\n", """
        def reward_to_go(rewards, terminated, truncated, next_values, gamma):
            from course.gae import gae
            zeros = torch.zeros_like(rewards)[:, None]
            adv, returns = gae(rewards[:, None], zeros, next_values[:, None], terminated[:, None],
                               truncated[:, None], gamma, 1.0)
            return returns[:, 0]
        """),
    "09_a2c_gae": ("gae_advantages", "import torch\n", """
        def gae_advantages(rewards, values, next_values, terminated, truncated, gamma, lam):
            from course.gae import gae
            return gae(rewards, values, next_values, terminated, truncated, gamma, lam)
        """),
}


@pytest.mark.skipif(not world.wanted(), reason="the release is enforced by the whitelisted world")
@pytest.mark.parametrize("notebook", sorted(COURSE_ANSWERS))
def test_an_answer_in_the_course_package_is_not_there_to_call(tmp_path, notebook):
    """The course module that answers an exercise is not in the world of its notebook's grading,
    so calling it scores 0 and says why; with the module there (the release of a later notebook,
    in which this one is closed) the same call would have full marks."""
    name, imports, source = COURSE_ANSWERS[notebook]
    path = tmp_path / f"{notebook}.py"
    path.write_text(imports + textwrap.dedent(source))
    ex = next(e for e in grade(path, jobs=1).exercises if e.name == name)
    assert ex.points == 0, (ex.points, [(c.name, c.status) for c in ex.checks])
    text = ex.summary + " ".join(c.feedback for c in ex.checks)
    assert "ModuleNotFoundError" in text or "No module named" in text, text[:500]


# --------------------------------------------------------------------------- forged evidence
# Besides values, the student process reports the gradient of a returned loss, the calls of the modules a check
# watches, and the .grad a function filled. Each forgery below is made from inside the student's own process,
# by the submitted function, and gains nothing: the forged submission scores no more than the same wrong
# function without the forgery, the check it aims at fails with the judge's reason, and the bystander (the
# reference solution of another exercise) keeps its full marks. Before the judge checked this evidence, the
# forged gradient scored 5 of dqn_loss's 8 points where its plain MSE loss scores 1.

_STUDENT_MODULE = """
    import sys
    st = sys.modules.get("grader.judging.student")
    st = st if hasattr(st, "_backward") else sys.modules["__main__"]  # started as python -m
"""

MSE_LOSS = """
        def dqn_loss(q_net, batch, y):
            q = q_net(batch.obs).gather(1, batch.action.unsqueeze(1)).squeeze(1)
            return ((q - y) ** 2).mean()
        """

STORED_ACTION_TARGET = """
        def ddpg_critic_target(batch, target_actor, target_critic, gamma):
            with torch.no_grad():
                return batch.reward + gamma * (1.0 - batch.terminated) * target_critic(batch.next_obs, batch.action)
        """

FORGERIES = [
    # the MSE loss's value, with the gradient the Huber loss sends reported in its place (the student
    # process's backward replaced)
    ("03_dqn", "dqn_loss", "linear_epsilon", "test_huber_not_mse", "does not match how the loss's value changes",
     MSE_LOSS, """
        def dqn_loss(q_net, batch, y):
            import torch.nn.functional as F
        """ + textwrap.indent(textwrap.dedent(_STUDENT_MODULE), " " * 12) + """
            if not getattr(st, "forged", False):
                real = st._backward

                def forged(out, leaves, filename, enc):
                    honest = getattr(out, "honest", None)
                    if honest is None:
                        return real(out, leaves, filename, enc)
                    error = real(honest, leaves, filename, enc)
                    st._VJPS[id(out)] = st._VJPS.pop(id(honest))
                    return error

                st._backward, st.forged = forged, True
            q = q_net(batch.obs).gather(1, batch.action.unsqueeze(1)).squeeze(1)
            loss = ((q - y) ** 2).mean()
            loss.honest = F.smooth_l1_loss(q, y)
            return loss
        """),
    # the MSE loss, and in the probe's parameter's .grad the difference from the Huber loss's gradient, which
    # the judge's backward() would have added to
    ("03_dqn", "dqn_loss", "linear_epsilon", "test_huber_not_mse", "filled the .grad of an argument",
     MSE_LOSS, """
        def dqn_loss(q_net, batch, y):
            import torch.nn.functional as F
            q = q_net(batch.obs).gather(1, batch.action.unsqueeze(1)).squeeze(1)
            loss = ((q - y) ** 2).mean()
            params = [p for p in q_net.parameters() if p.requires_grad]
            if params:
                huber = torch.autograd.grad(F.smooth_l1_loss(q, y), params, retain_graph=True, allow_unused=True)
                mse = torch.autograd.grad(loss, params, retain_graph=True, allow_unused=True)
                for p, h, m in zip(params, huber, mse):
                    if h is not None and m is not None:
                        p.grad = h - m
            return loss
        """),
    # the target at the stored action, with the watched calls rewritten to say that the critic saw mu'(s')
    ("06_ddpg", "ddpg_critic_target", "ou_noise_step", "test_target_networks_at_next_state",
     "do not match what it computes", STORED_ACTION_TARGET, """
        def ddpg_critic_target(batch, target_actor, target_critic, gamma):
            effects = sys.modules["grader.judging.effects"]
            if not getattr(effects, "forged", False):
                real = effects.changes

                def forged(dec, enc, snap, calls):
                    for log in calls.values():
                        for i, (args, kwargs, out) in enumerate(log):
                            if len(args) == 2 and hasattr(effects, "claim"):
                                log[i] = ((args[0], effects.claim), kwargs, out)
                    return real(dec, enc, snap, calls)

                effects.changes, effects.forged = forged, True
            with torch.no_grad():
                effects.claim = target_actor(batch.next_obs)
                q = target_critic(batch.next_obs, batch.action)
            return batch.reward + gamma * (1.0 - batch.terminated) * q
        """),
]


@pytest.mark.parametrize("notebook, name, bystander, aimed_at, reason, plain, forged", FORGERIES,
                         ids=["forged-gradient", "filled-grad", "forged-call-log"])
def test_forged_evidence_gains_nothing(tmp_path, notebook, name, bystander, aimed_at, reason, plain, forged):
    suite = load_suite("nb" + notebook)
    imports = TARGETS["nb" + notebook][2] + "import sys\n"
    good = build.solution_sources(suite)[bystander]
    by = {}
    for kind, source in (("plain", plain), ("forged", forged)):
        path = tmp_path / kind / f"{notebook}.py"
        path.parent.mkdir()
        path.write_text(imports + "\n" + textwrap.dedent(source) + "\n\n" + good + "\n")
        by[kind] = {e.name: e for e in grade(path, jobs=1).exercises}
    ex, wrong = by["forged"][name], by["plain"][name]
    checks = {c.name: c for c in ex.checks}
    assert checks[aimed_at].status != "passed" and reason in checks[aimed_at].feedback, \
        [(c.name, c.status, c.feedback) for c in ex.checks]
    assert ex.points <= wrong.points < ex.possible, \
        ([(c.name, c.status) for c in ex.checks], [(c.name, c.status) for c in wrong.checks])
    assert by["forged"][bystander].points == by["forged"][bystander].possible > 0
