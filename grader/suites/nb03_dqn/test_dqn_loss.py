"""Checks for ``dqn_loss(q_net, batch, y) -> loss``."""

import torch

from grader.checks import Hint, check
from grader.suites.nb03_dqn.cases import (Recording, TableQ, as_loss, cartpole_batch, hand_batch,
                                             network_pair, taken_values)

# Q(0, .) = [1, 2], Q(1, .) = [0, -1]
TABLE = [[1.0, 2.0], [0.0, -1.0]]
# (s, a, r, s', terminated, truncated) -- only s and a matter to the loss -- and the targets y:
# errors x = Q(s, a) - y of 0.5, -3 and -0.5, on both sides of the Huber loss's bend at |x| = 1
ROWS = [(0, 0, 0.0, 1, 0.0, 0.0), (1, 1, 0.0, 0, 0.0, 0.0), (1, 0, 0.0, 0, 0.0, 0.0)]
Y = [0.5, 2.0, 0.5]


def _loss(submission, q_net, batch, y):
    return as_loss(submission.dqn_loss(q_net, batch, y))


def _cartpole_case(i: int, shift: float | None = None, greedy: bool = False):
    """(q_net, batch, y): y from the target network, or Q(s, a) + ``shift`` * uniform(-1, 1) noise
    if given; ``greedy`` replaces the actions taken by q_net's greedy ones (so that a loss can
    be judged on its shape alone, whether it picks Q(s, a) correctly or not)."""
    batch = cartpole_batch(i)
    q_net, target_net = network_pair(i, batch)
    if greedy:
        with torch.no_grad():
            batch = batch._replace(action=q_net(batch.obs).argmax(1))
    if shift is None:
        with torch.no_grad():
            y = batch.reward + 0.99 * (1 - batch.terminated) * target_net(batch.next_obs).max(1).values
    else:
        g = torch.Generator().manual_seed(i)
        y = taken_values(q_net, batch) + shift * (2 * torch.rand(len(batch.reward), generator=g) - 1)
    return q_net, batch, y


def _grads(net):
    return [p.grad.clone() if p.grad is not None else torch.zeros_like(p) for p in net.parameters()]


@check(exercise="dqn_loss", points=2, visibility="public",
       message="With Q(0, .) = [1, 2] and Q(1, .) = [0, -1], actions taken a = [0, 1, 0] in states s = [0, 1, 1] "
               "and targets y = [0.5, 2, 0.5]: the errors Q(s, a) - y are [0.5, -3, -0.5], their Huber losses "
               "[0.125, 2.5, 0.125] (x^2/2 inside |x| <= 1, |x| - 1/2 outside), and the loss is their mean, "
               "0.9167.")
def test_hand_computed(submission):
    loss = _loss(submission, TableQ(TABLE), hand_batch(ROWS, n_states=2), torch.tensor(Y))
    assert abs(loss.item() - 2.75 / 3) < 1e-5, f"your loss = {loss.item():.4g}"


@check(exercise="dqn_loss", points=1, visibility="public",
       message="The loss must be one scalar tensor through which the gradient reaches every parameter of "
               "q_net: after loss.backward(), q_net's parameters have (finite) gradients.")
def test_scalar_and_gradient_reaches_q_net(submission):
    q_net, batch, y = _cartpole_case(0)
    _loss(submission, q_net, batch, y).backward()
    grads = [p.grad for p in q_net.parameters()]
    if any(g is None for g in grads):
        raise Hint("some of q_net's parameters got no gradient")
    assert all(torch.isfinite(g).all() for g in grads) and any(g.abs().sum() > 0 for g in grads)


@check(exercise="dqn_loss", points=2, visibility="hidden",
       message="The regression is on Q(s_i, a_i), each transition's value of the action it actually took: "
               "q_net(batch.obs).gather(1, batch.action.unsqueeze(1)).squeeze(1). Not max_a Q(s_i, a) (that "
               "is the target's job), and not a gather or an index along dim 0 (the batch axis): the gradient "
               "must reach exactly the entries Q(s_i, a_i) of the (B, A) output.")
def test_uses_value_of_action_taken(submission):
    for i in range(3):
        q_net, batch, y = _cartpole_case(i, shift=0.5)
        recorder = Recording(q_net, (len(batch.action), 2))
        _loss(submission, recorder, batch, y).backward()
        touched = recorder.output_grad() != 0  # (B, A)
        taken = torch.zeros_like(touched)
        taken[torch.arange(len(batch.action)), batch.action] = True
        if not torch.equal(touched, taken):
            with torch.no_grad():
                greedy = torch.zeros_like(touched)
                greedy[torch.arange(len(batch.action)), q_net(batch.obs).argmax(1)] = True
            if torch.equal(touched, greedy):
                raise Hint("your loss uses max_a Q(s, a), not Q(s, a) of the action taken")
            raise Hint(f"the gradient reaches {int(touched.sum())} entries of the ({len(batch.action)}, 2) "
                       f"Q-values, {int((touched & taken).sum())} of them those of the actions taken; "
                       f"expected exactly the {len(batch.action)} entries Q(s_i, a_i)")


@check(exercise="dqn_loss", points=2, visibility="hidden",
       message="The loss must be the Huber loss (smooth L1 with delta 1, F.smooth_l1_loss): x^2/2 for |x| <= 1 "
               "and |x| - 1/2 beyond, x = Q(s, a) - y, so that its gradient is x inside the bend and +-1 "
               "outside. The mean squared error is not accepted: its gradient grows without bound, so a few "
               "large TD errors dominate the update.")
def test_huber_not_mse(submission):
    for i in range(3):
        q_net, batch, y = _cartpole_case(i, shift=6.0, greedy=True)  # errors on both sides of the bend
        recorder = Recording(q_net, (len(batch.action), 2))
        _loss(submission, recorder, batch, y).backward()
        rows = torch.arange(len(batch.action))
        g = recorder.output_grad()[rows, batch.action]  # d loss / d Q(s_i, a_i), (B,)
        x = taken_values(q_net, batch) - y
        for shape, hint in ((x.clamp(-1, 1), None),
                            (x, "the gradient grows in proportion to the error: that is the mean squared "
                                "error, not the Huber loss")):
            scale = (g @ shape) / (shape @ shape)  # the reduction (mean or sum) only scales the gradient
            if scale > 0 and torch.allclose(g, scale * shape, rtol=1e-4, atol=1e-7):
                if hint:
                    raise Hint(hint)
                break
        else:
            raise AssertionError("not Huber-shaped")


@check(exercise="dqn_loss", points=1, visibility="hidden",
       message="Your loss or its gradient differs from the Huber loss of Q(s, a) - y on a CartPole batch: "
               "check that it is the mean over the batch, not the sum, and that y is left unmodified.")
def test_matches_reference_value_and_gradient(submission, reference):
    for i in range(3):
        q_net, batch, y = _cartpole_case(i)
        y_before = y.clone()
        mine = _loss(submission, q_net, batch, y)
        assert torch.equal(y, y_before), "y modified"
        mine.backward()
        got = _grads(q_net)
        q_net.zero_grad(set_to_none=True)
        expected = reference.dqn_loss(q_net, batch, y)
        expected.backward()
        assert abs(mine.item() - expected.item()) < 1e-5, "value"
        for g, e in zip(got, _grads(q_net)):
            torch.testing.assert_close(g, e, rtol=1e-4, atol=1e-6)
