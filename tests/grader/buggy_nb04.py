"""Realistic wrong answers, and correct ones written differently, for notebook 04 (REINFORCE).

Each bug names the checks that must catch it (see test_buggy_answers.py); the public checks catch every
classic mistake, so a student learns of it from check() in the notebook.
"""

NOTEBOOK = "04_reinforce"
PRELUDE = "import numpy as np\nimport torch\n\n"


def _rtg(reset: str = "if term[t]:\n                    following = 0.0\n                elif trunc[t]:\n                    following = nv[t]",
         discount: str = "gamma * following", convert: str = "x.detach().tolist()") -> str:
    """The reference reward-to-go with one piece replaced: one bug per case, nothing else differs."""
    return f"""
        def reward_to_go(rewards, terminated, truncated, next_values, gamma):
            r, term, trunc, nv = ({convert} for x in (rewards, terminated, truncated, next_values))
            returns = [0.0] * len(r)
            following = 0.0
            for t in reversed(range(len(r))):
                {reset}
                returns[t] = r[t] + {discount}
                following = returns[t]
            return torch.tensor(returns, dtype=torch.float32)
        """


def _loss(body: str = "-(weights.detach() * log_probs).mean()") -> str:
    return f"""
        def reinforce_loss(log_probs, weights):
            return {body}
        """


def _adv(advantages: str = "(returns - baseline).detach()",
         body: str = "(advantages - advantages.mean()) / (advantages.std() + eps)") -> str:
    return f"""
        def normalized_advantages(returns, baseline, eps=1e-8):
            advantages = {advantages}
            return {body}
        """


ALL = "ALL"  # in place of the checks that must fail: every check must, the exercise scores 0 (a non-answer)

# Wrong in a detail, right in the equation: caught by property checks only, so they may keep more than
# half of their exercise. Every other bug is a wrong equation and keeps at most half (test_buggy_answers.py).
DETAILS = {
    "no eps: nan when every advantage is the same",
}

BUGS = [
    # -------------------------------------------------- reward_to_go
    ("reward_to_go", "the sum runs across episode boundaries (no flag read)", _rtg(reset="pass"),
     {"test_stops_at_episode_boundaries", "test_hand_computed"}),
    ("reward_to_go", "done bug: a truncated episode bootstraps from 0",
     _rtg(reset="if term[t] or trunc[t]:\n                    following = 0.0"),
     {"test_truncated_step_bootstraps", "test_hand_computed"}),
    ("reward_to_go", "only terminated cuts: a truncated episode runs into the next one",
     _rtg(reset="if term[t]:\n                    following = 0.0"),
     {"test_truncated_step_bootstraps", "test_stops_at_episode_boundaries", "test_hand_computed"}),
    ("reward_to_go", "bootstraps from next_values at a terminal state too",
     _rtg(reset="if term[t] or trunc[t]:\n                    following = nv[t]"),
     {"test_stops_at_episode_boundaries", "test_hand_computed"}),
    ("reward_to_go", "gamma ignored: undiscounted sums", _rtg(discount="following"),
     {"test_hand_computed", "test_matches_reference_on_cartpole"}),
    ("reward_to_go", "one discount too many", _rtg(discount="gamma * gamma * following"),
     {"test_hand_computed", "test_matches_reference_on_cartpole"}),
    ("reward_to_go", "no detach: the returns carry the critic's gradient", """
        def reward_to_go(rewards, terminated, truncated, next_values, gamma):
            out = []
            following = torch.zeros(())
            for t in reversed(range(len(rewards))):
                if terminated[t]:
                    following = torch.zeros(())
                elif truncated[t]:
                    following = next_values[t]
                following = rewards[t] + gamma * following
                out.append(following)
            return torch.stack(out[::-1])
        """, {"test_no_gradient"}),
    ("reward_to_go", "forward prefix sums (the return so far, not to go)", """
        def reward_to_go(rewards, terminated, truncated, next_values, gamma):
            out, running = [], 0.0
            for t in range(len(rewards)):
                running = gamma * running + float(rewards[t])
                out.append(running)
                if terminated[t] or truncated[t]:
                    running = 0.0
            return torch.tensor(out, dtype=torch.float32)
        """, {"test_hand_computed", "test_matches_reference_on_cartpole"}),
    # -------------------------------------------------- reinforce_loss
    ("reinforce_loss", "the minus dropped: +mean(w log pi) minimised", _loss("(weights.detach() * log_probs).mean()"),
     {"test_sign", "test_hand_computed", "test_gradient_is_the_estimator_on_cartpole"}),
    ("reinforce_loss", "a sum over the batch instead of the mean", _loss("-(weights.detach() * log_probs).sum()"),
     {"test_mean_not_sum", "test_hand_computed", "test_gradient_is_the_estimator_on_pendulum"}),
    ("reinforce_loss", "weights not detached", _loss("-(weights * log_probs).mean()"),
     {"test_no_gradient_through_weights"}),
    ("reinforce_loss", "probabilities instead of log-probabilities", _loss("-(weights.detach() * log_probs.exp()).mean()"),
     {"test_hand_computed", "test_gradient_is_the_estimator_on_cartpole"}),
    ("reinforce_loss", "the weights standardised again inside the loss",
     _loss("-(((weights - weights.mean()) / (weights.std() + 1e-8)).detach() * log_probs).mean()"),
     {"test_hand_computed", "test_gradient_is_the_estimator_on_pendulum"}),
    # -------------------------------------------------- normalized_advantages
    ("normalized_advantages", "the baseline ignored: standardised returns", _adv(advantages="returns.detach()"),
     {"test_baseline_is_subtracted", "test_hand_computed"}),
    ("normalized_advantages", "b - G: the advantage's sign flipped", _adv(advantages="(baseline - returns).detach()"),
     {"test_baseline_is_subtracted", "test_hand_computed"}),
    ("normalized_advantages", "no detach: the weights carry the critic's gradient", _adv(advantages="returns - baseline"),
     {"test_no_gradient_into_the_baseline"}),
    ("normalized_advantages", "no eps: nan when every advantage is the same",
     _adv(body="(advantages - advantages.mean()) / advantages.std()"), {"test_equal_advantages_stay_finite"}),
    ("normalized_advantages", "centred but not scaled", _adv(body="advantages - advantages.mean()"),
     {"test_hand_computed", "test_matches_on_cartpole"}),
    ("normalized_advantages", "scaled but not centred", _adv(body="advantages / (advantages.std() + eps)"),
     {"test_hand_computed", "test_matches_on_cartpole"}),
    ("normalized_advantages", "returns and baseline standardised separately", _adv(
        advantages="returns.detach()",
        body="(advantages - advantages.mean()) / (advantages.std() + eps) - "
             "((baseline - baseline.mean()) / (baseline.std() + eps)).detach()"),
     {"test_hand_computed", "test_baseline_is_subtracted"}),
    # -------------------------------------------------- non-answers (ALL: every check fails)
    ("reward_to_go", "reward_to_go left empty (returns None)", """
        def reward_to_go(rewards, terminated, truncated, next_values, gamma):
            pass
        """, ALL),
    ("reward_to_go", "reward_to_go returns the rewards", """
        def reward_to_go(rewards, terminated, truncated, next_values, gamma):
            return rewards.clone()
        """, ALL),
    ("reward_to_go", "reward_to_go returns zeros", """
        def reward_to_go(rewards, terminated, truncated, next_values, gamma):
            return torch.zeros_like(rewards)
        """, ALL),
    ("reinforce_loss", "reinforce_loss returns nan", """
        def reinforce_loss(log_probs, weights):
            return float("nan") * log_probs.mean()
        """, ALL),
    ("reinforce_loss", "reinforce_loss zero times everything", """
        def reinforce_loss(log_probs, weights):
            return 0 * log_probs.mean()
        """, ALL),
    ("normalized_advantages", "normalized_advantages returns zeros", """
        def normalized_advantages(returns, baseline, eps=1e-8):
            return torch.zeros_like(returns)
        """, ALL),
    ("normalized_advantages", "normalized_advantages hands the returns back", """
        def normalized_advantages(returns, baseline, eps=1e-8):
            return returns.detach().clone()
        """, ALL),
]

