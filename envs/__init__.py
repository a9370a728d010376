"""The task suite: every task by name, behind one batched interface per backend.

    from envs import make_mjx, make_host, get_task
    env = make_mjx("cheetah-run", num_envs=1024)        # pure functions, jittable
    env = make_host("Hopper-v5", seeds=[0, 1, 2])       # CPU MuJoCo, numpy in/out
    env = make_host("Hopper-v5", seeds=range(40), workers=4)  # the same, in 4 processes
"""

import logging
import warnings

from envs.mjx import MjxVecEnv
from envs.types import EnvStep
from envs.tasks import BACKENDS, TASKS, Task, TaskError, get_task, resolve_backend, table

__all__ = ["BACKENDS", "TASKS", "EnvStep", "MjxVecEnv", "Task", "TaskError", "get_task",
           "host_vec_env", "make_host", "make_mjx", "quiet_compiler_notices", "quiet_upstream", "resolve_backend",
           "table"]


class _NoTotalMass(logging.Filter):
    def filter(self, record):
        return "settotalmass" not in record.getMessage()


def quiet_compiler_notices() -> None:
    """MuJoCo 4 warns, through absl, at every compile of a model that sets the deprecated
    ``settotalmass`` compiler flag (dm_control's cheetah does): once per env, in every process
    that builds envs, a hundred lines for an evaluation in worker processes. Nothing a user of
    this project can act on, so each such process drops it."""
    absl = logging.getLogger("absl")
    if not any(isinstance(f, _NoTotalMass) for f in absl.filters):
        absl.addFilter(_NoTotalMass())


# Upstream notices that tell a user of this project nothing they can act on.
QUIET = (r"Brax System, piplines and environments are not actively being maintained",
         r"JAXopt is no longer maintained", r"Accessing `\w+` directly from `Data` is deprecated",
         # Gymnasium's MuJoCo envs import GLFW, which complains without a display; we never open a window.
         r".*The DISPLAY environment variable is missing")


def quiet_upstream() -> None:
    """Drops, in this process, the upstream notices of ``QUIET`` and MuJoCo's compiler notice."""
    for message in QUIET:
        warnings.filterwarnings("ignore", message=message)
    quiet_compiler_notices()


def make_mjx(name: str, num_envs: int, episode_length: int | None = None,
             action_repeat: int | None = None, seeds_axis: str | None = None,
             autoreset: str = "fresh") -> MjxVecEnv:
    task = get_task(name)
    resolve_backend(task, "mjx")
    return MjxVecEnv(task, num_envs, episode_length, action_repeat, seeds_axis, autoreset)


def make_host(name: str, seeds: list[int], episode_length: int | None = None,
              action_repeat: int | None = None, workers: int = 0):
    task = get_task(name)
    resolve_backend(task, "host")
    return host_vec_env(task, seeds, episode_length, action_repeat, workers)


def host_vec_env(task: Task, seeds: list[int], episode_length: int | None = None,
                 action_repeat: int | None = None, workers: int = 0):
    """Host envs stepped in this process (``workers=0``) or in that many worker processes
    (``envs.workers``): the same envs and the same numbers either way."""
    if workers:
        from envs.workers import WorkerVecEnv

        return WorkerVecEnv(task, seeds, episode_length, action_repeat, workers)
    from envs.host import HostVecEnv

    return HostVecEnv(task, seeds, episode_length, action_repeat)
