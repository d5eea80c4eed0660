"""Realistic wrong answers for notebook 03 (DQN), each with the checks that must
catch it, and correct answers written differently from solutions/nb03_dqn.py.
Collected by test_buggy_answers.py."""

NOTEBOOK = "03_dqn"
PRELUDE = "import numpy as np\nimport torch\nimport torch.nn.functional as F\n\n"

ALL = "ALL"  # in place of the checks that must fail: every check must, the exercise scores 0 (a non-answer)

# (exercise, what is wrong, source, checks that must fail, or ALL)
BUGS = [
    # ------------------------------------------------------------------ linear_epsilon
    ("linear_epsilon", "exponential decay that never reaches eps_end", """
        def linear_epsilon(step, eps_start, eps_end, decay_steps):
            return eps_end + (eps_start - eps_end) * np.exp(-step / decay_steps)
        """, {"test_endpoints", "test_midpoint", "test_flat_after_decay", "test_matches_reference"}),
    ("linear_epsilon", "geometric decay from eps_start to eps_end", """
        def linear_epsilon(step, eps_start, eps_end, decay_steps):
            return max(eps_end, eps_start * (eps_end / eps_start) ** (step / decay_steps))
        """, {"test_midpoint", "test_matches_reference"}),
    ("linear_epsilon", "no clip: keeps falling below eps_end", """
        def linear_epsilon(step, eps_start, eps_end, decay_steps):
            return eps_start - (eps_start - eps_end) * step / decay_steps
        """, {"test_stays_at_eps_end", "test_flat_after_decay", "test_monotone_and_bounded"}),
    ("linear_epsilon", "integer division step // decay_steps", """
        def linear_epsilon(step, eps_start, eps_end, decay_steps):
            fraction = min(step // decay_steps, 1)
            return eps_start + fraction * (eps_end - eps_start)
        """, {"test_midpoint", "test_matches_reference"}),
    # ------------------------------------------------------------------ dqn_target
    ("dqn_target", "max over the batch axis (dim=0)", """
        def dqn_target(target_net, batch, gamma):
            with torch.no_grad():
                next_value = target_net(batch.next_obs).max(dim=0).values
                return batch.reward + gamma * (1 - batch.terminated) * next_value
        """, {"test_hand_computed", "test_matches_reference_on_cartpole"}),
    ("dqn_target", "max with keepdim=True: (B, 1) broadcasts to (B, B)", """
        def dqn_target(target_net, batch, gamma):
            with torch.no_grad():
                next_value = target_net(batch.next_obs).max(dim=1, keepdim=True).values
                return batch.reward + gamma * (1 - batch.terminated) * next_value
        """, {"test_hand_computed", "test_matches_reference_on_cartpole"}),
    ("dqn_target", "done = terminated or truncated masks the bootstrap", """
        def dqn_target(target_net, batch, gamma):
            done = torch.logical_or(batch.terminated.bool(), batch.truncated.bool()).float()
            with torch.no_grad():
                return batch.reward + gamma * (1 - done) * target_net(batch.next_obs).max(dim=1).values
        """, {"test_hand_computed", "test_terminated_vs_truncated"}),
    ("dqn_target", "(1 - truncated) instead of (1 - terminated)", """
        def dqn_target(target_net, batch, gamma):
            with torch.no_grad():
                return batch.reward + gamma * (1 - batch.truncated) * target_net(batch.next_obs).max(1)[0]
        """, {"test_hand_computed", "test_terminated_vs_truncated"}),
    ("dqn_target", "DQN target without the discount gamma", """
        def dqn_target(target_net, batch, gamma):
            with torch.no_grad():
                return batch.reward + (1 - batch.terminated) * target_net(batch.next_obs).max(1).values
        """, {"test_hand_computed", "test_matches_reference_on_cartpole"}),
    ("dqn_target", "DQN target without torch.no_grad(): y requires grad", """
        def dqn_target(target_net, batch, gamma):
            return batch.reward + gamma * (1 - batch.terminated) * target_net(batch.next_obs).max(1).values
        """, {"test_no_gradient_into_target_net"}),
    ("dqn_target", "bootstraps from obs instead of next_obs", """
        def dqn_target(target_net, batch, gamma):
            with torch.no_grad():
                return batch.reward + gamma * (1 - batch.terminated) * target_net(batch.obs).max(1).values
        """, {"test_hand_computed", "test_matches_reference_on_cartpole", "test_uses_only_target_net_and_next_states"}),
    # ------------------------------------------------------------------ double_dqn_target
    ("double_dqn_target", "evaluates a* with the online network", """
        def double_dqn_target(online_net, target_net, batch, gamma):
            with torch.no_grad():
                q_next = online_net(batch.next_obs)
                best = q_next.argmax(dim=1, keepdim=True)
                return batch.reward + gamma * (1 - batch.terminated) * q_next.gather(1, best).squeeze(1)
        """, {"test_hand_computed", "test_select_online_evaluate_target"}),
    ("double_dqn_target", "selects a* with the target network (plain DQN)", """
        def double_dqn_target(online_net, target_net, batch, gamma):
            with torch.no_grad():
                q_next = target_net(batch.next_obs)
                best = q_next.argmax(dim=1, keepdim=True)
                return batch.reward + gamma * (1 - batch.terminated) * q_next.gather(1, best).squeeze(1)
        """, {"test_hand_computed", "test_select_online_evaluate_target"}),
    ("double_dqn_target", "roles swapped: selects with target, evaluates with online", """
        def double_dqn_target(online_net, target_net, batch, gamma):
            with torch.no_grad():
                best = target_net(batch.next_obs).argmax(dim=1, keepdim=True)
                value = online_net(batch.next_obs).gather(1, best).squeeze(1)
                return batch.reward + gamma * (1 - batch.terminated) * value
        """, {"test_hand_computed", "test_select_online_evaluate_target"}),
    ("double_dqn_target", "Double DQN target masked with done = terminated or truncated", """
        def double_dqn_target(online_net, target_net, batch, gamma):
            done = torch.clamp(batch.terminated + batch.truncated, max=1.0)
            with torch.no_grad():
                best = online_net(batch.next_obs).argmax(dim=1, keepdim=True)
                value = target_net(batch.next_obs).gather(1, best).squeeze(1)
                return batch.reward + gamma * (1 - done) * value
        """, {"test_hand_computed", "test_terminated_vs_truncated"}),
    ("double_dqn_target", "Double DQN target without torch.no_grad()", """
        def double_dqn_target(online_net, target_net, batch, gamma):
            best = online_net(batch.next_obs).argmax(dim=1, keepdim=True)
            value = target_net(batch.next_obs).gather(1, best).squeeze(1)
            return batch.reward + gamma * (1 - batch.terminated) * value
        """, {"test_no_gradient_through_target"}),
    ("double_dqn_target", "Double DQN argmax over the batch axis (dim=0)", """
        def double_dqn_target(online_net, target_net, batch, gamma):
            with torch.no_grad():
                best = online_net(batch.next_obs).argmax(dim=0, keepdim=True)
                value = target_net(batch.next_obs).gather(1, best).squeeze(1)
                return batch.reward + gamma * (1 - batch.terminated) * value
        """, {"test_hand_computed", "test_matches_reference_on_cartpole"}),
    # ------------------------------------------------------------------ dqn_loss
    ("dqn_loss", "mean squared error instead of Huber", """
        def dqn_loss(q_net, batch, y):
            q = q_net(batch.obs).gather(1, batch.action.unsqueeze(1)).squeeze(1)
            return F.mse_loss(q, y)
        """, {"test_hand_computed", "test_huber_not_mse"}),
    ("dqn_loss", "regresses max_a Q(s, a) instead of Q(s, a_taken)", """
        def dqn_loss(q_net, batch, y):
            return F.smooth_l1_loss(q_net(batch.obs).max(dim=1).values, y)
        """, {"test_hand_computed", "test_uses_value_of_action_taken"}),
    ("dqn_loss", "gather along the batch axis (dim=0)", """
        def dqn_loss(q_net, batch, y):
            q = q_net(batch.obs).gather(0, batch.action.unsqueeze(0)).squeeze(0)
            return F.smooth_l1_loss(q, y)
        """, {"test_hand_computed", "test_uses_value_of_action_taken"}),
    ("dqn_loss", "all actions of the batch as columns: a (B, B) matrix", """
        def dqn_loss(q_net, batch, y):
            return F.smooth_l1_loss(q_net(batch.obs)[:, batch.action], y)
        """, {"test_hand_computed", "test_uses_value_of_action_taken"}),
    ("dqn_loss", "sum over the batch instead of the mean", """
        def dqn_loss(q_net, batch, y):
            q = q_net(batch.obs).gather(1, batch.action.unsqueeze(1)).squeeze(1)
            return F.smooth_l1_loss(q, y, reduction="sum")
        """, {"test_hand_computed", "test_matches_reference_value_and_gradient"}),
    ("dqn_loss", "returns loss.item(), a float", """
        def dqn_loss(q_net, batch, y):
            q = q_net(batch.obs).gather(1, batch.action.unsqueeze(1)).squeeze(1)
            return F.smooth_l1_loss(q, y).item()
        """, {"test_hand_computed", "test_scalar_and_gradient_reaches_q_net"}),
    ("dqn_loss", "computes Q(s, a) under torch.no_grad()", """
        def dqn_loss(q_net, batch, y):
            with torch.no_grad():
                q = q_net(batch.obs).gather(1, batch.action.unsqueeze(1)).squeeze(1)
                return F.smooth_l1_loss(q, y)
        """, {"test_hand_computed", "test_scalar_and_gradient_reaches_q_net"}),
    # ------------------------------------------------------------------ prioritized_sampling
    ("prioritized_sampling", "weights not normalised by their maximum", """
        def prioritized_sampling(td_errors, alpha, beta, eps=1e-6):
            p = (np.abs(td_errors) + eps) ** alpha
            probs = p / p.sum()
            return probs, (len(td_errors) * probs) ** (-beta)
        """, {"test_hand_computed", "test_normalised", "test_weights_match_reference"}),
    ("prioritized_sampling", "no abs: negative TD errors give negative priorities", """
        def prioritized_sampling(td_errors, alpha, beta, eps=1e-6):
            p = (td_errors + eps) ** alpha
            probs = p / p.sum()
            weights = (len(td_errors) * probs) ** (-beta)
            return probs, weights / weights.max()
        """, {"test_hand_computed", "test_sign_does_not_matter"}),
    ("prioritized_sampling", "alpha applied again to the weights", """
        def prioritized_sampling(td_errors, alpha, beta, eps=1e-6):
            p = (np.abs(td_errors) + eps) ** alpha
            probs = p / p.sum()
            weights = (len(td_errors) * probs) ** (-beta * alpha)
            return probs, weights / weights.max()
        """, {"test_weights_match_reference"}),
    ("prioritized_sampling", "weights from the raw priorities, without alpha", """
        def prioritized_sampling(td_errors, alpha, beta, eps=1e-6):
            priorities = np.abs(td_errors) + eps
            probs = priorities ** alpha / np.sum(priorities ** alpha)
            weights = (len(td_errors) * priorities / priorities.sum()) ** (-beta)
            return probs, weights / weights.max()
        """, {"test_weights_match_reference"}),
    ("prioritized_sampling", "forgets eps: a zero TD error is never replayed", """
        def prioritized_sampling(td_errors, alpha, beta, eps=1e-6):
            p = np.abs(td_errors) ** alpha
            probs = p / p.sum()
            weights = (len(td_errors) * probs) ** (-beta)
            return probs, weights / weights.max()
        """, {"test_eps_inside_the_power", "test_probabilities_match_reference"}),
    ("prioritized_sampling", "eps added after the power", """
        def prioritized_sampling(td_errors, alpha, beta, eps=1e-6):
            p = np.abs(td_errors) ** alpha + eps
            probs = p / p.sum()
            weights = (len(td_errors) * probs) ** (-beta)
            return probs, weights / weights.max()
        """, {"test_eps_inside_the_power", "test_probabilities_match_reference"}),
    # -------------------------------------------------- non-answers (ALL: every check fails)
    ("linear_epsilon", "linear_epsilon left empty (returns None)", """
        def linear_epsilon(step, eps_start, eps_end, decay_steps):
            pass
        """, ALL),
    ("linear_epsilon", "linear_epsilon returns nan", """
        def linear_epsilon(step, eps_start, eps_end, decay_steps):
            return float("nan")
        """, ALL),
    ("linear_epsilon", "linear_epsilon returns eps_start for ever", """
        def linear_epsilon(step, eps_start, eps_end, decay_steps):
            return eps_start
        """, ALL),
    ("linear_epsilon", "linear_epsilon returns eps_end from the start", """
        def linear_epsilon(step, eps_start, eps_end, decay_steps):
            return eps_end
        """, ALL),
    ("dqn_target", "dqn_target left empty (returns None)", """
        def dqn_target(target_net, batch, gamma):
            pass
        """, ALL),
    ("dqn_target", "dqn_target returns nan", """
        def dqn_target(target_net, batch, gamma):
            return torch.full_like(batch.reward, float("nan"))
        """, ALL),
    ("dqn_target", "dqn_target returns zeros", """
        def dqn_target(target_net, batch, gamma):
            return torch.zeros_like(batch.reward)
        """, ALL),
    ("dqn_target", "dqn_target returns the rewards alone", """
        def dqn_target(target_net, batch, gamma):
            return batch.reward
        """, ALL),
    ("double_dqn_target", "double_dqn_target left empty (returns None)", """
        def double_dqn_target(online_net, target_net, batch, gamma):
            pass
        """, ALL),
    ("double_dqn_target", "double_dqn_target returns nan", """
        def double_dqn_target(online_net, target_net, batch, gamma):
            return torch.full_like(batch.reward, float("nan"))
        """, ALL),
    ("double_dqn_target", "double_dqn_target returns zeros", """
        def double_dqn_target(online_net, target_net, batch, gamma):
            return torch.zeros_like(batch.reward)
        """, ALL),
    ("dqn_loss", "dqn_loss left empty (returns None)", """
        def dqn_loss(q_net, batch, y):
            pass
        """, ALL),
    ("dqn_loss", "dqn_loss returns a nan scalar", """
        def dqn_loss(q_net, batch, y):
            return torch.tensor(float("nan"), requires_grad=True)
        """, ALL),
    ("dqn_loss", "dqn_loss returns a zero scalar", """
        def dqn_loss(q_net, batch, y):
            return torch.zeros((), requires_grad=True)
        """, ALL),
    ("prioritized_sampling", "prioritized_sampling left empty (returns None)", """
        def prioritized_sampling(td_errors, alpha, beta, eps=1e-6):
            pass
        """, ALL),
    ("prioritized_sampling", "prioritized_sampling returns nan", """
        def prioritized_sampling(td_errors, alpha, beta, eps=1e-6):
            nan = np.full(len(td_errors), np.nan)
            return nan, nan.copy()
        """, ALL),
    ("prioritized_sampling", "prioritized_sampling returns uniform probabilities and unit weights", """
        def prioritized_sampling(td_errors, alpha, beta, eps=1e-6):
            n = len(td_errors)
            return np.full(n, 1 / n), np.ones(n)
        """, ALL),
]

