"""The task table: every task dea_mjx trains on, by name, with the backends it supports.

The sizes here are facts of the upstream tasks; ``tests/test_envs.py`` checks them against
the real builders, so the table (``python -m envs``) stays honest without building every env.
"""

from __future__ import annotations

import difflib
from typing import Callable

from envs.types import Task

BACKENDS = ("mjx", "host")  # the backends this package builds envs for


def _gym(name: str, obs: int, act: int, ported: bool = False) -> Task:
    if not ported:
        return Task(name, ("host",), obs, act, "Gymnasium 1.x MuJoCo v5", gymnasium_id=name)
    # The host env stays the default, so faithful runs of the paper's tasks do not change.
    return Task(name, ("host", "mjx"), obs, act,
                "Gymnasium 1.x MuJoCo v5 (host) / its MJX port (mjx)", gymnasium_id=name, mjx_port=name)


def _dmc(name: str, obs: int, act: int, playground: str | None, ported: bool = False) -> Task:
    domain, task = name.split("-")
    if ported:  # the host env stays the default, as for the Gymnasium ports
        return Task(name, ("host", "mjx"), obs, act, "dm_control suite (host) / its MJX port (mjx)",
                    dm_control=(domain, task), mjx_port=name)
    if playground is None:
        return Task(name, ("host",), obs, act, "dm_control suite", dm_control=(domain, task))
    return Task(
        name, ("mjx", "host"), obs, act, "Playground dm_control_suite (mjx) / dm_control suite (host)",
        playground_name=playground, dm_control=(domain, task),
    )


def _brax(name: str, obs: int, act: int) -> Task:
    return Task(name, ("mjx",), obs, act, "Brax envs, backend=mjx", brax_name=name)


TASKS: dict[str, Task] = {
    t.name: t
    for t in (
        _gym("Ant-v5", 105, 8, ported=True),
        _gym("HalfCheetah-v5", 17, 6, ported=True),
        _gym("Hopper-v5", 11, 3, ported=True),
        _gym("Humanoid-v5", 348, 17, ported=True),
        _gym("Walker2d-v5", 17, 6, ported=True),
        _gym("InvertedPendulum-v5", 4, 1),
        _dmc("cheetah-run", 17, 6, "CheetahRun"),
        _dmc("hopper-hop", 15, 4, "HopperHop"),
        _dmc("hopper-stand", 15, 4, "HopperStand"),
        _dmc("humanoid-run", 67, 21, "HumanoidRun"),
        _dmc("humanoid-stand", 67, 21, "HumanoidStand"),
        _dmc("humanoid-walk", 67, 21, "HumanoidWalk"),
        _dmc("walker-run", 24, 6, "WalkerRun"),
        _dmc("cartpole-balance", 5, 1, "CartpoleBalance"),
        _dmc("quadruped-run", 78, 12, None, ported=True),
        _dmc("quadruped-walk", 78, 12, None, ported=True),
        _brax("ant", 27, 8),
        _brax("halfcheetah", 17, 6),
        _brax("hopper", 11, 3),
        _brax("humanoid", 244, 17),
        _brax("walker2d", 17, 6),
    )
}


class TaskError(ValueError):
    """A task or backend that does not exist; the message lists the valid choices."""


# Further places tasks come from (``name -> Task or None``), asked in order after the table
# and before the catalogue: a backend that brings tasks of its own adds its source here.
TASK_SOURCES: list[Callable[[str], Task | None]] = []


def get_task(name: str) -> Task:
    """A curated task, else one a registered source offers, else any task an installed
    package offers (``envs.catalogue``)."""
    if name in TASKS:
        return TASKS[name]
    for source in TASK_SOURCES:
        task = source(name)
        if task is not None:
            return task
    from envs import catalogue

    task = catalogue.describe(name)
    if task is None:
        known = list(TASKS) + [n for n in catalogue.names() if n not in TASKS]
        close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
        hint = f"did you mean {', '.join(close)}? " if close else ""
        raise TaskError(f"unknown env {name!r}; {hint}python -m envs --all lists every task")
    return task


def resolve_backend(task: Task, backend: str | None) -> str:
    """The backend to use: the task's default when ``backend`` is empty, else a checked choice."""
    if not backend:
        return task.default_backend
    if backend not in BACKENDS:
        raise TaskError(f"unknown backend {backend!r}; choose one of: {', '.join(BACKENDS)}")
    if backend not in task.backends:
        raise TaskError(
            f"env {task.name!r} has no {backend!r} backend; it supports: {', '.join(task.backends)}"
        )
    return backend


def table(tasks=None) -> str:
    """The task table as aligned text (``python -m envs``)."""
    rows = [("name", "backends", "obs", "act", "episode", "source")]
    for t in (tasks if tasks is not None else TASKS.values()):
        rows.append((t.name, ",".join(t.backends), str(t.obs_size), str(t.action_size),
                     f"{t.episode_length}x{t.action_repeat}", t.source))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)


def all_table() -> str:
    """Every task by name (``python -m envs --all``): the curated ones, then the catalogue's,
    each described from its own env; one that fails to build is listed with its error."""
    from envs import catalogue

    tasks, failed = list(TASKS.values()), []
    for name in catalogue.names():
        if name in TASKS:
            continue
        try:
            tasks.append(catalogue.describe(name))
        except Exception as err:  # an upstream env that does not build here: say so, go on
            failed.append(f"{name}: not available ({type(err).__name__}: {str(err).splitlines()[0][:80]})")
    return "\n".join([table(tasks), *failed])
