"""Shared by every suite: the validators (what a returned answer must be before any property of it counts),
the comparison of tensors, and the learning checks' helpers. The cases several suites build (real
continuous-control batches, networks, the Pendulum budget) are in :mod:`grader.suites.continuous`; each
suite's own cases are in its ``cases.py``."""

from __future__ import annotations

import numpy as np
import torch

from course.replay import Batch
from grader.checks import Hint


def as_finite(x: torch.Tensor, what: str) -> torch.Tensor:
    """``x``, a tensor validated otherwise, which must also hold no nan or inf."""
    if not torch.isfinite(x).all():
        raise Hint(f"{what} contains nan or inf")
    return x


def as_loss(loss, no_grad_hint: str | None = None) -> torch.Tensor:
    """A returned loss, validated: a scalar tensor (a mean over the batch), finite; and, when
    ``no_grad_hint`` is given, one that requires grad (else that hint says why it must)."""
    if not isinstance(loss, torch.Tensor) or loss.dim() != 0:
        shape = tuple(loss.shape) if isinstance(loss, torch.Tensor) else type(loss).__name__
        raise Hint(f"returned {shape}; expected a scalar tensor (a mean over the batch)")
    as_finite(loss, "the loss")
    if no_grad_hint is not None and not loss.requires_grad:
        raise Hint(no_grad_hint)
    return loss


def check_float32(x, what: str) -> None:
    """The dtype rule, the same in every suite: where a docstring specifies a float32 tensor, a float64
    tensor (or a Python float, a NumPy array) is a failed check of its own -- the value checks convert
    and compare it, so one wrong dtype costs that check and nothing else."""
    if not isinstance(x, torch.Tensor):
        raise Hint(f"{what}: returned {type(x).__name__}; the docstring asks for a float32 torch tensor (a Python "
                   "float or a NumPy array is not one: build the result with torch operations)")
    if x.dtype != torch.float32:
        raise Hint(f"{what}: dtype {x.dtype}; the docstring asks for float32, the dtype of the inputs (a float64 "
                   "tensor comes from a NumPy array, torch.tensor(list of floats, dtype=torch.float64) or a "
                   "float64 constant in the computation: keep it in float32, or end with .float())")


def check_no_graph(x, what: str, why: str) -> None:
    """``x``, a returned tensor (or several) computed from inputs that require grad, must carry no gradient
    history: what it holds are fixed numbers (``why`` says for what)."""
    for y in (x if isinstance(x, (tuple, list)) else (x,)):
        if isinstance(y, torch.Tensor) and y.requires_grad:
            raise Hint(f"{what} requires grad: its inputs came with requires_grad=True, as they do in training, and "
                       f"your result kept their graph. {why} (compute it under torch.no_grad(), or detach "
                       "the inputs you use)")


def cloned(case: tuple) -> tuple:
    """A NamedTuple of tensors (a suite's ``Case``) with every field cloned."""
    return type(case)(*(x.clone() for x in case))


def assert_close(actual: torch.Tensor, expected, rtol: float = 1e-5, atol: float = 1e-5) -> None:
    """``torch.allclose`` with the shapes checked (torch.testing.assert_close imports
    torch.distributed on its first call: seconds, on a busy machine). The suites whose values are
    sums of many rewards (04's reward-to-go, 09's advantages) pass ``atol=1e-4``."""
    expected = torch.as_tensor(expected, dtype=actual.dtype)
    assert actual.shape == expected.shape, f"shape {tuple(actual.shape)}, expected {tuple(expected.shape)}"
    if not torch.allclose(actual, expected, rtol=rtol, atol=atol):
        raise AssertionError(f"max abs difference {(actual - expected).abs().max().item():.3g}")


def check_follows_target(y: torch.Tensor, y_other: torch.Tensor, batch: Batch, hint: str) -> None:
    """``y`` and ``y_other``: one function's targets on ``batch`` with two different target networks. On the
    rows that did not terminate they must differ: a y that ignores the target network (zeros, r alone, a
    constant) has no gradient into it either, but it is no target. ``hint`` says what it must bootstrap from."""
    alive = batch.terminated == 0
    if torch.allclose(y[alive], y_other[alive], atol=1e-6):
        raise Hint(hint)


# --------------------------------------------------------------------------- learning checks

# About the worst return of uniformly random torques over one 1000-step HalfCheetah-v5 episode (-262 to -298 on
# seeds 0-2, measured for notebook 07's extended check); the extended checks ask for this plus a margin.
HALFCHEETAH_RANDOM_RETURN = -300.0


def majority_learns(train, seeds: tuple[int, ...]) -> tuple[int, list[str]]:
    """Run ``train(seed) -> RunResult`` seed after seed until a majority has reached the
    loop's ``stop_at`` (or can no longer); returns (wins, one line per seed run)."""
    torch.set_num_threads(1)  # small networks: threads only add overhead (and CPU time)
    need = len(seeds) // 2 + 1
    wins, lines = 0, []
    for i, seed in enumerate(seeds):
        result = train(seed)
        won = result.solved_step is not None
        wins += won
        best = float(np.max(result.eval_returns)) if len(result.eval_returns) else float("nan")
        lines.append(f"seed {seed}: " + (f"reached the threshold at step {result.solved_step}" if won
                                         else f"best evaluation return {best:.0f}"))
        if wins >= need or wins + len(seeds) - i - 1 < need:
            break
    return wins, lines
