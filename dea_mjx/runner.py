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

from dea_mjx import parallel, reliability
from dea_mjx.checkpoint import Checkpointer, shape_changes
from dea_mjx.config import Config, ConfigError
from dea_mjx.logger import MetricsLogger, truncate_metrics

Summary = dict


def seed_keys(cfg: Config) -> jax.Array:
    """Seed i of the run uses PRNGKey(seed + i): the same key a 1-seed run with that seed uses."""
    return jnp.stack([jax.random.PRNGKey(cfg.seed + i) for i in range(cfg.seeds)])


def eval_key(cfg: Config, index: int) -> jax.Array:
    """Evaluation keys are separate from the training stream, so evaluating changes nothing."""
    return jnp.stack([jax.random.fold_in(jax.random.PRNGKey(cfg.seed + i), 10_000 + index)
                      for i in range(cfg.seeds)])


def make_out_dir(cfg: Config) -> Path:
    if cfg.resume and not cfg.out_dir:
        raise ConfigError("resume=true needs the out_dir of the run to continue")
    out = Path(cfg.out_dir or f"runs/{cfg.env}-{cfg.algo}-{time.strftime('%Y%m%d-%H%M%S')}")
    out.mkdir(parents=True, exist_ok=True)
    return out


def resolved_config(cfg: Config, backend: str) -> dict:
    return {**cfg.to_dict(), "backend": backend, "hidden_sizes": list(cfg.hidden_sizes)}


def write_config(cfg: Config, out: Path, backend: str, spread: parallel.Spread) -> None:
    resolved = resolved_config(cfg, backend)
    resolved["derived"] = {"replay_ratio": cfg.replay_ratio, "vector_steps": cfg.vector_steps,
                           "platform": jax.default_backend(), **spread.describe()}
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


def check_resume(cfg: Config, out: Path, backend: str) -> None:
    """Refuses a resume with nothing to resume from, or one that changes array shapes."""
    ckpt_dir = out / "checkpoints"
    steps = [p for p in ckpt_dir.iterdir() if p.name.isdigit()] if ckpt_dir.exists() else []
    if not steps or not (out / "config.yaml").exists():
        raise ConfigError(f"resume=true but {out} has no checkpoint to resume from")
    saved = OmegaConf.to_container(OmegaConf.load(out / "config.yaml"))
    changed = shape_changes(saved, resolved_config(cfg, backend))
    if changed:
        diffs = ", ".join(f"{k}: {saved.get(k)} -> {getattr(cfg, k, None) if k != 'backend' else backend}"
                          for k in changed)
        raise ConfigError(f"resume=true cannot change {diffs}; start a new out_dir instead")


def train(cfg: Config) -> Summary:
    """Runs (or, with resume=true, continues) one job; returns its summary."""
    from envs import get_task, resolve_backend

    task = get_task(cfg.env)
    backend = resolve_backend(task, cfg.backend)
    devices = parallel.device_count(cfg)
    parallel.check_divisible(cfg, devices, backend)
    spread = parallel.Spread(cfg, devices)
    estimate = reliability.preflight(cfg, task.obs_size, task.action_size)
    out = make_out_dir(cfg)
    if cfg.resume:
        check_resume(cfg, out, backend)
    else:
        write_config(cfg, out, backend, spread)
    ckpt = Checkpointer(out / "checkpoints", cfg.keep)
    if cfg.resume:  # log points after the checkpoint we continue from are redone
        truncate_metrics(out / "metrics.jsonl", ckpt.meta(ckpt.latest())["env_steps"])
    logger = MetricsLogger(out, cfg.total_steps, cfg.seeds, cfg.progress, append=cfg.resume)
    try:
        with reliability.SignalStop() as stop:
            runner = _train_mjx if backend == "mjx" else _train_host
            summary = runner(cfg, out, logger, ckpt, stop, spread)
    finally:
        logger.close()
        ckpt.close()
    stats = jax.devices()[0].memory_stats() or {}
    summary |= {"out_dir": str(out), "backend": backend, "device": jax.devices()[0].device_kind,
                "peak_device_bytes": stats.get("peak_bytes_in_use"),
                "estimated_bytes": estimate["total"], **spread.describe()}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _restore(cfg: Config, ckpt: Checkpointer, state):
    """(state, meta, host blob) from the newest checkpoint, or the fresh state when not resuming."""
    if not cfg.resume:
        return state, None, None
    return ckpt.restore(ckpt.latest(), state)


def _after_log_point(cfg, ckpt, stop, state, metrics, meta, final: bool, before: int, host=None):
    """Divergence guard, then a checkpoint when due, at the end, or when a stop was requested."""
    env_steps = meta["env_steps"]
    reliability.check_finite(metrics, state.learner, env_steps, ckpt.latest())
    if final or stop.requested or reliability.due(cfg.checkpoint_every, before, env_steps):
        ckpt.save(meta["step"], state, meta, host)
    if stop.requested and not final:
        raise reliability.StopRequested(
            f"stopped by {stop.requested} at env_steps={env_steps}; checkpoint step {meta['step']} "
            f"written: continue with resume=true out_dir=<this run>")