# Correct answers in another style than solutions/ (np.interp, torch.where, detach, manual Huber, ...).
CORRECT = [
    ("linear_epsilon", """
        def linear_epsilon(step, eps_start, eps_end, decay_steps):
            return float(np.interp(step, [0, decay_steps], [eps_start, eps_end]))
        """),
    ("dqn_target", """
        def dqn_target(target_net, batch, gamma):
            best_next = target_net(batch.next_obs).detach().max(dim=-1)[0]
            return torch.where(batch.terminated.bool(), batch.reward, batch.reward + gamma * best_next)
        """),
    ("double_dqn_target", """
        @torch.no_grad()
        def double_dqn_target(online_net, target_net, batch, gamma):
            a_star = online_net(batch.next_obs).argmax(-1)
            q_next = target_net(batch.next_obs)[torch.arange(len(a_star)), a_star]
            alive = 1.0 - batch.terminated
            return batch.reward + alive * gamma * q_next
        """),
    ("dqn_loss", """
        def dqn_loss(q_net, batch, y):
            q = q_net(batch.obs)
            q_sa = q[torch.arange(q.shape[0]), batch.action]
            err = (q_sa - y).abs()
            inside = torch.clamp(err, max=1.0)
            return (0.5 * inside ** 2 + (err - inside)).mean()
        """),
    ("dqn_loss", """
        def dqn_loss(q_net, batch, y):
            q_sa = q_net(batch.obs).gather(-1, batch.action[:, None])[:, 0]
            return torch.nn.HuberLoss(delta=1.0)(q_sa, y)
        """),
    ("prioritized_sampling", """
        def prioritized_sampling(td_errors, alpha, beta, eps=1e-6):
            p = np.power(np.abs(td_errors) + eps, alpha)
            P = p / np.sum(p)
            N = td_errors.shape[0]
            w = np.power(N * P, -beta)
            return P, w / np.power(N * P.min(), -beta)
        """),
]

# -------------------------------------------------- the float32 rule (a check of its own; the values still count)
DETAILS = {"the target in float64"}
BUGS += [
    ("dqn_target", "the target in float64", """
        def dqn_target(target_net, batch, gamma):
            with torch.no_grad():
                next_value = target_net(batch.next_obs).max(dim=1).values.double()
                return batch.reward.double() + gamma * (1 - batch.terminated.double()) * next_value
        """, {"test_float32"}),
]
CORRECT += [
    ("dqn_target", """
        def dqn_target(target_net, batch, gamma):
            # computed in float64, handed back in the batch's dtype
            with torch.no_grad():
                q_next = target_net(batch.next_obs).double().max(dim=1).values
                y = batch.reward.double() + gamma * (1.0 - batch.terminated.double()) * q_next
            return y.to(batch.reward.dtype)
        """),
]
