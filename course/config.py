"""One switch for the whole course: fast mode.

``COURSE_FAST=1`` shrinks training budgets and seed counts so that CI can
execute every notebook in minutes. Notebooks ask for their budgets through
:func:`budget`, so the full and the fast value sit side by side where they are
used, and the switch is read at call time (tests can flip it).
"""

from __future__ import annotations

import os
from typing import TypeVar

T = TypeVar("T")

FAST_ENV_VAR = "COURSE_FAST"


def fast_mode() -> bool:
    """True when ``COURSE_FAST`` is set to anything but ``""``, ``0`` or ``false``."""
    return os.environ.get(FAST_ENV_VAR, "").strip().lower() not in ("", "0", "false", "no")


def budget(full: T, fast: T) -> T:
    """Return ``fast`` in fast mode and ``full`` otherwise.

    >>> n_seeds = budget(full=20, fast=3)
    """
    return fast if fast_mode() else full
