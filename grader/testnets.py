"""Small hand-made networks that checks hand to a student's function.

They live here, outside ``grader/suites/``, because the student process rebuilds every module
it is given from its class (see :mod:`grader.judging.wire`) and cannot read the suites. Nothing here is
secret: each is a formula a check computes the expected answer from.
"""

from __future__ import annotations

import torch
from torch import nn

from grader.checks import Hint


class TableQ(nn.Module):
    """A Q-network that is a table: one-hot observations (B, S) -> (B, A) = obs @ table."""

    def __init__(self, table):
        super().__init__()
        self.table = nn.Parameter(torch.tensor(table, dtype=torch.float32))  # (S, A)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return obs @ self.table  # (B, S) @ (S, A) -> (B, A)


class Recording(nn.Module):
    """A Q-network that adds a zero (B, A) parameter ``shift`` to every output of that shape, so that
    the loss's gradient with respect to each Q(s_i, a) entry is the gradient of a parameter: the
    gradient the student's loss sends to ``shift`` is verified like any other (see
    :mod:`grader.judging.evidence`), where a list of outputs kept in the student's process would be
    its word alone."""

    def __init__(self, inner: nn.Module, shape: tuple[int, int]):
        super().__init__()
        self.inner = inner
        self.shift = nn.Parameter(torch.zeros(shape))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        out = self.inner(obs)
        return out + self.shift if out.shape == self.shift.shape else out

    def output_grad(self) -> torch.Tensor:
        """d loss / d Q(s_i, a), (B, A), summed over every call (after ``backward``)."""
        if self.shift.grad is None:
            raise Hint("no gradient reached q_net(batch.obs): call q_net on batch.obs, outside torch.no_grad()")
        return self.shift.grad


class Scaled(nn.Module):
    """mu_w(s) = w * s_0, one parameter w."""

    def __init__(self, w: float):
        super().__init__()
        self.w = nn.Parameter(torch.tensor(w))

    def forward(self, obs):
        return self.w * obs[:, :1]


class Peaked(nn.Module):
    """Q(s, a) = -(a - s_1)^2: the best action is s_1."""

    def forward(self, obs, action):
        return -(action[:, 0] - obs[:, 1]) ** 2


class TwiceFirst(nn.Module):
    """mu'(s') = 2 * s'[0]."""

    def forward(self, obs):
        return 2 * obs[:, :1]


class FirstPlusThreeA(nn.Module):
    """Q'(s', a) = s'[0] + 3 * a."""

    def forward(self, obs, action):
        return obs[:, 0] + 3 * action[:, 0]


class FirstTwo(nn.Module):
    """mu'(s') = s'[:2]."""

    def forward(self, obs):
        return obs[:, :2]


class Weighted(nn.Module):
    """Q(s, a) = w0 a_0 + w1 a_1."""

    def __init__(self, w0: float, w1: float):
        super().__init__()
        self.w = (w0, w1)

    def forward(self, obs, action):
        return self.w[0] * action[:, 0] + self.w[1] * action[:, 1]


class Twin(nn.Module):
    """Q'_1(s', a) = 2 a_0 + a_1 and Q'_2(s', a) = a_0 + 2 a_1."""

    def __init__(self):
        super().__init__()
        self.q1, self.q2 = Weighted(2.0, 1.0), Weighted(1.0, 2.0)

    def forward(self, obs, action):
        return self.q1(obs, action), self.q2(obs, action)


class Fixed(nn.Module):
    """A 'critic' whose values are its parameters: Q(s_i, a_i) = values[i]."""

    def __init__(self, values):
        super().__init__()
        self.values = nn.Parameter(torch.tensor(values))

    def forward(self, obs, action):
        return self.values * 1.0


class FixedTwin(nn.Module):
    def __init__(self, v1, v2):
        super().__init__()
        self.q1, self.q2 = Fixed(v1), Fixed(v2)

    def forward(self, obs, action):
        return self.q1(obs, action), self.q2(obs, action)
