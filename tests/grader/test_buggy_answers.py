"""Realistic wrong answers are caught by the check that names the mistake, and
correct answers written differently from solutions/ get full marks.

Notebooks 01-02 list their cases here; later notebooks each have a module
``buggy_nbNN.py`` next to this file defining ``NOTEBOOK``, ``PRELUDE`` (the
imports a submission would have), ``BUGS`` as ``(exercise, what is wrong,
source, checks that must fail -- or ``ALL``: every check, for a non-answer that must score 0)``,
``CORRECT`` as ``(exercise, source)`` and, optionally, ``DETAILS``: the bugs that are wrong in a
detail, not in the equation, and ``MUST_SAY``: for a bug, what the feedback of a failed check must say.

The rule of partial credit (grader/judging/runner.py: partial_credit), tested over every bug case: a bug is
a wrong equation unless ``DETAILS`` names it, and a wrong equation keeps at most half of its
exercise's points (at least one check of the equation catches it); a detail is caught by property
checks alone, every check of the equation passing; a correct alternative keeps full marks.
"""

import importlib
import textwrap
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from grader.authoring.registry import load_suite, suite_keys
from grader.judging.runner import grade

PRELUDES = {"01_mdp": "import numpy as np\n\n", "02_tabular_q_learning": "import numpy as np\n\n"}

# In place of the set of checks that must fail: every check of the exercise must fail, so that it scores 0.
# For non-answers (an empty body, nan, zeros, the input handed back): not a single point, from any check.
ALL = "ALL"

