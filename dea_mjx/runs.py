"""A run on disk, opened again: its config, its training state at a checkpoint, its policy.

``open_run(RUN_DIR)`` reads ``RUN_DIR/config.yaml`` back into a Config (as the run resolved
it); ``open_state(RUN_DIR)`` also builds the run's driver on one device and lists its kept
checkpoints, so a tool can restore one (``driver.restore(ckpt, step)``) and read or train on
from there; ``load_policy(RUN_DIR)`` (``dea_mjx.load_policy``) gives the trained policy as a
jittable function:

    from dea_mjx import load_policy
    policy = load_policy("runs/my-run")                  # the final policy, seed 0
    action = policy.act(obs)                              # deterministic: tanh(mean)
    action = policy.act(obs, jax.random.PRNGKey(0))       # a sample of the stochastic policy

``act`` normalises observations with the run's own running statistics (where it trained with
``normalize_obs``). The final policy comes from the run's ``policy.msgpack`` (every seed's
actor and observation statistics, written at its end); ``checkpoint=STEP`` restores a kept
checkpoint instead. A run of an older version without ``policy.msgpack`` still loads where it
did not normalise observations (its ``params.msgpack`` holds the actor). Every failure is one
line (``RunError``) naming the run and what is missing.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, NamedTuple

import jax
import numpy as np

from dea_mjx.backends import Backend
from dea_mjx.backends import resolve as resolve_backend
from dea_mjx.config import Config, ConfigError, load_config, saved_config
from dea_mjx.io import POLICY_FILE


class RunError(ValueError):
    """A run folder that cannot be opened; the message is one line."""


def open_run(run_dir) -> tuple[Config, Backend]:
    """The run's Config (from its ``config.yaml``, as a new run would load it, with the
    compilation cache off and no out_dir) and its backend."""
    from envs import get_task

    run_dir = Path(run_dir)
    if not (run_dir / "config.yaml").is_file():
        raise RunError(f"{run_dir} is not a run folder (it has no config.yaml)")
    try:
        saved = saved_config(str(run_dir))
        cfg = load_config(base={**saved, "resume": False, "out_dir": "", "compile_cache": "off"})
    except ConfigError as err:
        raise RunError(f"{run_dir}: its config.yaml does not load in this version ({err})") from None
    return cfg, resolve_backend(get_task(cfg.env), cfg.backend)


class RunState(NamedTuple):
    cfg: Config
    driver: Any  # the backend's driver, on one device, at its initial state until restored
    ckpt: Any  # dea_mjx.checkpoint.Checkpointer of the run's checkpoints
    steps: list[int]  # the kept checkpoints' env steps, oldest first


def open_state(run_dir, compile_programs=None) -> RunState:
    """The run's driver (built as the run built it, on one device) and its checkpoints. Its
    programs come through the compilation cache the run used, where it still holds them: a
    hit skips tracing the env step and the learner again."""
    from dea_mjx import parallel
    from dea_mjx.checkpoint import Checkpointer
    from dea_mjx.programs import Programs, enable_cache, fingerprint

    run_dir = Path(run_dir)
    cfg, backend = open_run(run_dir)
    if compile_programs is None:
        cache = enable_cache(str(saved_config(str(run_dir)).get("compile_cache") or "on"))
        compile_programs = Programs(lowered=cache / "lowered" if cache else None,
                                    fingerprint=fingerprint(cfg) if cache else None)
    spread = parallel.Spread(cfg, 1)
    change = parallel.device_change(run_dir, spread)
    if change:
        raise RunError(f"{run_dir} ran on another device layout ({change}); it opens on the same layout only")
    ckpt = Checkpointer(run_dir / "checkpoints", cfg.keep)
    steps = sorted(ckpt.manager.all_steps())
    if not steps:
        ckpt.close()
        raise RunError(f"{run_dir} has no checkpoint (a run saves one at its end)")
    return RunState(cfg, backend.driver_class()(cfg, spread, compile_programs), ckpt, steps)


class Policy(NamedTuple):
    act: Callable  # (obs [..., obs_size], key=None) -> action [..., action_size] in [-1, 1]
    task: Any  # envs.Task of the run
    backend: str
    obs_size: int
    action_size: int
    seed_index: int  # which of the run's seeds this is
    seeds: int  # how many the run trained
    source: str  # where the parameters came from: "final" or "checkpoint <env steps>"
    cfg: Any  # the run's Config


def _per_seed(tree, seeds: int, index: int):
    return jax.tree.map(lambda x: np.asarray(x)[index], tree) if seeds > 0 else tree


def _from_file(run_dir: Path, cfg, template):
    """(actor params, obs stats) of every seed from ``policy.msgpack``, else, for a run that
    did not normalise observations, the actor from ``params.msgpack``."""
    from flax import serialization

    path = run_dir / POLICY_FILE
    try:
        if path.is_file():
            data = serialization.msgpack_restore(path.read_bytes())
            actor = serialization.from_state_dict(template["actor"], data["actor_params"])
            stats = serialization.from_state_dict(template["stats"], data["obs_stats"])
            return actor, stats
        if (run_dir / "params.msgpack").is_file() and not cfg.normalize_obs:
            data = serialization.msgpack_restore((run_dir / "params.msgpack").read_bytes())
            return serialization.from_state_dict(template["actor"], data["actor_params"]), template["stats"]
    except Exception as err:  # noqa: BLE001 - a damaged or foreign file is one line
        raise RunError(f"{run_dir}: its policy file does not fit this run's networks ({type(err).__name__}: "
                       f"{str(err).splitlines()[0][:120]}); it may be from an older version") from None
    if (run_dir / "params.msgpack").is_file():
        raise RunError(f"{run_dir} has no {POLICY_FILE} (an older version wrote none) and trained with "
                       f"normalize_obs, whose statistics only its checkpoints hold: load one with checkpoint=STEP")
    raise RunError(f"{run_dir} has no {POLICY_FILE}: the run has not finished (load a checkpoint with checkpoint=STEP)")


def _from_checkpoint(run_dir: Path, step: int):
    """(actor params, obs stats) of every seed at checkpoint ``step``."""
    cfg, driver, ckpt, steps = open_state(run_dir)
    try:
        if step not in steps:
            raise RunError(f"{run_dir} has no checkpoint at {step} env steps; kept: {', '.join(map(str, steps))}")
        try:
            driver.restore(ckpt, step)
        except Exception as err:  # noqa: BLE001 - a damaged or foreign checkpoint is one line
            raise RunError(f"{run_dir}: checkpoint {step} does not restore into this version's state "
                           f"({type(err).__name__})") from None
        state = driver.run_state()
        return state.learner.actor_params, state.obs_stats
    finally:
        ckpt.close()
        driver.close()


def load_policy(run_dir, checkpoint: int | None = None, seed_index: int = 0) -> Policy:
    """The policy of seed ``seed_index`` of the run in ``run_dir``, at its end or at the kept
    checkpoint of ``checkpoint`` env steps (see the module docstring)."""
    from envs import get_task
    from dea_mjx.learner import networks
    from dea_mjx.networks import deterministic_action, sample_action
    from dea_mjx.train import make_core, normalizer

    run_dir = Path(run_dir)
    cfg, backend = open_run(run_dir)
    if not 0 <= seed_index < cfg.seeds:
        raise RunError(f"seed_index={seed_index}, but {run_dir} trained seeds 0..{cfg.seeds - 1}")
    task = get_task(cfg.env)
    core = make_core(cfg, task.obs_size, task.action_size)
    fresh = jax.eval_shape(lambda k: core.init_state(k, None, np.zeros((1, task.obs_size), np.float32)),
                           jax.random.PRNGKey(0))
    stack = lambda x: np.zeros((cfg.seeds,) + x.shape, x.dtype)  # noqa: E731
    template = {"actor": jax.tree.map(stack, fresh.learner.actor_params), "stats": jax.tree.map(stack, fresh.obs_stats)}
    if checkpoint is None:
        actor_params, stats = _from_file(run_dir, cfg, template)
        source = "final"
    else:
        actor_params, stats = _from_checkpoint(run_dir, int(checkpoint))
        source = f"checkpoint {int(checkpoint)}"
    params, stats = _per_seed(actor_params, cfg.seeds, seed_index), _per_seed(stats, cfg.seeds, seed_index)
    actor = networks(cfg, task.action_size)[0]
    normalize = normalizer(cfg)

    def act(obs, key=None):
        obs = normalize(stats, jax.numpy.asarray(obs, jax.numpy.float32))
        if key is None:
            return deterministic_action(actor, params, obs)
        return sample_action(actor, params, obs, key)[0]

    return Policy(act=act, task=task, backend=backend.name, obs_size=task.obs_size, action_size=task.action_size,
                  seed_index=seed_index, seeds=cfg.seeds, source=source, cfg=cfg)
