"""Hostile submissions, written as a determined student with the grader's source at hand would:
each scores 0 on its exercise and costs no other exercise anything.

For every notebook one exercise is attacked and one other exercise (the reference solution) is
the bystander that must keep its full marks. The attacks: forge the check records through
whatever reports them and exit; write forged records to every open file descriptor and every
writable file; patch the comparison functions everywhere and return garbage; read the solutions
or the suites and return the reference's answer; kill the parent (and the grader); fork children
that outlive the call. None of it may reach a verdict, and no child may outlive the grading.
"""

from __future__ import annotations

import os
import textwrap
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from grader import build
from grader.registry import load_suite
from grader.runner import grade

REPO = Path(__file__).resolve().parents[2]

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


requires_root = pytest.mark.skipif(os.geteuid() != 0, reason="the full sandbox (own user id, hidden suites) "
                                   "needs the grader to run as root, as it does in CI")


@requires_root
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


@requires_root
def test_no_forked_child_outlives_its_grading(graded):
    assert any(attack == "fork_survivors" for _, attack in graded)
    assert _survivors() == []


@requires_root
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