# (notebook, exercise, what is wrong, source, checks that must fail, or ALL)
BUGS = [
    ("01_mdp", "policy_evaluation", "terminal states not masked", """
        def policy_evaluation(mdp, policy, tol=1e-10):
            V = np.zeros(mdp.n_states)
            while True:
                V_new = np.sum(policy * (mdp.R + mdp.gamma * mdp.P @ V), axis=1)
                if np.max(np.abs(V_new - V)) < tol:
                    return V_new
                V = V_new
        """, {"test_terminal_states", "test_hand_computed_two_state", "test_hand_computed_stochastic_policy"}),
    ("01_mdp", "policy_evaluation", "max over actions instead of the policy's average", """
        def policy_evaluation(mdp, policy, tol=1e-10):
            V = np.zeros(mdp.n_states)
            for _ in range(10000):
                V = np.where(mdp.terminal, 0, (mdp.R + mdp.gamma * mdp.P @ V).max(axis=1))
            return V
        """, {"test_hand_computed_stochastic_policy", "test_matches_exact_solution_on_random_mdps",
              "test_frozen_lake_uniform_policy"}),
    ("01_mdp", "bellman_optimality_backup", "mean over actions instead of max", """
        def bellman_optimality_backup(mdp, V):
            V = np.where(mdp.terminal, 0, V)
            return np.where(mdp.terminal, 0, (mdp.R + mdp.gamma * mdp.P @ V).mean(axis=1))
        """, {"test_hand_computed_backup", "test_matches_definition_on_random_mdps", "test_labyrinth_value_table"}),
    ("01_mdp", "bellman_optimality_backup", "bootstraps from terminal states", """
        def bellman_optimality_backup(mdp, V):
            return np.where(mdp.terminal, 0, (mdp.R + mdp.gamma * mdp.P @ V).max(axis=1))
        """, {"test_terminal_states"}),
    ("01_mdp", "bellman_optimality_backup", "no terminal masking at all", """
        def bellman_optimality_backup(mdp, V):
            return (mdp.R + mdp.gamma * mdp.P @ V).max(axis=1)
        """, {"test_hand_computed_backup", "test_terminal_states"}),
    ("01_mdp", "bellman_optimality_backup", "updates V in place", """
        def bellman_optimality_backup(mdp, V):
            V[mdp.terminal] = 0
            V[:] = np.where(mdp.terminal, 0, (mdp.R + mdp.gamma * mdp.P @ V).max(axis=1))
            return V
        """, {"test_input_untouched"}),
    ("01_mdp", "greedy_policy", "ignores the reward (argmax of expected next value)", """
        def greedy_policy(mdp, V):
            return np.argmax(mdp.P @ np.where(mdp.terminal, 0, V), axis=1)
        """, {"test_reward_counts", "test_optimal_on_random_mdps"}),
    ("01_mdp", "greedy_policy", "argmax over the wrong axis", """
        def greedy_policy(mdp, V):
            return np.argmax(mdp.R + mdp.gamma * mdp.P @ V, axis=0)
        """, {"test_hand_computed", "test_optimal_on_random_mdps"}),
    ("02_tabular_q_learning", "epsilon_greedy", "explores only among the non-greedy actions", """
        def epsilon_greedy(q_values, epsilon, rng):
            best = int(np.argmax(q_values))
            if rng.random() < epsilon:
                others = [a for a in range(len(q_values)) if a != best]
                return int(rng.choice(others))
            return best
        """, {"test_frequencies", "test_ties_broken_at_random"}),
    ("02_tabular_q_learning", "epsilon_greedy", "uses the global np.random", """
        def epsilon_greedy(q_values, epsilon, rng):
            if np.random.random() < epsilon:
                return int(np.random.randint(len(q_values)))
            best = np.flatnonzero(q_values == q_values.max())
            return int(np.random.choice(best))
        """, {"test_uses_the_given_rng"}),
    ("02_tabular_q_learning", "q_learning_update", "done = terminated or truncated", """
        def q_learning_update(Q, t, alpha, gamma):
            done = t.terminated or t.truncated
            target = t.reward + (0.0 if done else gamma * Q[t.next_state].max())
            delta = target - Q[t.state, t.action]
            Q[t.state, t.action] += alpha * delta
            return float(delta)
        """, {"test_truncated_still_bootstraps", "test_matches_reference_on_random_transitions"}),
    ("02_tabular_q_learning", "q_learning_update", "missing discount", """
        def q_learning_update(Q, t, alpha, gamma):
            target = t.reward + (0.0 if t.terminated else Q[t.next_state].max())
            delta = target - Q[t.state, t.action]
            Q[t.state, t.action] += alpha * delta
            return float(delta)
        """, {"test_hand_computed", "test_matches_reference_on_random_transitions"}),
    ("02_tabular_q_learning", "q_learning_update", "returns the TD error after the update", """
        def q_learning_update(Q, t, alpha, gamma):
            target = t.reward + (0.0 if t.terminated else gamma * Q[t.next_state].max())
            Q[t.state, t.action] += alpha * (target - Q[t.state, t.action])
            return float(target - Q[t.state, t.action])
        """, {"test_hand_computed", "test_in_place_single_entry"}),
    ("02_tabular_q_learning", "q_learning_update", "updates a copy, not Q itself", """
        def q_learning_update(Q, t, alpha, gamma):
            Q = Q.copy()
            target = t.reward + (0.0 if t.terminated else gamma * Q[t.next_state].max())
            delta = target - Q[t.state, t.action]
            Q[t.state, t.action] += alpha * delta
            return float(delta)
        """, {"test_in_place_single_entry", "test_learns_optimal_cliff_path"}),
    ("02_tabular_q_learning", "sarsa_update", "Q-learning's max instead of the next action", """
        def sarsa_update(Q, t, next_action, alpha, gamma):
            target = t.reward + (0.0 if t.terminated else gamma * Q[t.next_state].max())
            delta = target - Q[t.state, t.action]
            Q[t.state, t.action] += alpha * delta
            return float(delta)
        """, {"test_uses_next_action_not_max", "test_learns_safe_cliff_path"}),
    ("02_tabular_q_learning", "sarsa_update", "never stops the bootstrap", """
        def sarsa_update(Q, t, next_action, alpha, gamma):
            delta = t.reward + gamma * Q[t.next_state, next_action] - Q[t.state, t.action]
            Q[t.state, t.action] += alpha * delta
            return float(delta)
        """, {"test_terminated_vs_truncated"}),
    # ------------------- wrong in the idea, yet kept most of their points before the rule of partial credit (#29)
    ("01_mdp", "policy_evaluation", "a fixed number of sweeps instead of the tolerance", """
        def policy_evaluation(mdp, policy, tol=1e-10):
            V = np.zeros(mdp.n_states)
            for _ in range(100):
                V = np.where(mdp.terminal, 0.0, np.sum(policy * (mdp.R + mdp.gamma * mdp.P @ V), axis=1))
            return V
        """, {"test_matches_exact_solution_on_random_mdps"}),
    ("01_mdp", "policy_evaluation", "terminal values zeroed only at the end", """
        def policy_evaluation(mdp, policy, tol=1e-10):
            V = np.zeros(mdp.n_states)
            while True:
                V_new = np.sum(policy * (mdp.R + mdp.gamma * mdp.P @ V), axis=1)
                if np.max(np.abs(V_new - V)) < tol:
                    return np.where(mdp.terminal, 0.0, V_new)
                V = V_new
        """, {"test_terminal_states", "test_hand_computed_stochastic_policy"}),
    ("01_mdp", "bellman_optimality_backup", "Gauss-Seidel: each state backed up from the values already updated", """
        def bellman_optimality_backup(mdp, V):
            V = np.where(mdp.terminal, 0.0, V)
            for s in range(mdp.n_states):
                V[s] = 0.0 if mdp.terminal[s] else np.max(mdp.R[s] + mdp.gamma * mdp.P[s] @ V)
            return V
        """, {"test_matches_definition_on_random_mdps", "test_terminal_states"}),
    ("01_mdp", "greedy_policy", "one-step lookahead without the discount", """
        def greedy_policy(mdp, V):
            V = np.where(mdp.terminal, 0.0, V)
            return np.where(mdp.terminal, 0, np.argmax(mdp.R + mdp.P @ V, axis=1)).astype(np.int64)
        """, {"test_hand_computed"}),
    ("02_tabular_q_learning", "sarsa_update", "bootstraps when terminated and truncated together", """
        def sarsa_update(Q, t, next_action, alpha, gamma):
            stop = t.terminated and not t.truncated
            delta = t.reward + (0.0 if stop else gamma * Q[t.next_state, next_action]) - Q[t.state, t.action]
            Q[t.state, t.action] += alpha * delta
            return float(delta)
        """, {"test_terminated_vs_truncated", "test_matches_reference_on_random_transitions"}),
    # -------------------------------------------------- non-answers (ALL: every check fails)
    ("01_mdp", "policy_evaluation", "policy_evaluation left empty (returns None)", """
        def policy_evaluation(mdp, policy, tol=1e-10):
            pass
        """, ALL),
    ("01_mdp", "policy_evaluation", "policy_evaluation returns nan", """
        def policy_evaluation(mdp, policy, tol=1e-10):
            return np.full(mdp.n_states, np.nan)
        """, ALL),
    ("01_mdp", "policy_evaluation", "policy_evaluation returns zeros", """
        def policy_evaluation(mdp, policy, tol=1e-10):
            return np.zeros(mdp.n_states)
        """, ALL),
    ("01_mdp", "bellman_optimality_backup", "bellman_optimality_backup left empty (returns None)", """
        def bellman_optimality_backup(mdp, V):
            pass
        """, ALL),
    ("01_mdp", "bellman_optimality_backup", "bellman_optimality_backup returns nan", """
        def bellman_optimality_backup(mdp, V):
            return np.full(mdp.n_states, np.nan)
        """, ALL),
    ("01_mdp", "bellman_optimality_backup", "bellman_optimality_backup returns zeros", """
        def bellman_optimality_backup(mdp, V):
            return np.zeros_like(V)
        """, ALL),
    ("01_mdp", "greedy_policy", "greedy_policy left empty (returns None)", """
        def greedy_policy(mdp, V):
            pass
        """, ALL),
    ("01_mdp", "greedy_policy", "greedy_policy returns action 0 everywhere", """
        def greedy_policy(mdp, V):
            return np.zeros(mdp.n_states, dtype=int)
        """, ALL),
    ("01_mdp", "greedy_policy", "greedy_policy returns V (values, not actions)", """
        def greedy_policy(mdp, V):
            return V
        """, ALL),
    # -------------------------------------------------- non-answers (ALL: every check fails)
    ("02_tabular_q_learning", "epsilon_greedy", "epsilon_greedy left empty (returns None)", """
        def epsilon_greedy(q_values, epsilon, rng):
            pass
        """, ALL),
    ("02_tabular_q_learning", "epsilon_greedy", "epsilon_greedy returns nan", """
        def epsilon_greedy(q_values, epsilon, rng):
            return float("nan")
        """, ALL),
    ("02_tabular_q_learning", "epsilon_greedy", "epsilon_greedy returns action 0 always", """
        def epsilon_greedy(q_values, epsilon, rng):
            return 0
        """, ALL),
    ("02_tabular_q_learning", "q_learning_update", "q_learning_update left empty (returns None)", """
        def q_learning_update(Q, t, alpha, gamma):
            pass
        """, ALL),
    ("02_tabular_q_learning", "q_learning_update", "q_learning_update writes and returns nan", """
        def q_learning_update(Q, t, alpha, gamma):
            Q[t.state, t.action] = np.nan
            return float("nan")
        """, ALL),
    ("02_tabular_q_learning", "q_learning_update", "q_learning_update returns 0 and updates nothing", """
        def q_learning_update(Q, t, alpha, gamma):
            return 0.0
        """, ALL),
    ("02_tabular_q_learning", "sarsa_update", "sarsa_update left empty (returns None)", """
        def sarsa_update(Q, t, next_action, alpha, gamma):
            pass
        """, ALL),
    ("02_tabular_q_learning", "sarsa_update", "sarsa_update writes and returns nan", """
        def sarsa_update(Q, t, next_action, alpha, gamma):
            Q[t.state, t.action] = np.nan
            return float("nan")
        """, ALL),
    ("02_tabular_q_learning", "sarsa_update", "sarsa_update returns 0 and updates nothing", """
        def sarsa_update(Q, t, next_action, alpha, gamma):
            return 0.0
        """, ALL),
]

