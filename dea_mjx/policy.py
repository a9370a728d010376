"""Use what a run trained: its policy, loaded back as a function.

    from dea_mjx import load_policy
    policy = load_policy("runs/my-run")                  # the final policy, seed 0
    action = policy.act(obs)                              # deterministic: tanh(mean)
    action = policy.act(obs, jax.random.PRNGKey(0))       # a sample of the stochastic policy

``act`` normalises observations with the run's own running statistics (where it trained with
``normalize_obs``) and is jittable (``jax.jit(policy.act)``). The final policy comes from the
run's ``policy.msgpack`` (every seed's actor and observation statistics, written at its end);
``checkpoint=STEP`` restores a kept checkpoint instead. A run of an older version without
``policy.msgpack`` still loads where it did not normalise observations (its ``params.msgpack``
holds the actor); anything else that cannot load is one line (``RunError``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, NamedTuple

import jax
import numpy as np

from dea_mjx.io import POLICY_FILE
from dea_mjx.runs import RunError, open_run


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
    from dea_mjx.runs import open_state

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
