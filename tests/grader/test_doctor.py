"""``grader doctor`` says what differs from the course's set-up and what to do; ``check()``
points to it when a failure smells of a version clash."""

import json

import pytest

from grader import doctor
from grader.cli import main

RECORDED = doctor.recorded()


def test_this_machine_matches_the_recorded_set_up(capsys):
    assert set(RECORDED["rollouts"]) == set(doctor.ENVS)
    assert main(["doctor"]) == 0, capsys.readouterr().out
    out = capsys.readouterr().out
    assert "everything matches" in out and "HalfCheetah-v5 rollout matches" in out and "renders offscreen" in out


def test_the_fingerprint_is_a_fixed_seed_rollout():
    again = doctor.rollout_fingerprint("Pendulum-v1")
    assert again == doctor.rollout_fingerprint("Pendulum-v1") == RECORDED["rollouts"]["Pendulum-v1"]
    assert doctor.rollout_fingerprint("Pendulum-v1", steps=99) != again  # it covers every step


def test_another_version_is_named_with_what_to_do():
    installed = {**doctor.installed_versions(), "numpy": "2.3.1", "torch": "2.13.0+cu121"}
    bad = {f.what: f for f in doctor.version_findings(installed=installed) if not f.ok}
    assert set(bad) == {"numpy", "torch"}
    assert "numpy 2.3.1 is installed; the course pins 2.4.6" in bad["numpy"].detail
    assert "CUDA build" in bad["torch"].detail
    assert "./dev setup" in bad["numpy"].fix


def test_a_rollout_mismatch_says_whether_versions_or_floating_point_differ():
    versions_moved = {**RECORDED, "recorded_with": {**RECORDED["recorded_with"], "gymnasium": "1.3.0"}}
    findings = doctor.rollout_findings(fingerprint=lambda env_id: "0" * 16, reference=versions_moved)
    assert not any(f.ok for f in findings) and len(findings) == 3
    assert "gymnasium 1.3.0 -> 1.4.0" in findings[0].detail and "./dev setup" in findings[0].fix
    same_versions = {**RECORDED, "recorded_with": doctor.installed_versions()}
    (f,) = doctor.rollout_findings(fingerprint=lambda env_id: "0" * 16,
                                   reference={**same_versions, "rollouts": {"CartPole-v1": "1" * 16}})
    assert "floating point differs on this CPU" in f.detail and "nothing to install" in f.fix
    text = doctor.format_findings(findings)
    assert text.count("DIFF") == 3 and "3 differences" in text and "-> " in text


def test_notebooks_that_import_what_course_lacks(tmp_path):
    nb = {"cells": [{"cell_type": "code", "metadata": {}, "source": [
        "%matplotlib inline\n", "from course.envs import make_env, make_vector_env_v2\n", "import course.nope\n"]}]}
    (tmp_path / "01_x.ipynb").write_text(json.dumps(nb))
    (f,) = doctor.course_findings(tmp_path)
    assert not f.ok and "course.envs.make_vector_env_v2" in f.detail and "course.nope" in f.detail
    assert "different versions" in f.fix
    assert doctor.course_findings()[0].ok  # the real notebooks against the real package


@pytest.mark.parametrize("detail, clash", [
    ("AttributeError: module 'numpy' has no attribute 'float_' (line 3 of your code)", True),
    ("ImportError: cannot import name 'TimeLimit' from 'gymnasium.wrappers' (/x/y.py)", True),
    ("ModuleNotFoundError: No module named 'gym'", True),
    ("AttributeError: `np.float_` was removed in the NumPy 2.0 release. Use `np.float64` instead.", True),
    ("AttributeError: 'numpy.ndarray' object has no attribute 'push'", False),
    ("TypeError: unsupported operand type(s) for +: 'int' and 'NoneType'", False),
])
def test_what_smells_of_a_version_clash(detail, clash):
    assert doctor.smells_like_version_clash(detail) is clash


def test_check_in_the_notebook_points_to_the_doctor_on_a_clash_only(monkeypatch):
    from grader import check

    def clash(mdp, V):
        import numpy as np
        return np.float_(0)  # removed in NumPy 2

    def wrong(mdp, V):
        return 0

    assert "grader doctor" in repr(check("greedy_policy", {"greedy_policy": clash}))
    assert "grader doctor" not in repr(check("greedy_policy", {"greedy_policy": wrong}))
    monkeypatch.setattr(doctor, "installed_versions", lambda: {**RECORDED["recorded_with"], "gymnasium": "0.29.1"})
    text = repr(check("greedy_policy", {"greedy_policy": wrong}))
    assert "gymnasium 0.29.1 is installed; the course pins 1.4.0" in text and "grader doctor" in text


def test_the_course_set_up_passes_in_a_fresh_interpreter():
    """Where nothing has imported course's submodules yet (`from course import tabular_pg` names one),
    the doctor's course check must pass on the course's own checkout, and the whole doctor exit 0."""
    import subprocess
    import sys

    code = ("from grader import doctor; fs = doctor.course_findings(); "
            "assert all(f.ok for f in fs), [f.detail for f in fs]")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=doctor.REPO_ROOT, timeout=120)
    assert subprocess.run([sys.executable, "-m", "grader.cli", "doctor"], cwd=doctor.REPO_ROOT, timeout=300,
                          capture_output=True).returncode == 0