# Right in the equation, wrong in a detail (see the module docstring); every other bug is a wrong equation.
DETAILS = {"02_tabular_q_learning": {"uses the global np.random"}}

# Correct answers in another style than solutions/ (loops, other tie-breaking code).
CORRECT = [
    ("01_mdp", "policy_evaluation", """
        def policy_evaluation(mdp, policy, tol=1e-10):
            S, A = mdp.R.shape
            V = [0.0] * S
            while True:
                delta, new = 0.0, list(V)
                for s in range(S):
                    if mdp.terminal[s]:
                        continue
                    v = 0.0
                    for a in range(A):
                        nxt = sum(mdp.P[s, a, s2] * V[s2] for s2 in range(S) if not mdp.terminal[s2])
                        v += policy[s, a] * (mdp.R[s, a] + mdp.gamma * nxt)
                    delta = max(delta, abs(v - V[s]))
                    new[s] = v
                V = new
                if delta < tol:
                    return np.array(V)
        """),
    ("01_mdp", "greedy_policy", """
        def greedy_policy(mdp, V):
            V = V * ~mdp.terminal
            q = np.einsum("sat,t->sa", mdp.P, V) * mdp.gamma + mdp.R
            out = q.argmax(1)
            out[mdp.terminal] = 0
            return out
        """),
    ("02_tabular_q_learning", "epsilon_greedy", """
        def epsilon_greedy(q_values, epsilon, rng):
            n = len(q_values)
            if rng.uniform() < epsilon:
                return int(rng.integers(0, n))
            best = [a for a in range(n) if q_values[a] == max(q_values)]
            return int(best[rng.integers(len(best))])
        """),
    ("02_tabular_q_learning", "sarsa_update", """
        def sarsa_update(Q, t, next_action, alpha, gamma):
            s, a, r, s2, terminated, _ = t
            old = Q[s, a]
            Q[s, a] = (1 - alpha) * old + alpha * (r + (0 if terminated else gamma * Q[s2, next_action]))
            return (Q[s, a] - old) / alpha
        """),
]


