"""Shared by every suite: the validators (what a returned answer must be before any property of it counts)
and the learning checks' helpers."""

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
