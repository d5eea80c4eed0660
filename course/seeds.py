"""Many seeds at once: ``run_seeds(train, seeds)`` runs ``train(seed)`` for each seed on every core.

A notebook's conclusions rest on several seeds, and a 64 x 64 network on a CPU is mostly
per-operation overhead, so one seed barely keeps one core busy. ``run_seeds`` forks one worker
per core (``COURSE_JOBS`` bounds it; ``COURSE_JOBS=1`` runs the seeds one after the other in this
process) and hands each worker whole seeds::

    results = run_seeds(lambda seed: train_a2c("CartPole-v1", advantages=gae_advantages,
                                               loss=a2c_loss, config=config, seed=seed), range(10))

What it promises:

* **The same numbers as one after the other.** Every seed starts from the global random state
  (Python's, NumPy's and torch's) that the caller had when it called ``run_seeds``, in a worker as
  in the sequential path, and runs with one torch thread; so a seed's result is bit for bit the
  one it gets with ``COURSE_JOBS=1`` (at one torch thread), whichever worker ran it and in which
  order. Either way the caller's random state is left as it was.
* **The notebook's own functions work.** Workers are forked, so ``train`` -- a lambda, a closure,
  a function defined in a cell -- is never pickled; results travel back with cloudpickle, which
  also carries an agent that holds the student's functions.
* **A failing seed says which, and where.** Its exception is re-raised here as :class:`SeedError`
  naming the seed and the line of the caller's code it came from, not as a pool's traceback.
* **No oversubscription.** Under pytest-xdist (which already uses the cores) the default is one
  job; where ``fork`` does not exist (Windows) the seeds run in this process.

Progress: one bar over the seeds (each worker's own training bar is off).
"""

from __future__ import annotations

import os
import random
import sys
import traceback
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TypeVar

import numpy as np

from course.progress import progress

T = TypeVar("T")
_COURSE_DIR = str(Path(__file__).resolve().parent)


class SeedError(RuntimeError):
    """``train(seed)`` raised; the message names the seed and the line of the caller's code."""

    def __init__(self, seed, message: str):
        super().__init__(message)
        self.seed = seed


def default_jobs(n_tasks: int | None = None) -> int:
    """``COURSE_JOBS`` if set, else 1 under pytest-xdist, else the cores this process may use;
    never more than ``n_tasks``."""
    env = os.environ.get("COURSE_JOBS", "").strip()
    if env:
        jobs = max(1, int(env))
    elif os.environ.get("PYTEST_XDIST_WORKER"):
        jobs = 1
    else:
        try:
            jobs = len(os.sched_getaffinity(0))
        except AttributeError:  # not Linux
            jobs = os.cpu_count() or 1
    return max(1, min(jobs, n_tasks)) if n_tasks is not None else max(1, jobs)


def _random_state() -> tuple:
    import torch

    return random.getstate(), np.random.get_state(), torch.random.get_rng_state()


def _set_random_state(state: tuple) -> None:
    import torch

    random.setstate(state[0])
    np.random.set_state(state[1])
    torch.random.set_rng_state(state[2])


def _where(exc: BaseException) -> str:
    """The line of the caller's code (not course/, not a library) that the exception passed through last."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__)
              if not f.filename.startswith((_COURSE_DIR, sys.prefix, sys.base_prefix)) and f.filename != __file__]
    if not frames:
        return ""
    f = frames[-1]
    where = "your cell" if "ipykernel" in f.filename or f.filename.startswith("<") else Path(f.filename).name
    return f" (line {f.lineno} of {where}: {f.line})" if f.line else f" (line {f.lineno} of {where})"


def _describe(seed, exc: BaseException) -> str:
    return f"seed {seed}: {type(exc).__name__}: {exc}{_where(exc)}"


# What a forked worker runs: set in the parent just before the fork, inherited (never pickled).
_TASK: dict = {}


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)
    os.environ["COURSE_PROGRESS"] = "0"  # one bar, the parent's


def _run_one(index: int) -> bytes:
    import cloudpickle

    seed = _TASK["seeds"][index]
    _set_random_state(_TASK["state"])
    try:
        return cloudpickle.dumps((index, True, _TASK["train"](seed)))
    except Exception as exc:  # noqa: BLE001 -- reported in the parent with its seed
        return cloudpickle.dumps((index, False, _describe(seed, exc)))


def run_seeds(train: Callable[[int], T], seeds: Iterable[int], *, jobs: int | None = None,
              desc: str = "seeds", show_progress: bool = True) -> list[T]:
    """``[train(seed) for seed in seeds]``, the seeds spread over ``jobs`` forked workers (default:
    :func:`default_jobs`); results in the order of ``seeds``. See the module docstring for what is
    promised. Raises :class:`SeedError` for the first seed that raised (the others are stopped)."""
    seeds = list(seeds)
    jobs = default_jobs(len(seeds)) if jobs is None else max(1, min(jobs, len(seeds) or 1))
    import multiprocessing as mp

    if jobs == 1 or "fork" not in mp.get_all_start_methods():
        return _sequential(train, seeds, desc, show_progress)
    import cloudpickle
    import torch

    _TASK.update(train=train, seeds=seeds, state=_random_state())
    results: dict[int, object] = {}
    threads = torch.get_num_threads()
    try:
        with mp.get_context("fork").Pool(jobs, initializer=_init_worker) as pool:
            done = pool.imap_unordered(_run_one, range(len(seeds)))
            bar = progress(done, desc=desc, total=len(seeds)) if show_progress else done
            for blob in bar:
                index, ok, value = cloudpickle.loads(blob)
                if not ok:  # the others are stopped with the pool
                    raise SeedError(seeds[index], value)
                results[index] = value
    finally:
        _TASK.clear()
        torch.set_num_threads(threads)
    return [results[i] for i in range(len(seeds))]


def _sequential(train: Callable[[int], T], seeds: list, desc: str, show_progress: bool) -> list[T]:
    import torch

    state, threads = _random_state(), torch.get_num_threads()
    out = []
    try:
        torch.set_num_threads(1)
        for seed in progress(seeds, desc=desc) if show_progress else seeds:
            _set_random_state(state)
            try:
                out.append(train(seed))
            except Exception as exc:  # noqa: BLE001 -- the same report as from a worker
                raise SeedError(seed, _describe(seed, exc)) from exc
    finally:
        torch.set_num_threads(threads)
        _set_random_state(state)  # as after the workers: the caller's random state is not consumed
    return out
