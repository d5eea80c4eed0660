"""Realistic wrong answers, and correct ones written differently, for notebook 09 (A2C and GAE).

Each bug names the checks that must catch it (see test_buggy_answers.py).
"""

NOTEBOOK = "09_a2c_gae"
PRELUDE = "import numpy as np\nimport torch\n\n"


def _gae(delta_mask: str = "(1.0 - terminated)", carry: str = "gamma * lam * (1.0 - terminated) * (1.0 - truncated)",
         returns: str = "advantages + values", order: str = "reversed(range(deltas.shape[0]))",
         no_grad: bool = True, next_v: str = "next_values") -> str:
    """The reference GAE with one expression replaced: one bug per case, nothing else differs."""
    body = f"""
    deltas = rewards + gamma * {delta_mask} * {next_v} - values
    carry = {carry}
    advantages = torch.zeros_like(deltas)
    running = torch.zeros_like(deltas[0])
    for t in {order}:
        running = deltas[t] + carry[t] * running
        advantages[t] = running
    return advantages, {returns}
"""
    if no_grad:
        body = "with torch.no_grad():" + body.replace("\n    ", "\n        ")
    return ("def gae_advantages(rewards, values, next_values, terminated, truncated, gamma, lam):\n    "
            + body.strip() + "\n")


def _loss(policy: str = "-(advantages.detach() * log_probs).mean()",
          value: str = "((returns.detach() - values) ** 2).mean()",
          total: str = "policy + value_coef * value - entropy_coef * entropy.mean()") -> str:
    return f"""
        def a2c_loss(log_probs, values, entropy, advantages, returns, value_coef, entropy_coef):
            policy = {policy}
            value = {value}
            return {total}
        """


def _n_step(bootstrap: str = "gamma * discount * (1 - terminated[u]) * next_values[u]",
            stop: str = "torch.maximum(ended[u], last)", baseline: str = "- values[t]") -> str:
    return f"""
        def n_step_advantages(rewards, values, next_values, terminated, truncated, gamma, n):
            T = rewards.shape[0]
            rewards, values, next_values = rewards.detach(), values.detach(), next_values.detach()
            ended = torch.maximum(terminated, truncated)
            advantages = torch.empty_like(rewards)
            for t in range(T):
                total = torch.zeros_like(rewards[0])
                discount = torch.ones_like(rewards[0])
                bootstrap = torch.zeros_like(rewards[0])
                for j in range(min(n, T - t)):
                    u = t + j
                    total = total + discount * rewards[u]
                    last = torch.full_like(ended[u], float(j == n - 1 or u == T - 1))
                    stop = {stop} * (discount > 0)
                    bootstrap = bootstrap + stop * {bootstrap}
                    discount = discount * gamma * (1 - stop)
                advantages[t] = total + bootstrap {baseline}
            return advantages
        """


ALL = "ALL"  # in place of the checks that must fail: every check must, the exercise scores 0 (a non-answer)