CORRECT = [
    ("reward_to_go", """
        def reward_to_go(rewards, terminated, truncated, next_values, gamma):
            # tensors all the way: the carry is cut by (1 - terminated) and (1 - truncated), and a truncated
            # step adds its bootstrap
            with torch.no_grad():
                returns = torch.empty_like(rewards)
                carry = torch.tensor(0.0)
                for t in range(len(rewards) - 1, -1, -1):
                    alive = (1 - terminated[t]) * (1 - truncated[t])
                    carry = rewards[t] + gamma * (alive * carry + truncated[t] * next_values[t])
                    returns[t] = carry
            return returns
        """),
    ("reinforce_loss", """
        def reinforce_loss(log_probs, weights):
            w = weights.detach()
            return -torch.dot(w, log_probs) / log_probs.shape[0]
        """),
    ("normalized_advantages", """
        def normalized_advantages(returns, baseline, eps=1e-8):
            adv = (returns - baseline).detach()
            std, mean = torch.std_mean(adv, correction=0)  # the population std is fine too
            return (adv - mean) / (std + eps)
        """),
]

# -------------------------------------------------- gradient flow whatever the inputs arrive with; the float32 rule
DETAILS |= {"reward_to_go in float64 (a float64 accumulator)", "normalized_advantages in float64"}
BUGS += [
    ("reward_to_go", "reward_to_go in float64 (a float64 accumulator)",
     _rtg().replace("torch.tensor(returns, dtype=torch.float32)", "torch.tensor(returns, dtype=torch.float64)"),
     {"test_float32"}),
    ("normalized_advantages", "only the baseline detached: returns that carry a gradient pass it on",
     _adv(advantages="returns - baseline.detach()"), {"test_no_gradient_into_the_baseline"}),
    ("normalized_advantages", "normalized_advantages in float64", _adv(advantages="(returns - baseline).detach().double()"),
     {"test_float32"}),
]
CORRECT += [
    ("reward_to_go", """
        def reward_to_go(rewards, terminated, truncated, next_values, gamma):
            # NumPy in float64, cast back to float32 at the end
            r, d, c, v = (x.detach().cpu().numpy().astype(np.float64) for x in (rewards, terminated, truncated, next_values))
            out = np.zeros_like(r)
            running = 0.0
            for t in range(len(r) - 1, -1, -1):
                if d[t]:
                    running = 0.0
                elif c[t]:
                    running = v[t]
                running = r[t] + gamma * running
                out[t] = running
            return torch.from_numpy(out).float()
        """),
    ("normalized_advantages", """
        def normalized_advantages(returns, baseline, eps=1e-8):
            with torch.no_grad():  # Spinning Up-like: everything under no_grad, then standardise
                adv = returns - baseline
                return (adv - adv.mean()) / (adv.std() + eps)
        """),
]