for _module in sorted(Path(__file__).parent.glob("buggy_nb*.py")):
    _cases = importlib.import_module(_module.stem)
    PRELUDES[_cases.NOTEBOOK] = _cases.PRELUDE
    BUGS += [(_cases.NOTEBOOK, *case) for case in _cases.BUGS]
    CORRECT += [(_cases.NOTEBOOK, *case) for case in _cases.CORRECT]
    DETAILS[_cases.NOTEBOOK] = set(getattr(_cases, "DETAILS", ()))


def test_every_exercise_of_every_suite_has_bug_cases():
    """A new notebook's suite gets its cases from a buggy_nbNN.py beside this file (found by name); an
    exercise with no wrong answer to catch is named here."""
    missing = [f"{key[2:]}: {ex}" for key in suite_keys() for ex in load_suite(key).exercises
               if not any(b[0] == key[2:] and b[1] == ex for b in BUGS)]
    assert not missing, f"exercises with no bug case (add them to tests/grader/buggy_nbNN.py): {missing}"


def test_details_name_bugs():
    names = {(b[0], b[2]) for b in BUGS}
    assert all((nb, bug) in names for nb, bugs in DETAILS.items() for bug in bugs)


# What the feedback of a public check must say about a bug (the student reads it in the notebook's check()).
MUST_SAY = {"terminal states not masked": "state 1 is terminal", "no terminal masking at all": "state 1 is terminal"}
for _module in sorted(Path(__file__).parent.glob("buggy_nb*.py")):
    MUST_SAY.update(getattr(importlib.import_module(_module.stem), "MUST_SAY", {}))
