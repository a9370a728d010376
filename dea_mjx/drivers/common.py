"""What the drivers of every backend share: the seeds' keys, the task's overrides, shapes."""

from __future__ import annotations

import jax
import jax.numpy as jnp

TRAIN_KEYS = ("train/episodes", "train/return")  # the only metrics a warm-up chunk has


def seed_keys(cfg) -> jax.Array:
    """Seed i of the run uses PRNGKey(seed + i): the same key a 1-seed run with that seed uses."""
    return jnp.stack([jax.random.PRNGKey(cfg.seed + i) for i in range(cfg.seeds)])


EVAL_STREAM = 10_000  # folded into a seed's key for its evaluations: apart from the training stream


def seed_eval_key(seed: int, at: int) -> jax.Array:
    """The reset key of the evaluation at env step ``at`` of the seed ``seed``: apart from the
    training stream, so evaluating changes nothing, and a function of ``at`` alone, so that a
    run cut, extended or evaluated more often evaluates a given step on the same episodes."""
    return jax.random.fold_in(jax.random.fold_in(jax.random.PRNGKey(seed), EVAL_STREAM), at)


def eval_key(cfg, at: int) -> jax.Array:
    """``seed_eval_key`` of each of the run's seeds, stacked [seeds, 2]."""
    return jnp.stack([seed_eval_key(cfg.seed + i, at) for i in range(cfg.seeds)])


def task_lengths(cfg) -> dict:
    """Episode length and action repeat overrides for the env constructors (None = the task's)."""
    return dict(episode_length=cfg.episode_length or None, action_repeat=cfg.action_repeat or None)


def abstract(tree):
    """Shapes, dtypes and placement of ``tree``'s arrays: what a program is compiled for, without
    the buffers (which a donating call may delete meanwhile)."""
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding,
                                                       weak_type=x.weak_type), tree)


def warmup_only(metrics: dict) -> dict:
    """A warm-up chunk's learner metrics are placeholders (no update ran): drop them."""
    return {k: v for k, v in metrics.items() if k in TRAIN_KEYS}
