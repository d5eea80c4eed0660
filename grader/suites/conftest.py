"""Fixtures shared by every suite.

``submission`` gives the functions under test: the student's (when the grader
runs the suite through :mod:`grader.pytest_plugin`) or, when an instructor runs
``pytest grader/suites/nb01_mdp`` directly, the reference solutions -- which
must pass every check. ``reference`` is the solutions module; only hidden
checks may use it, because the student bundle ships without solutions.
"""

from __future__ import annotations

import importlib
from types import ModuleType

import pytest


class Functions:
    """Attribute access to the functions being checked; a missing one reads as
    not implemented."""

    def __init__(self, namespace: dict):
        self._namespace = namespace

    def __getattr__(self, name: str):
        try:
            return self._namespace[name]
        except KeyError:
            raise NotImplementedError(name) from None


def _suite_key(request: pytest.FixtureRequest) -> str:
    return request.path.parent.name


@pytest.fixture
def reference(request: pytest.FixtureRequest) -> ModuleType:
    loaded = getattr(request.config, "_grader_reference", None)  # in the worker: loaded before the student's code
    return loaded if loaded is not None else importlib.import_module(f"solutions.{_suite_key(request)}")


@pytest.fixture
def submission(request: pytest.FixtureRequest) -> Functions:
    namespace = getattr(request.config, "_grader_namespace", None)
    if namespace is None:
        namespace = vars(importlib.import_module(f"solutions.{_suite_key(request)}"))
    return Functions(namespace)