SAYING = [(n, e, bug, src, MUST_SAY[bug]) for n, e, bug, src, _ in BUGS if bug in MUST_SAY]



@pytest.fixture(scope="class")
def graded(request, tmp_path_factory):
    """The reports of every case of this class (one notebook's) that the session selected, graded up front
    two at a time: each case runs in its own worker process, so two cores grade two cases at once. One
    class per notebook, so that pytest-xdist's ``--dist loadscope`` spreads the notebooks over its
    workers. (Session items from elsewhere, nbval's notebook cells among them, have no ``cls``.)"""
    sources = {(p["notebook"], p["exercise"], p["source"]) for item in request.session.items
               if getattr(item, "cls", None) is request.cls and hasattr(item, "callspec")
               for p in [item.callspec.params]}
    root = tmp_path_factory.mktemp("submissions")

    def grade_case(i_case):
        i, (notebook, exercise, source) = i_case
        path = root / str(i) / f"{notebook}.py"
        path.parent.mkdir()
        path.write_text(PRELUDES[notebook] + textwrap.dedent(source))
        report = grade(path, jobs=1)
        return (notebook, exercise, source), next(e for e in report.exercises if e.name == exercise)

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(pool.map(grade_case, enumerate(sorted(sources))))


class NotebookCases:
    """The tests of one notebook's cases (``NOTEBOOK``); parametrized by :func:`pytest_generate_tests`.
    Not collected itself: ``TestNbNN`` below are its subclasses, one per notebook."""
    NOTEBOOK: str

    def test_bug_is_caught_by_the_check_that_names_it(self, graded, notebook, exercise, bug, source, must_fail):
        ex = graded[notebook, exercise, source]
        failed = {c.name for c in ex.checks if c.status != "passed"}
        if must_fail == ALL:  # a non-answer: not a single point, from any check
            passed = {c.name for c in ex.checks} - failed
            assert not passed and ex.points == 0, f"{bug}: expected every check to fail, passed: {passed}"
        else:
            assert must_fail <= failed, f"{bug}: expected {must_fail} to fail, failed: {failed}"
        assert ex.points < load_suite("nb" + notebook).points_for(exercise)
        assert all(c.feedback for c in ex.checks if c.status != "passed")

    def test_a_wrong_equation_keeps_at_most_half(self, graded, notebook, exercise, bug, source, must_fail):
        """The rule of partial credit; and a bug declared a detail is one: no check of the equation fails."""
        ex = graded[notebook, exercise, source]
        suite = load_suite("nb" + notebook)
        equation = set(suite.equation_checks_for(exercise))
        wrong = {c.name for c in ex.checks if c.status != "passed"} & equation
        if bug in DETAILS.get(notebook, ()):
            assert not wrong, f"{bug}: declared a detail, but checks of the equation fail: {wrong}"
            return
        half = suite.points_for(exercise) / 2
        assert wrong, f"{bug}: a wrong equation that passes every check of the equation ({ex.points:g} points)"
        assert ex.points <= half + 1e-9, f"{bug}: {ex.points:g} points, more than half ({half:g})"
        assert not [c.name for c in ex.checks if c.name not in equation and c.points > 0]

    def test_feedback_names_the_mistake(self, graded, notebook, exercise, bug, source, text):
        ex = graded[notebook, exercise, source]
        feedback = [c.feedback for c in ex.checks if c.status != "passed" and text in c.feedback]
        assert feedback, f"{bug}: no check's feedback says {text!r}: {[c.feedback for c in ex.checks]}"

    def test_correct_alternative_gets_full_marks(self, graded, notebook, exercise, source):
        ex = graded[notebook, exercise, source]
        assert ex.points == load_suite("nb" + notebook).points_for(exercise), [c.feedback for c in ex.checks]