def _train_mjx(cfg, out, logger, ckpt, stop, spread: parallel.Spread) -> Summary:
    from dea_mjx.train import make_mjx_train
    from envs import MjxVecEnv, get_task

    task = get_task(cfg.env)
    lengths = task_lengths(cfg)
    local = parallel.local_config(cfg, spread.devices)  # one device's slice under "data"
    env = MjxVecEnv(task, local.parallel_envs, **lengths)
    eval_env = MjxVecEnv(task, cfg.eval_episodes, **lengths)
    trainer = make_mjx_train(local, env, eval_env, spread.axis_name)

    t0 = time.time()
    state = jax.jit(spread.per_seed(trainer.init))(spread.init_keys(seed_keys(cfg)))
    state, meta, _ = _restore(cfg, ckpt, state)
    if spread.data:  # the parameters are replicated: evaluate device 0's copy
        vmapped_eval = jax.jit(jax.vmap(trainer.evaluate))
        evaluate = lambda state, keys: vmapped_eval(spread.first_device(state), keys)  # noqa: E731
    else:
        evaluate = jax.jit(spread.per_seed(trainer.evaluate, seeded=2))
    chunks = {flag: spread.per_seed(trainer.train_chunk if flag else trainer.warmup_chunk, shared=1)
              for flag in (False, True)}

    @partial(jax.jit, static_argnums=2, donate_argnums=0)
    def run_chunk(state, iterations, learning):
        return chunks[learning](state, iterations)

    per_chunk = max(1, cfg.log_every // cfg.parallel_envs)
    warmup = min(cfg.warmup_vector_steps, cfg.vector_steps)
    plan = [(n, False) for n in chunk_plan(warmup, 0, warmup or 1)] + [
        (n, True) for n in chunk_plan(cfg.vector_steps, warmup, per_chunk)]

    first = meta["step"] if meta else 0
    iteration = meta["iteration"] if meta else 0
    eval_count = meta["eval_count"] if meta else 0
    last_eval = np.asarray(meta["last_eval"]) if meta and meta["last_eval"] is not None else None
    compile_s = None
    for index in range(first, len(plan)):
        iterations, learning = plan[index]
        start = time.time()
        state, metrics = run_chunk(state, jnp.int32(iterations), learning)
        metrics = jax.device_get(spread.first_device(metrics))  # data: the same on every device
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
            last_eval = np.asarray(evaluate(state, spread.place_seeds(eval_key(cfg, eval_count))))
            eval_count += 1
            record["eval/return"] = last_eval
        record["updates"] = max(0, iteration - warmup) * cfg.updates_per_step
        logger.log(record)
        meta = {"step": index + 1, "iteration": iteration, "eval_count": eval_count,
                "env_steps": env_steps, "last_eval": _listify(last_eval)}
        _after_log_point(cfg, ckpt, stop, state, metrics, meta, final, before)
    save_params(out, spread.first_device(state).learner)
    return {"env_steps": iteration * cfg.parallel_envs, "eval_return": _listify(last_eval),
            "wall_s": time.time() - t0, "first_learning_chunk_s": compile_s,
            "replica_gap": spread.replica_gap(state.learner)}


def _listify(x):
    return None if x is None else np.asarray(x).tolist()


def _train_host(cfg, out, logger, ckpt, stop, spread: parallel.Spread) -> Summary:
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
    state = jax.jit(spread.per_seed(trainer.init))(spread.place_seeds(seed_keys(cfg)))
    warmup_step = jax.jit(spread.per_seed(trainer.warmup_step, seeded=5), donate_argnums=0)
    train_step = jax.jit(spread.per_seed(trainer.train_step, seeded=5), donate_argnums=0)
    first = {flag: jax.jit(spread.per_seed(partial(trainer.first_action, learning=flag), seeded=2))
             for flag in (False, True)}
    greedy = jax.jit(spread.per_seed(trainer.greedy, seeded=2))

    def shaped(x):
        return np.asarray(x).reshape((S, E) + np.shape(x)[1:])

    warmup = min(cfg.warmup_vector_steps, cfg.vector_steps)
    obs = shaped(env.reset())
    state, meta, host = _restore(cfg, ckpt, state)
    if meta is None:
        state, action = first[warmup == 0](state, obs)
        action = np.asarray(action)
        returns = np.zeros(S * E)
        start_t, eval_count, last_eval = 0, 0, None
    else:
        env.set_state(host["env"])
        obs, action, returns = host["obs"], host["action"], host["returns"]
        start_t, eval_count = meta["step"], meta["eval_count"]
        last_eval = np.asarray(meta["last_eval"]) if meta["last_eval"] is not None else None
    finished_sum, finished_n = np.zeros(S), np.zeros(S)
    per_log = max(1, cfg.log_every // E)
    metrics, mark, compile_s = {}, time.time(), None
    for t in range(start_t, cfg.vector_steps):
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
            metrics = jax.device_get(metrics)
            record |= metrics
            record["train/episodes"] = finished_n.copy()
            record["train/return"] = np.where(finished_n > 0, finished_sum / np.maximum(finished_n, 1), np.nan)
            finished_sum[:], finished_n[:] = 0.0, 0.0
            final = t + 1 == cfg.vector_steps
            before = steps_done - per_log * E
            if learning and (final or _eval_due(cfg, before, steps_done)):
                last_eval = host_evaluate(eval_env, greedy, state, S)
                eval_count += 1
                record["eval/return"] = last_eval
            record["updates"] = max(0, t + 2 - warmup) * cfg.updates_per_step if learning else 0
            logger.log(record)
            meta = {"step": t + 1, "eval_count": eval_count, "env_steps": steps_done,
                    "last_eval": _listify(last_eval)}
            host = {"env": env.get_state(), "obs": obs, "action": action, "returns": returns.copy()}
            _after_log_point(cfg, ckpt, stop, state, metrics, meta, final, before, host)
            mark = time.time()
    save_params(out, state.learner)
    return {"env_steps": cfg.vector_steps * E, "eval_return": _listify(last_eval),
            "wall_s": time.time() - t0, "first_learning_step_s": compile_s}


def _eval_due(cfg: Config, before: int, after: int) -> bool:
    return reliability.due(cfg.eval_every, before, after)