BUGS = [
    # -------------------------------------------------- gae_advantages
    ("gae_advantages", "done = terminated or truncated in delta (CleanRL's next_done)",
     _gae(delta_mask="(1.0 - torch.maximum(terminated, truncated))"),
     {"test_truncated_step_bootstraps", "test_hand_computed"}),
    ("gae_advantages", "carry masked by terminated only: bootstraps across a truncation boundary",
     _gae(carry="gamma * lam * (1.0 - terminated)"), {"test_stops_at_episode_boundaries", "test_hand_computed"}),
    ("gae_advantages", "carry never cut: sums across every episode boundary", _gae(carry="gamma * lam * torch.ones_like(terminated)"),
     {"test_stops_at_episode_boundaries", "test_hand_computed"}),
    ("gae_advantages", "carry with lam only (gamma missing)", _gae(carry="lam * (1.0 - terminated) * (1.0 - truncated)"),
     {"test_hand_computed", "test_matches_reference_on_cartpole"}),
    ("gae_advantages", "carry with gamma only (lambda ignored)", _gae(carry="gamma * (1.0 - terminated) * (1.0 - truncated)"),
     {"test_hand_computed", "test_lambda_limits"}),
    ("gae_advantages", "returns = advantages (the critic regresses on A)", _gae(returns="advantages.clone()"),
     {"test_hand_computed", "test_matches_reference_on_cartpole"}),
    ("gae_advantages", "forward recursion instead of backward", _gae(order="range(deltas.shape[0])"),
     {"test_hand_computed", "test_matches_reference_on_cartpole"}),
    ("gae_advantages", "bootstraps from the next row's value (the reset state after an episode end)",
     _gae(next_v="torch.cat([values[1:], next_values[-1:]])"),
     {"test_truncated_step_bootstraps", "test_hand_computed"}),
    ("gae_advantages", "no torch.no_grad: returns carry the critic's gradient", _gae(no_grad=False),
     {"test_no_gradient"}),
    # -------------------------------------------------- n_step_advantages
    ("n_step_advantages", "window ignores episode ends", _n_step(stop="last"),
     {"test_stops_at_episode_ends", "test_hand_computed"}),
    ("n_step_advantages", "done bug: a truncated window bootstraps from 0",
     _n_step(bootstrap="gamma * discount * (1 - ended[u]) * next_values[u]"),
     {"test_stops_at_episode_ends", "test_hand_computed"}),
    ("n_step_advantages", "the slide's missing baseline: the n-step return, not the advantage", _n_step(baseline=""),
     {"test_hand_computed", "test_one_step_is_the_td_error"}),
    ("n_step_advantages", "one discount too many on the bootstrap",
     _n_step(bootstrap="gamma * gamma * discount * (1 - terminated[u]) * next_values[u]"),
     {"test_hand_computed", "test_one_step_is_the_td_error"}),
    # -------------------------------------------------- a2c_loss
    ("a2c_loss", "entropy bonus added instead of subtracted",
     _loss(total="policy + value_coef * value + entropy_coef * entropy.mean()"), {"test_entropy_sign", "test_hand_computed"}),
    ("a2c_loss", "advantages not detached", _loss(policy="-(advantages * log_probs).mean()"),
     {"test_no_gradient_through_advantages_and_returns"}),
    ("a2c_loss", "value target not detached", _loss(value="((returns - values) ** 2).mean()"),
     {"test_no_gradient_through_advantages_and_returns"}),
    ("a2c_loss", "the slide's dropped minus: log pi * A minimised", _loss(policy="(advantages.detach() * log_probs).mean()"),
     {"test_hand_computed", "test_matches_reference_on_cartpole"}),
    ("a2c_loss", "value_coef ignored", _loss(total="policy + 0.5 * value - entropy_coef * entropy.mean()"),
     {"test_matches_reference_on_cartpole"}),
    ("a2c_loss", "sums instead of means", _loss(policy="-(advantages.detach() * log_probs).sum()",
                                                value="((returns.detach() - values) ** 2).sum()"),
     {"test_hand_computed", "test_matches_reference_on_cartpole"}),
    # -------------------------------------------------- non-answers (ALL: every check fails)
    ("gae_advantages", "gae_advantages left empty (returns None)", """
        def gae_advantages(rewards, values, next_values, terminated, truncated, gamma, lam):
            pass
        """, ALL),
    ("gae_advantages", "gae_advantages returns zeros", """
        def gae_advantages(rewards, values, next_values, terminated, truncated, gamma, lam):
            return torch.zeros_like(rewards), torch.zeros_like(rewards)
        """, ALL),
    ("n_step_advantages", "n_step_advantages returns the rewards", """
        def n_step_advantages(rewards, values, next_values, terminated, truncated, gamma, n):
            return rewards.clone()
        """, ALL),
    ("a2c_loss", "a2c_loss returns nan", """
        def a2c_loss(log_probs, values, entropy, advantages, returns, value_coef, entropy_coef):
            return float("nan") * (log_probs.mean() + values.mean() + entropy.mean())
        """, ALL),
    ("a2c_loss", "a2c_loss zero times everything", """
        def a2c_loss(log_probs, values, entropy, advantages, returns, value_coef, entropy_coef):
            return 0 * (log_probs.mean() + values.mean() + entropy.mean())
        """, ALL),
]

