"""The backends: where a run's envs step, each one driver module and one entry of ``BACKENDS``.

A backend's entry says what the rest of the package needs to know of it, so that no backend
name is compared anywhere else:

* ``driver``: the class that owns every seed's training state (``dea_mjx/drivers/<name>.py``;
  a ``"module:Class"`` path, imported when a run starts, or the class itself);
* ``envs_in_program``: its envs step inside the compiled chunk program (mjx): it can split one
  seed's envs over devices (``device_strategy=data``), it is what ``parallel_envs`` ≥ 128 means
  by a massive run, and thousands of its envs on a CPU are worth a warning;
* ``env_processes``: its envs are Python objects that ``env_workers`` / ``eval_workers`` may
  spread over processes (host);
* ``tasks``: where its tasks come from beyond the task table of ``envs`` (``name -> Task or
  None``), for a backend that brings tasks of its own.

A driver offers (see ``Driver``): ``advance``, ``evaluate`` (at an env step: its episodes are a
function of the step alone), ``save``/``restore``, ``run_state``,
``updates``, ``close``, ``step_split``, ``params`` and, as a static method,
``updates_per_seed(cfg)`` (the gradient updates a run will make, for its header).

Adding a backend: a driver module and ``register(Backend(...))`` (or an entry below).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

from envs.tasks import TASK_SOURCES, Task, TaskError


class Driver(Protocol):
    """What the host loop (``dea_mjx/runner.py``) needs from a backend's driver."""

    def __init__(self, cfg, spread, programs): ...
    @staticmethod
    def updates_per_seed(cfg) -> int: ...
    def advance(self, first: int, n: int, learning: bool) -> dict: ...
    def evaluate(self, at: int) -> np.ndarray: ...
    def save(self, ckpt, step: int, meta: dict) -> None: ...
    def restore(self, ckpt, step: int) -> dict: ...
    def run_state(self) -> Any: ...  # every seed's TrainState (the replicated view under data parallel)
    def updates(self) -> int: ...
    def step_split(self) -> dict | None: ...
    def close(self) -> None: ...


@dataclass(frozen=True)
class Backend:
    name: str
    driver: str | type
    envs_in_program: bool = False
    env_processes: bool = False
    tasks: Callable[[str], Task | None] | None = None

    def driver_class(self) -> type:
        if not isinstance(self.driver, str):
            return self.driver
        module, _, name = self.driver.partition(":")
        return getattr(importlib.import_module(module), name)


BACKENDS: dict[str, Backend] = {}


def register(backend: Backend) -> Backend:
    """Adds (or replaces) a backend; its task source, if any, joins the task lookup."""
    BACKENDS[backend.name] = backend
    if backend.tasks is not None and backend.tasks not in TASK_SOURCES:
        TASK_SOURCES.append(backend.tasks)
    return backend


register(Backend("mjx", "dea_mjx.drivers.mjx:MjxDriver", envs_in_program=True))
register(Backend("host", "dea_mjx.drivers.host:HostDriver", env_processes=True))


def resolve(task: Task, backend: str | None) -> Backend:
    """The backend a run of ``task`` uses: the task's default when ``backend`` is empty, else a
    checked choice (one line naming what is allowed)."""
    name = backend or task.default_backend
    if name not in BACKENDS:
        raise TaskError(f"unknown backend {name!r}; choose one of: {', '.join(BACKENDS)}")
    if name not in task.backends:
        raise TaskError(f"env {task.name!r} has no {name!r} backend; it supports: {', '.join(task.backends)}")
    return BACKENDS[name]
