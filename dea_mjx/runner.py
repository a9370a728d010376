"""The host loop around the jitted training functions: chunking, evaluation, logging, outputs.

``train(cfg)`` runs one configured job end to end and returns a summary dict. The loop
only moves small metric dicts off the device; all learning happens in jitted code.
"""

from __future__ import annotations

import json
import time
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from omegaconf import OmegaConf

from dea_mjx.config import Config
from dea_mjx.logger import MetricsLogger

Summary = dict


def seed_keys(cfg: Config) -> jax.Array:
    """Seed i of the run uses PRNGKey(seed + i): the same key a 1-seed run with that seed uses."""
    return jnp.stack([jax.random.PRNGKey(cfg.seed + i) for i in range(cfg.seeds)])


def eval_key(cfg: Config, index: int) -> jax.Array:
    """Evaluation keys are separate from the training stream, so evaluating changes nothing."""
    return jnp.stack([jax.random.fold_in(jax.random.PRNGKey(cfg.seed + i), 10_000 + index)
                      for i in range(cfg.seeds)])


def make_out_dir(cfg: Config) -> Path:
    out = Path(cfg.out_dir or f"runs/{cfg.env}-{cfg.algo}-{time.strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=True)
    return out


def write_config(cfg: Config, out: Path, backend: str) -> None:
    resolved = {**cfg.to_dict(), "backend": backend, "hidden_sizes": list(cfg.hidden_sizes)}
    resolved["derived"] = {"replay_ratio": cfg.replay_ratio, "vector_steps": cfg.vector_steps,
                           "devices": jax.device_count(), "platform": jax.default_backend()}
    (out / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(resolved)))


def task_lengths(cfg: Config) -> dict:
    """Episode length and action repeat overrides for the env constructors (None = the task's)."""
    return dict(episode_length=cfg.episode_length or None, action_repeat=cfg.action_repeat or None)


def save_params(out: Path, learner_state) -> None:
    """The final learner state (params, targets, κ, α, optimiser states) as msgpack."""
    from flax import serialization

    data = serialization.to_bytes(jax.device_get(learner_state))
    tmp = out / "params.msgpack.tmp"
    tmp.write_bytes(data)
    tmp.replace(out / "params.msgpack")


def chunk_plan(total: int, start: int, size: int) -> list[int]:
    """Chunk lengths (iterations) from ``start`` to ``total``, each at most ``size``."""
    plan, done = [], start
    while done < total:
        plan.append(min(size, total - done))
        done += plan[-1]
    return plan


def train(cfg: Config) -> Summary:
    from envs import get_task, resolve_backend

    backend = resolve_backend(get_task(cfg.env), cfg.backend)
    out = make_out_dir(cfg)
    write_config(cfg, out, backend)
    logger = MetricsLogger(out, cfg.total_steps, cfg.seeds, cfg.progress)
    try:
        runner = _train_mjx if backend == "mjx" else _train_host
        summary = runner(cfg, out, logger)
    finally:
        logger.close()
    stats = jax.devices()[0].memory_stats() or {}
    summary |= {"out_dir": str(out), "backend": backend, "device": jax.devices()[0].device_kind,
                "peak_device_bytes": stats.get("peak_bytes_in_use")}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _eval_due(cfg: Config, before: int, after: int) -> bool:
    return cfg.eval_every > 0 and after // cfg.eval_every > before // cfg.eval_every