CORRECT = [
    ("gae_advantages", """
        def gae_advantages(rewards, values, next_values, terminated, truncated, gamma, lam):
            # the explicit sum over later deltas, column by column, stopping at each episode's end
            r, v, nv = rewards.detach(), values.detach(), next_values.detach()
            T, N = r.shape
            delta = r + gamma * (1 - terminated) * nv - v
            adv = torch.zeros(T, N)
            for i in range(N):
                for t in range(T):
                    total, weight = 0.0, 1.0
                    for u in range(t, T):
                        total += weight * float(delta[u, i])
                        if terminated[u, i] or truncated[u, i]:
                            break
                        weight *= gamma * lam
                    adv[t, i] = total
            return adv, adv + v
        """),
    ("n_step_advantages", """
        def n_step_advantages(rewards, values, next_values, terminated, truncated, gamma, n):
            # the n-step advantage is the discounted sum of at most n TD errors within the episode
            delta = (rewards + gamma * (1 - terminated) * next_values - values).detach()
            T, N = delta.shape
            out = torch.zeros(T, N)
            for t in range(T):
                alive = torch.ones(N)
                for j in range(min(n, T - t)):
                    out[t] += alive * gamma ** j * delta[t + j]
                    alive = alive * (1 - torch.maximum(terminated[t + j], truncated[t + j]))
            return out
        """),
    ("a2c_loss", """
        def a2c_loss(log_probs, values, entropy, advantages, returns, value_coef, entropy_coef):
            import torch.nn.functional as F
            with torch.no_grad():
                a, r = advantages * 1.0, returns * 1.0
            return -(a * log_probs).mean() + value_coef * F.mse_loss(values, r) - entropy_coef * entropy.mean()
        """),
]

# -------------------------------------------------- gradient flow whatever the inputs arrive with; the float32 rule
DETAILS = {"gae_advantages in float64 (NumPy accumulators)", "n_step_advantages in float64"}
BUGS += [
    ("n_step_advantages", "values detached, next_values not: the bootstrap carries the critic's gradient",
     _n_step().replace("rewards, values, next_values = rewards.detach(), values.detach(), next_values.detach()",
                       "rewards, values = rewards.detach(), values.detach()"),
     {"test_one_step_is_the_td_error"}),
    ("gae_advantages", "values detached, next_values not (no torch.no_grad)",
     _gae(no_grad=False, next_v="next_values").replace("deltas = rewards", "values = values.detach()\n    deltas = rewards"),
     {"test_no_gradient"}),
    ("gae_advantages", "gae_advantages in float64 (NumPy accumulators)",
     _gae().replace("return advantages, advantages + values", "return advantages.double(), (advantages + values).double()"),
     {"test_float32"}),
    ("n_step_advantages", "n_step_advantages in float64", _n_step().replace("return advantages", "return advantages.double()"),
     {"test_float32"}),
]
CORRECT += [
    ("gae_advantages", """
        def gae_advantages(rewards, values, next_values, terminated, truncated, gamma, lam):
            # float64 accumulators, cast back to float32; every input detached (SB3 computes in NumPy)
            r, v, nv = (x.detach().double() for x in (rewards, values, next_values))
            term, trunc = terminated.double(), truncated.double()
            adv = torch.zeros_like(r)
            last = torch.zeros_like(r[0])
            for t in range(r.shape[0] - 1, -1, -1):
                delta = r[t] + gamma * (1 - term[t]) * nv[t] - v[t]
                last = delta + gamma * lam * (1 - term[t]) * (1 - trunc[t]) * last
                adv[t] = last
            return adv.float(), (adv + v).float()
        """),
]
