"""Fixtures shared by every suite.

``submission`` gives the functions under test: the student's (in the judge, called in the
student process through :mod:`grader.judging.studentproc`; in the notebook, the kernel's own) or, when an
instructor runs ``pytest grader/suites/nb01_mdp`` directly, the reference solutions -- which
must pass every check. ``reference`` is the solutions module; only hidden checks may use it,
because the student bundle ships without solutions.
"""

from __future__ import annotations

import importlib
from types import ModuleType

import pytest

from grader.judging.pytest_plugin import REFERENCE_KEY, SUBMISSION_KEY, NamespaceFunctions


def _suite_key(request: pytest.FixtureRequest) -> str:
    return request.path.parent.name


@pytest.fixture
def reference(request: pytest.FixtureRequest) -> ModuleType:
    loaded = request.config.stash.get(REFERENCE_KEY, None)
    return loaded if loaded is not None else importlib.import_module(f"solutions.{_suite_key(request)}")


@pytest.fixture
def submission(request: pytest.FixtureRequest):
    functions = request.config.stash.get(SUBMISSION_KEY, None)
    if functions is None:
        functions = NamespaceFunctions(vars(importlib.import_module(f"solutions.{_suite_key(request)}")))
    return functions
