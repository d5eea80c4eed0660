"""Validators shared by every suite: what a returned answer must be before any property of it counts."""

from __future__ import annotations

import torch

from course.replay import Batch
from grader.checks import Hint


def as_finite(x: torch.Tensor, what: str) -> torch.Tensor:
    """``x``, a tensor validated otherwise, which must also hold no nan or inf."""
    if not torch.isfinite(x).all():
        raise Hint(f"{what} contains nan or inf")
    return x


def as_loss(loss) -> torch.Tensor:
    """A returned loss, validated: a scalar tensor (a mean over the batch), finite."""
    if not isinstance(loss, torch.Tensor) or loss.dim() != 0:
        shape = tuple(loss.shape) if isinstance(loss, torch.Tensor) else type(loss).__name__
        raise Hint(f"returned {shape}; expected a scalar tensor (a mean over the batch)")
    if not torch.isfinite(loss):
        raise Hint("the loss is nan or inf")
    return loss


def check_follows_target(y: torch.Tensor, y_other: torch.Tensor, batch: Batch, hint: str) -> None:
    """``y`` and ``y_other``: one function's targets on ``batch`` with two different target networks. On the
    rows that did not terminate they must differ: a y that ignores the target network (zeros, r alone, a
    constant) has no gradient into it either, but it is no target. ``hint`` says what it must bootstrap from."""
    alive = batch.terminated == 0
    if torch.allclose(y[alive], y_other[alive], atol=1e-6):
        raise Hint(hint)