def _train_mjx(cfg: Config, out: Path, logger: MetricsLogger) -> Summary:
    from dea_mjx.train import make_mjx_train
    from envs import MjxVecEnv, get_task

    task = get_task(cfg.env)
    lengths = task_lengths(cfg)
    env = MjxVecEnv(task, cfg.parallel_envs, **lengths)
    eval_env = MjxVecEnv(task, cfg.eval_episodes, **lengths)
    trainer = make_mjx_train(cfg, env, eval_env)

    t0 = time.time()
    state = jax.jit(jax.vmap(trainer.init))(seed_keys(cfg))
    evaluate = jax.jit(jax.vmap(trainer.evaluate))

    @partial(jax.jit, static_argnums=2, donate_argnums=0)
    def run_chunk(state, iterations, learning):
        fn = trainer.train_chunk if learning else trainer.warmup_chunk
        return jax.vmap(fn, in_axes=(0, None))(state, iterations)

    per_chunk = max(1, cfg.log_every // cfg.parallel_envs)
    warmup = min(cfg.warmup_vector_steps, cfg.vector_steps)
    plan = [(n, False) for n in chunk_plan(warmup, 0, warmup or 1)] + [
        (n, True) for n in chunk_plan(cfg.vector_steps, warmup, per_chunk)]

    compile_s, eval_count, iteration, last_eval = None, 0, 0, None
    for index, (iterations, learning) in enumerate(plan):
        start = time.time()
        state, metrics = run_chunk(state, jnp.int32(iterations), learning)
        metrics = jax.device_get(metrics)
        elapsed = time.time() - start
        if compile_s is None and learning:
            compile_s = elapsed  # first learning chunk: includes its compilation
        before, iteration = iteration * cfg.parallel_envs, iteration + iterations
        env_steps = iteration * cfg.parallel_envs
        record = {"env_steps": env_steps, "time/sps": iterations * cfg.parallel_envs / elapsed,
                  "time/elapsed": time.time() - t0, "time/learning": learning}
        record |= metrics
        final = index == len(plan) - 1
        if learning and (final or _eval_due(cfg, before, env_steps)):
            last_eval = np.asarray(evaluate(state, eval_key(cfg, eval_count)))
            eval_count += 1
            record["eval/return"] = last_eval
        record["updates"] = max(0, iteration - warmup) * cfg.updates_per_step
        logger.log(record)
    save_params(out, state.learner)
    return {"env_steps": iteration * cfg.parallel_envs, "eval_return": _listify(last_eval),
            "wall_s": time.time() - t0, "first_learning_chunk_s": compile_s}


def _listify(x):
    return None if x is None else np.asarray(x).tolist()


def _train_host(cfg: Config, out: Path, logger: MetricsLogger) -> Summary:
    from dea_mjx.evaluate import host_evaluate
    from dea_mjx.train import make_host_train
    from envs import get_task
    from envs.host import HostVecEnv

    task = get_task(cfg.env)
    S, E = cfg.seeds, cfg.parallel_envs
    lengths = task_lengths(cfg)
    # Env j of seed i: a seed of its own, disjoint from every eval env's.
    env = HostVecEnv(task, [(cfg.seed + i) * 1000 + j for i in range(S) for j in range(E)], **lengths)
    eval_env = HostVecEnv(task, [10**6 + (cfg.seed + i) * 1000 + j
                                 for i in range(S) for j in range(cfg.eval_episodes)], **lengths)
    trainer = make_host_train(cfg, task.obs_size, task.action_size, E)

    t0 = time.time()
    state = jax.jit(jax.vmap(trainer.init))(seed_keys(cfg))
    warmup_step = jax.jit(jax.vmap(trainer.warmup_step), donate_argnums=0)
    train_step = jax.jit(jax.vmap(trainer.train_step), donate_argnums=0)
    first_action = jax.jit(jax.vmap(trainer.first_action, in_axes=(0, 0, None)), static_argnums=2)
    greedy = jax.jit(jax.vmap(trainer.greedy))

    def shaped(x):
        return np.asarray(x).reshape((S, E) + np.shape(x)[1:])

    warmup = min(cfg.warmup_vector_steps, cfg.vector_steps)
    obs = shaped(env.reset())
    state, action = first_action(state, obs, warmup == 0)
    action = np.asarray(action)
    returns = np.zeros(S * E)
    finished_sum, finished_n = np.zeros(S), np.zeros(S)
    per_log = max(1, cfg.log_every // E)
    metrics, last_eval, eval_count, mark, compile_s = {}, None, 0, time.time(), None
    for t in range(cfg.vector_steps):
        step = env.step(action.reshape(S * E, -1))
        returns += step.reward
        done = step.terminated | step.truncated
        finished_sum += (returns * done).reshape(S, E).sum(1)
        finished_n += done.reshape(S, E).sum(1)
        returns[done] = 0.0
        learning = t + 1 >= warmup
        fn = train_step if learning else warmup_step
        batch_step = type(step)(*(shaped(x) for x in step))
        tick = time.time()
        state, action, new_metrics = fn(state, obs, action, batch_step, shaped(step.obs))
        action = np.asarray(action)  # the env needs it now: the one sync per step
        if learning and compile_s is None:
            compile_s = time.time() - tick
        metrics = new_metrics or metrics
        obs = shaped(step.obs)
        steps_done = (t + 1) * E
        if (t + 1) % per_log == 0 or t + 1 == cfg.vector_steps:
            now = time.time()
            record = {"env_steps": steps_done, "time/sps": per_log * E / max(now - mark, 1e-9),
                      "time/elapsed": now - t0, "time/learning": learning}
            record |= jax.device_get(metrics)
            record["train/episodes"] = finished_n.copy()
            record["train/return"] = np.where(finished_n > 0, finished_sum / np.maximum(finished_n, 1), np.nan)
            finished_sum[:], finished_n[:] = 0.0, 0.0
            final = t + 1 == cfg.vector_steps
            if learning and (final or _eval_due(cfg, steps_done - per_log * E, steps_done)):
                last_eval = host_evaluate(eval_env, greedy, state, S)
                eval_count += 1
                record["eval/return"] = last_eval
            record["updates"] = max(0, t + 2 - warmup) * cfg.updates_per_step if learning else 0
            logger.log(record)
            mark = time.time()
    save_params(out, state.learner)
    return {"env_steps": cfg.vector_steps * E, "eval_return": _listify(last_eval),
            "wall_s": time.time() - t0, "first_learning_step_s": compile_s}