# Each test's cases, by notebook: (argument names, cases, the id of a case). The ids start with nbNN, so
# that -k nb07 selects a notebook's cases.
def _bug_id(bug) -> str:
    return f"nb{bug[0][:2]}-{bug[2]}"


PARAMETERS = {
    "test_bug_is_caught_by_the_check_that_names_it": ("notebook, exercise, bug, source, must_fail", BUGS, _bug_id),
    "test_a_wrong_equation_keeps_at_most_half": ("notebook, exercise, bug, source, must_fail", BUGS, _bug_id),
    "test_feedback_names_the_mistake": ("notebook, exercise, bug, source, text", SAYING, _bug_id),
    "test_correct_alternative_gets_full_marks": ("notebook, exercise, source", CORRECT,
                                                 lambda c: f"nb{c[0][:2]}-{c[1]}-alternative"),
}


def pytest_generate_tests(metafunc):
    notebook = getattr(metafunc.cls, "NOTEBOOK", None)
    if notebook is not None:
        names, cases, case_id = PARAMETERS[metafunc.function.__name__]
        mine = [c for c in cases if c[0] == notebook]
        metafunc.parametrize(names, mine, ids=[case_id(c) for c in mine])


for _notebook in sorted({b[0] for b in BUGS}):
    _name = f"TestNb{_notebook[:2]}"
    # A test with no case for this notebook is left out (None is not collected), not run over an empty set.
    _empty = {test: None for test, (_, cases, _) in PARAMETERS.items() if not any(c[0] == _notebook for c in cases)}
    globals()[_name] = type(_name, (NotebookCases,), {"NOTEBOOK": _notebook, "__doc__": f"The cases of {_notebook}.", **_empty})
