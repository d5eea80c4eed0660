"""Finding exercises in a submission without executing it."""

import json

import pytest

from grader.judging.extract import Status, SubmissionError, read_submission

EXERCISES = ("f", "g")


def _nb(tmp_path, cells, name="01_mdp.ipynb"):
    nb = {"nbformat": 4, "nbformat_minor": 5, "metadata": {"course": {"notebook": "01_mdp"}},
          "cells": [{"cell_type": c[0], "source": c[1], "metadata": c[2] if len(c) > 2 else {}, "outputs": []}
                    for c in cells]}
    path = tmp_path / name
    path.write_text(json.dumps(nb))
    return path


def test_stub_found_and_recognised(tmp_path):
    path = _nb(tmp_path, [("code", 'def f(x):\n    """Doc."""\n    raise NotImplementedError\n')])
    sub = read_submission(path, EXERCISES)
    assert sub.exercises["f"].status is Status.NOT_IMPLEMENTED
    assert sub.exercises["g"].status is Status.MISSING
    assert sub.notebook == "01_mdp"


def test_only_definitions_of_the_cell_are_kept(tmp_path):
    path = _nb(tmp_path, [
        ("code", "import numpy as np\nfrom math import pi\ntrain_for_an_hour()\n"),
        ("markdown", "def g(): not code"),
        ("code", "EPS = 1e-3\n\ndef helper(x):\n    return x\n\ndef f(x):\n    return helper(x)\n\nprint(f(2))\nQ = train(f)\n"),
    ])
    sub = read_submission(path, EXERCISES)
    f = sub.exercises["f"]
    assert f.status is Status.FOUND and f.where == "cell 3"
    assert "EPS = 1e-3" in f.source and "def helper" in f.source
    assert "print(" not in f.source and "train(" not in f.source
    assert sub.imports == ["import numpy as np", "from math import pi"]
    assert sub.exercises["g"].status is Status.MISSING


def test_syntax_error_is_local_to_its_cell(tmp_path):
    path = _nb(tmp_path, [("code", "def f(x):\n    return (x\n"), ("code", "def g(y):\n    return y\n")])
    sub = read_submission(path, EXERCISES)
    assert sub.exercises["f"].status is Status.SYNTAX_ERROR and "line 2" in sub.exercises["f"].error
    assert sub.exercises["g"].status is Status.FOUND


def test_syntax_error_in_a_tagged_cell_without_def(tmp_path):
    path = _nb(tmp_path, [("code", "de f(x):\n  pass", {"course": {"exercise": "f"}})])
    assert read_submission(path, EXERCISES).exercises["f"].status is Status.SYNTAX_ERROR


def test_magics_do_not_break_parsing_and_last_definition_wins(tmp_path):
    path = _nb(tmp_path, [("code", "%matplotlib inline\ndef f(x):\n    return 1\n"),
                          ("code", "!ls\ndef f(x):\n    return 2\n")])
    f = read_submission(path, EXERCISES).exercises["f"]
    assert f.where == "cell 2" and "return 2" in f.source


def test_python_file_with_a_syntax_error_elsewhere(tmp_path):
    path = tmp_path / "01_mdp.py"
    path.write_text("import numpy as np\n\ndef f(x):\n    return np.abs(x)\n\ndef g(y):\n    return (y\n\nZ = 1\n")
    sub = read_submission(path, EXERCISES)
    assert sub.exercises["f"].status is Status.FOUND
    assert sub.exercises["g"].status is Status.SYNTAX_ERROR
    assert "import numpy as np" in sub.imports


@pytest.mark.parametrize("content, message", [
    ("{not json", "not valid notebook JSON"),
    ('{"cells": 3}', "not a Jupyter notebook"),
    ("[1, 2]", "not a Jupyter notebook"),
])
def test_unreadable_notebooks(tmp_path, content, message):
    path = tmp_path / "01_mdp.ipynb"
    path.write_text(content)
    with pytest.raises(SubmissionError, match=message):
        read_submission(path, EXERCISES)


def test_binary_file(tmp_path):
    path = tmp_path / "01_mdp.py"
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(SubmissionError, match="UTF-8"):
        read_submission(path, EXERCISES)
