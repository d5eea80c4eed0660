"""course/dqn.py: the DQN agent calls the student's functions on the replay loop's schedule."""

from dataclasses import replace

from course.dqn import DQN_LOOP, train_dqn
from solutions import nb03_dqn


def test_dqn_loop_calls_the_students_functions_on_schedule():
    calls = {"target": 0, "loss": 0, "epsilon": 0}

    def counting(name, fn):
        def wrapped(*args):
            calls[name] += 1
            return fn(*args)
        return wrapped

    loop = replace(DQN_LOOP, total_steps=300, learning_starts=100, train_every=2, eval_every=150, eval_episodes=1)
    result = train_dqn("CartPole-v1", target=counting("target", nb03_dqn.dqn_target),
                       loss=counting("loss", nb03_dqn.dqn_loss), epsilon=counting("epsilon", nb03_dqn.linear_epsilon),
                       loop=loop, seed=0, show_progress=False)
    assert calls == {"target": 100, "loss": 100, "epsilon": 200}  # epsilon: once per step after the warm-up
    assert result.eval_steps.tolist() == [150, 300] and len(result.logs["loss"]) == 100
    assert result.episode_ends[-1] <= 300 and len(result.episode_returns) == len(result.episode_ends)
