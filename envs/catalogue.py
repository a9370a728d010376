"""Every task the installed packages offer, by name, beyond the curated table.

Names: Gymnasium ids as Gymnasium spells them (``InvertedDoublePendulum-v5``); dm_control suite
tasks as ``domain-task`` (``finger-spin``, ``ball_in_cup-catch``), on the host backend and, where
MuJoCo Playground ports the task, on mjx too (``walker-walk``); Brax envs by their Brax name
(``reacher``, ``swimmer``). Sizes, episode length and action repeat are read from the env
itself when a task is first asked for (``describe``), so nothing here restates them.
"""

from __future__ import annotations

import functools
import re

from envs.types import Task

# Playground ports whose name is not the CamelCase of dm_control's domain and task.
PLAYGROUND_ALIASES = {"BallInCup": ("ball_in_cup", "catch"), "PointMass": ("point_mass", "easy")}
BRAX_SKIP = ("fast", "swimmer")  # Brax's test env; swimmer has no mjx pipeline in Brax


def _camel(name: str) -> str:
    return "".join(part.capitalize() for part in re.split(r"[_\-]", name))


@functools.cache
def gymnasium_ids() -> tuple[str, ...]:
    try:
        import gymnasium as gym
    except ImportError:
        return ()
    return tuple(k for k, v in gym.envs.registry.items()
                 if "gymnasium.envs.mujoco" in str(v.entry_point) and "/" not in k)


@functools.cache
def dm_control_tasks() -> tuple[tuple[str, str], ...]:
    try:
        from dm_control import suite
    except ImportError:
        return ()
    return tuple(suite.ALL_TASKS)


@functools.cache
def playground_ports() -> dict[tuple[str, str], str]:
    """(domain, task) → Playground dm_control_suite env name."""
    try:
        from envs.optional import playground_registry

        registry = playground_registry()
    except ImportError:
        return {}
    names = set(registry.dm_control_suite.ALL_ENVS)
    ports = {}
    for domain, task in dm_control_tasks():
        camel = _camel(domain) + _camel(task)
        if camel in names:
            ports[(domain, task)] = camel
    for name, pair in PLAYGROUND_ALIASES.items():
        if name in names:
            ports[pair] = name
    return ports


@functools.cache
def brax_names() -> tuple[str, ...]:
    try:
        from brax import envs
    except ImportError:
        return ()
    return tuple(sorted(n for n in envs._envs if n not in BRAX_SKIP))


def names() -> dict[str, tuple[str, ...]]:
    """Every task name the installed packages offer → its backends (the default first)."""
    out = {gid: ("host",) for gid in gymnasium_ids()}
    ports = playground_ports()
    for domain, task in dm_control_tasks():
        out[f"{domain}-{task}"] = ("mjx", "host") if (domain, task) in ports else ("host",)
    for name in brax_names():
        out.setdefault(name, ("mjx",))
    return out


@functools.cache
def describe(name: str):
    """The Task for a catalogue name, its sizes read from the env of its default backend;
    None when no installed package offers the name."""
    backends = names().get(name)
    if backends is None:
        return None
    if name in gymnasium_ids():
        import gymnasium as gym

        env = gym.make(name, disable_env_checker=True)
        length = env.spec.max_episode_steps or 1000
        obs, act = env.observation_space.shape[0], env.action_space.shape[0]
        env.close()
        return Task(name, backends, obs, act, "Gymnasium MuJoCo", episode_length=length, gymnasium_id=name)
    if "-" in name:
        domain, task = name.split("-", 1)
        if "mjx" in backends:
            return _playground_task(name, backends, playground_ports()[(domain, task)], (domain, task))
        return _dm_control_task(name, backends, (domain, task))
    return _brax_task(name, backends)


def _dm_control_task(name, backends, pair):
    import numpy as np
    from dm_control import suite


    env = suite.load(*pair)
    obs = sum(int(np.prod(spec.shape)) for spec in env.observation_spec().values())
    act = env.action_spec().shape[0]
    limit = getattr(env, "_step_limit", float("inf"))  # the suite's time limit in control steps
    length = int(limit) if limit < float("inf") else 1000
    return Task(name, backends, obs, act, "dm_control suite", episode_length=length, dm_control=pair)


def _playground_task(name, backends, port, pair):
    from envs.optional import playground_registry

    registry = playground_registry()
    env = registry.load(port, config_overrides={"impl": "jax"})
    cfg = registry.get_default_config(port)
    return Task(name, backends, int(env.observation_size), int(env.action_size),
                "Playground dm_control_suite (mjx) / dm_control suite (host)",
                episode_length=int(cfg.episode_length), action_repeat=int(cfg.action_repeat),
                playground_name=port, dm_control=pair)


def _brax_task(name, backends):
    from brax import envs


    env = envs.get_environment(name, backend="mjx")
    return Task(name, backends, int(env.observation_size), int(env.action_size),
                "Brax envs, backend=mjx", brax_name=name)
