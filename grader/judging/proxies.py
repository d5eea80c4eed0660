"""What the checks hold: ``submission.<name>``, the student's functions as seen from the judge.

:class:`Functions` is the ``submission`` fixture of a check in the judge; each attribute is a
:class:`RemoteFunction`, which calls the student's function in the student process
(:class:`grader.judging.studentproc.StudentProcess`), logs the call for the check's feedback
(:func:`show`: short, student-readable, no memory addresses) and notes the arguments that the call
changed in place, so that a check can refuse a function that rewrote what it may not
(:meth:`Functions.forbidden_changes`).
"""

from __future__ import annotations

import numpy as np

from grader.judging import evidence
from grader.judging.protocol import EvidenceError, StudentError
from grader.judging.studentproc import StudentProcess
from grader.judging.wire import torch_if_loaded


def show(value, limit: int = 60) -> str:
    """A short, student-readable rendering of a value (no memory addresses)."""
    torch = torch_if_loaded()
    if isinstance(value, torch.nn.Module):
        text = type(value).__name__
    elif isinstance(value, torch.Tensor):
        text = f"tensor{list(value.shape)}" if value.numel() > 6 else f"tensor({value.detach().tolist()})"
    elif isinstance(value, np.ndarray):
        text = f"array{list(value.shape)}" if value.size > 6 else f"array({value.tolist()})"
    elif isinstance(value, np.random.Generator):
        text = "rng"
    elif isinstance(value, tuple) and hasattr(value, "_fields"):
        text = type(value).__name__ + "(...)"
    elif isinstance(value, (float, np.floating)):
        text = f"{float(value):.6g}"
    elif isinstance(value, (int, bool, str, type(None))):
        text = repr(value)
    elif isinstance(value, (list, tuple)):
        text = "[" + ", ".join(show(v, 20) for v in value[:4]) + (", ..." if len(value) > 4 else "") + "]"
    else:
        text = type(value).__name__
    return text if len(text) <= limit else text[:limit] + "..."


class RemoteFunction:
    def __init__(self, student: StudentProcess, name: str, functions: "Functions"):
        self.student, self.name, self.functions = student, name, functions

    def __call__(self, *args, **kwargs):
        return self.map([args], [kwargs])[0]

    def map(self, arg_tuples, kwarg_dicts=None) -> list:
        """The answers of one call per argument tuple, made in order in one round trip (see
        :func:`grader.checks.calls`)."""
        arg_tuples = [tuple(a) for a in arg_tuples]
        kwarg_dicts = [{} for _ in arg_tuples] if kwarg_dicts is None else list(kwarg_dicts)
        if not arg_tuples:
            return []
        log = self.functions._log
        args, kwargs = arg_tuples[-1], kwarg_dicts[-1]
        call = f"{self.name}({', '.join([show(a) for a in args] + [f'{k}={show(v)}' for k, v in kwargs.items()])})"
        try:
            out = self.student.call(self.name, list(zip(arg_tuples, kwarg_dicts)), wall_s=self.functions._wall_s())
        except NotImplementedError:
            raise
        except StudentError as err:
            log.append(f"{call} raised {err}" if len(arg_tuples) == 1 else f"one of {len(arg_tuples)} calls raised {err}")
            raise
        finally:
            self.functions._note_changes(getattr(self.student, "mutated", set()))
            self.student.mutated = set()
        probes = evidence.plan(arg_tuples, kwarg_dicts, out, self.functions._evidence)
        if probes:  # the reported gradients, against the function's own values nearby: one more round trip
            try:
                results = self.student.call(self.name, [c for p in probes for c in p.calls],
                                            wall_s=self.functions._wall_s(), cached=False)
                evidence.judge(probes, results, self.name)
            except NotImplementedError:
                raise
            except StudentError as err:
                log.append(f"{call} returned a loss whose gradient could not be confirmed: {err}")
                raise EvidenceError(str(err) if isinstance(err, EvidenceError) else
                                    f"your {self.name} raised on inputs within {probes[0].step:.2g} of the check's "
                                    f"(while the grader confirmed the gradient of its loss): {err}") from None
            finally:
                self.student.mutated = set()
        log.append(f"{call} returned {show(out[-1])}")
        return out


class Functions:
    """``submission.<name>`` in the judge: the student's functions, called in the student process.

    ``parameters`` names the exercise's arguments (the reference's signature) and ``may_modify``
    those the exercise may change in place (a Q-table, a target network, an rng: the suite's
    ``MAY_MODIFY``). A call that changes any other argument spoils the check it is made in (see
    :meth:`forbidden_changes`): a check that computes its expected value from the arguments after
    the call must not be fooled by a function that rewrote them."""

    def __init__(self, student: StudentProcess, wall_s, parameters: tuple[str, ...] = (),
                 may_modify: tuple[str, ...] = ()):
        self._student = student
        self._log: list[str] = []
        self._wall_s = wall_s
        self._parameters = tuple(parameters)
        self._may_modify = set(may_modify)
        self._changed: set[str] = set()
        self._evidence: dict = {}  # how many of this check's calls returned a loss (grader.judging.evidence)

    def _note_changes(self, where: set) -> None:
        for w in where:
            name = self._parameters[w] if isinstance(w, int) and w < len(self._parameters) else str(w)
            if name not in self._may_modify:
                self._changed.add(name)

    def forbidden_changes(self) -> list[str]:
        """The arguments changed in place, that may not be, since the last call of this; then forgets."""
        out, self._changed = sorted(self._changed), set()
        return out

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        if name != self._student.exercise:
            raise NotImplementedError(name)
        return RemoteFunction(self._student, name, self)
