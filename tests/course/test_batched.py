"""course.batched: S on-policy seeds as one batched network, each seed trained as if alone."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from course.a2c import train_a2c_seeds
from course.batched import Seedwise
from course.ppo import train_ppo_seeds
from course.reinforce import train_reinforce_seeds
from course.batched_network import BatchedActorCritic, clip_grad_norm_per_seed, seed_networks
from course.a2c import A2CConfig, train_a2c
from course.envs import spaces
from course.ppo import PPOConfig, train_ppo
from course.reinforce import ReinforceConfig, train_reinforce
from course.rollout import OnPolicyConfig
from solutions import nb04_reinforce as nb04
from solutions import nb09_a2c_gae as nb09
from solutions import nb10_ppo as nb10


@pytest.fixture(autouse=True)
def one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


A2C, A2C_RUN = A2CConfig(), OnPolicyConfig(n_envs=4, n_steps=5, total_steps=800, eval_every=400, eval_episodes=1)
PPO = PPOConfig(n_epochs=2, batch_size=32)
PPO_RUN = OnPolicyConfig(n_envs=4, n_steps=16, total_steps=896, eval_every=448, eval_episodes=1)
REINFORCE = ReinforceConfig(hidden=(16, 16))
REINFORCE_RUN = OnPolicyConfig(n_envs=2, n_steps=64, total_steps=512, eval_every=256, eval_episodes=1)


def a2c(seeds, env_id="CartPole-v1", loop=A2C_RUN, **kw):
    return train_a2c_seeds(env_id, seeds, advantages=nb09.gae_advantages, loss=nb09.a2c_loss, config=A2C, loop=loop,
                           show_progress=False, **kw)


def ppo(seeds, env_id="CartPole-v1", loop=PPO_RUN, **kw):
    return train_ppo_seeds(env_id, seeds, ratio=nb10.probability_ratio, surrogate=nb10.clipped_surrogate_loss,
                           diagnostics=nb10.ppo_diagnostics, config=PPO, loop=loop, show_progress=False, **kw)


def reinforce(seeds, env_id="CartPole-v1", loop=REINFORCE_RUN, **kw):
    return train_reinforce_seeds(env_id, seeds, reward_to_go=nb04.reward_to_go, loss=nb04.reinforce_loss,
                                 advantages=nb04.normalized_advantages, config=REINFORCE, loop=loop,
                                 show_progress=False, **kw)


UNBATCHED = {
    a2c: lambda env_id, seed: train_a2c(env_id, advantages=nb09.gae_advantages, loss=nb09.a2c_loss, config=A2C,
                                        loop=A2C_RUN, seed=seed, show_progress=False),
    ppo: lambda env_id, seed: train_ppo(env_id, ratio=nb10.probability_ratio, surrogate=nb10.clipped_surrogate_loss,
                                        diagnostics=nb10.ppo_diagnostics, config=PPO, loop=PPO_RUN, seed=seed,
                                        show_progress=False),
    reinforce: lambda env_id, seed: train_reinforce(env_id, reward_to_go=nb04.reward_to_go, loss=nb04.reinforce_loss,
                                                    advantages=nb04.normalized_advantages, config=REINFORCE,
                                                    loop=REINFORCE_RUN, seed=seed, show_progress=False),
}


def same_run(a, b) -> bool:
    """Bit for bit: training and evaluation returns, the logs and the trained parameters."""
    return (np.array_equal(a.episode_returns, b.episode_returns) and np.array_equal(a.episode_ends, b.episode_ends)
            and np.array_equal(a.eval_steps, b.eval_steps) and np.array_equal(a.eval_returns, b.eval_returns)
            and a.logs == b.logs
            and all(torch.equal(p, q) for p, q in zip(a.agent.net.parameters(), b.agent.net.parameters())))


@pytest.mark.parametrize("train", [a2c, ppo, reinforce], ids=["a2c", "ppo", "reinforce"])
@pytest.mark.parametrize("env_id", ["CartPole-v1", "Pendulum-v1"])
def test_one_seed_batched_is_the_unbatched_run_bit_for_bit(train, env_id):
    batched, = train([3], env_id=env_id)
    alone = UNBATCHED[train](env_id, 3)
    assert len(batched.episode_returns) > 0 and len(batched.eval_returns) == 2
    assert same_run(batched, alone)


@pytest.mark.parametrize("train", [a2c, ppo, reinforce], ids=["a2c", "ppo", "reinforce"])
def test_perturbing_one_seed_leaves_every_other_seed_bit_for_bit(train):
    base = train([0, 1, 2])
    other = train([0, 7, 2])  # seed 1 replaced: its networks, environments and samples all change
    assert same_run(base[0], other[0]) and same_run(base[2], other[2])
    assert not same_run(base[1], other[1])  # ... and the perturbation did reach seed 1
    assert not same_run(base[0], base[2])  # the seeds are not copies of each other


def test_a_pendulum_batch_keeps_its_seeds_apart_too():
    base, other = a2c([0, 1], env_id="Pendulum-v1"), a2c([5, 1], env_id="Pendulum-v1")
    assert same_run(base[1], other[1]) and not same_run(base[0], other[0])


def test_the_batched_network_gives_each_seed_its_own_values_and_gradients():
    """Three seeds' networks stacked: the forward pass and the gradient of the summed losses are each seed's own
    (the loss summed, not averaged over seeds: a mean would scale every seed's gradient by 1/3)."""
    obs_space, act_space = spaces("Pendulum-v1")
    nets = seed_networks(obs_space, act_space, A2C, [0, 1, 2])
    batched = BatchedActorCritic(seed_networks(obs_space, act_space, A2C, [0, 1, 2]))
    obs, actions = torch.randn(3, 10, 3), torch.randn(3, 10, 1)
    dist = batched.dist(obs)
    losses = -dist.log_prob(actions).mean(1) + (batched.value(obs) ** 2).mean(1)  # (3,)
    losses.sum().backward()
    for k, net in enumerate(nets):
        loss = -net.dist(obs[k]).log_prob(actions[k]).mean() + (net.value(obs[k]) ** 2).mean()
        loss.backward()
        torch.testing.assert_close(losses[k], loss, rtol=1e-6, atol=1e-6)
        for name, p in net.named_parameters():
            torch.testing.assert_close(batched.param(name).grad[k], p.grad, rtol=1e-5, atol=1e-6)
            torch.testing.assert_close(batched.seed_network(k).get_parameter(name), p.detach())


def test_gradient_norm_clipping_is_per_seed():
    grads = [torch.tensor([[3.0, 4.0], [0.03, 0.04]]), torch.tensor([[0.0], [0.0]])]  # seed 0: norm 5; seed 1: 0.05
    params = [torch.zeros_like(g, requires_grad=True) for g in grads]
    for p, g in zip(params, grads):
        p.grad = g.clone()
    norms = clip_grad_norm_per_seed(params, max_norm=0.5)
    torch.testing.assert_close(norms, torch.tensor([5.0, 0.05]))
    torch.testing.assert_close(params[0].grad[0], torch.tensor([0.3, 0.4]), rtol=1e-5, atol=1e-6)  # clipped to 0.5
    assert torch.equal(params[0].grad[1], grads[0][1])  # seed 1 below the threshold: untouched, whatever seed 0 had


def a2c_loss_with_item(log_probs, values, entropy, advantages, returns, value_coef, entropy_coef):
    """nb09's a2c_loss plus a .item() (a student's sanity check), which torch.func.vmap cannot trace."""
    assert torch.isfinite(log_probs).all().item()
    return nb09.a2c_loss(log_probs, values, entropy, advantages, returns, value_coef, entropy_coef)


def test_a_function_that_calls_item_is_called_once_per_seed_with_the_same_results(capsys):
    vmapped = a2c([0, 1])
    capsys.readouterr()
    per_seed = train_a2c_seeds("CartPole-v1", [0, 1], advantages=nb09.gae_advantages, loss=a2c_loss_with_item,
                               config=A2C, loop=A2C_RUN, show_progress=False)
    said = capsys.readouterr().out
    assert said.count("calling it once per seed") == 1 and "a2c_loss_with_item" in said  # one line for 160 updates
    for a, b in zip(vmapped, per_seed):
        np.testing.assert_array_equal(a.episode_returns, b.episode_returns)
        np.testing.assert_array_equal(a.eval_returns, b.eval_returns)
        for p, q in zip(a.agent.net.parameters(), b.agent.net.parameters()):
            torch.testing.assert_close(p, q, rtol=0, atol=0)


def test_seedwise_falls_back_only_where_vmap_fails(capsys):
    def with_numpy(x):
        return torch.as_tensor(np.cumsum(x.numpy()[::-1])[::-1].copy())  # NumPy: not traceable

    def broadcasting(x):
        return x.flip(0).cumsum(0).flip(0)

    x = torch.randn(4, 6)
    torch.testing.assert_close(Seedwise(with_numpy, (0,), "f")(x), Seedwise(broadcasting, (0,), "g")(x))
    assert capsys.readouterr().out.count("once per seed") == 1


def test_seeds_that_reach_stop_at_keep_the_result_of_that_moment():
    loop = replace(A2C_RUN, eval_every=200, stop_at=-1.0)
    stopped = a2c([0, 1], loop=loop)  # every CartPole return is >= 1 > -1: both stop at the first evaluation
    assert [r.solved_step for r in stopped] == [200, 200] and [len(r.logs["loss"]) for r in stopped] == [10, 10]
    assert [r.eval_steps.tolist() for r in stopped] == [[200], [200]] and max(stopped[0].episode_ends) <= 200
    one, = a2c([1], loop=loop)
    alone = train_a2c("CartPole-v1", advantages=nb09.gae_advantages, loss=nb09.a2c_loss, loop=loop, seed=1,
                      show_progress=False)
    assert same_run(one, alone) and alone.solved_step == 200
