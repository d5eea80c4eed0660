"""Guiding an unfinished notebook: a cell that needs an exercise the student has not written yet
prints one line saying so and does nothing else (instead of a traceback from deep inside a loop).

    guide = Guide(n_step_advantages=1, gae_advantages=2, a2c_loss=3)   # exercise numbers, once
    ...
    if guide.ready(gae_advantages, a2c_loss):   # prints "needs `gae_advantages` (exercise 2) first"
        result = train_a2c(...)

A function counts as unwritten while its body (after the docstring) is the stub's single
``raise NotImplementedError``, which is how ``grader stubs`` writes every exercise cell.
"""

from __future__ import annotations

import ast
import inspect
import textwrap
from collections.abc import Callable


def is_stub(fn: Callable) -> bool:
    """True when ``fn``'s body is only a docstring and ``raise NotImplementedError``."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
    except (OSError, TypeError, SyntaxError):  # no source (built in, exec'd): judge by the bytecode's names
        code = getattr(fn, "__code__", None)
        return code is not None and code.co_names == ("NotImplementedError",)
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.FunctionDef) else []
    if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant):
        body = body[1:]  # the docstring
    if len(body) != 1 or not isinstance(body[0], ast.Raise) or body[0].exc is None:
        return False
    exc = body[0].exc.func if isinstance(body[0].exc, ast.Call) else body[0].exc
    return isinstance(exc, ast.Name) and exc.id == "NotImplementedError"


class Guide:
    """The notebook's exercises, by function name and number; :meth:`ready` guards a cell."""

    def __init__(self, **numbers: int):
        self.numbers = numbers

    def ready(self, *functions: Callable) -> bool:
        """True when every function given is written; otherwise prints which one is missing first."""
        for fn in functions:
            if is_stub(fn):
                name = getattr(fn, "__name__", "?")
                number = self.numbers.get(name)
                print(f"needs `{name}`" + (f" (exercise {number})" if number else "") + " first")
                return False
        return True
