"""The one host loop around a backend driver: plan → advance → log point → eval → checkpoint.

``train(cfg)`` runs one configured job end to end (or, with ``resume=true``, continues it)
and returns its summary. Log points fall on multiples of ``log_every``, ``eval_every`` and
``checkpoint_every`` env steps, at the end of warm-up and at the end, counted in vector steps
from the start of the run, so where a run is cut (signal, extension, another cadence) never
changes what it computes. The loop only moves small metric dicts off the device.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import jax
import numpy as np
from omegaconf import OmegaConf

from dea_mjx import backends, parallel, reliability
from dea_mjx.checkpoint import Checkpointer
from dea_mjx.config import Config, ConfigError, env_presets
from dea_mjx.io import POLICY_FILE, host_description, write_atomic, write_json
from dea_mjx.learner import adam_form, critic_form
from dea_mjx.logger import MetricsLogger, truncate_metrics
from dea_mjx.programs import Programs, cache_label, enable_cache, fingerprint
from dea_mjx.train import estimate_bytes


def make_out_dir(cfg: Config) -> Path:
    """The run's folder, created and checked writable; a resume needs it to exist already."""
    out = Path(cfg.out_dir or f"runs/{cfg.env}-{cfg.algo}-{time.strftime('%Y%m%d-%H%M%S')}")
    has_checkpoint = any(p.name.isdigit() for p in (out / "checkpoints").glob("*"))
    if cfg.resume:
        if not has_checkpoint:
            raise ConfigError(f"resume=true but {out} has no checkpoint to resume from")
        return out
    if has_checkpoint or (out / "summary.json").exists():
        raise ConfigError(f"out_dir={out} already holds a run: continue it with resume=true, "
                          f"or choose another out_dir (or remove this one)")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise ConfigError(f"out_dir={out} cannot be written: {err.strerror or err}") from None
    return out


def resolved_config(cfg: Config, backend: str) -> dict:
    # Adam's layout as resolved: it decides the optimiser state's structure, so a resume or a
    # policy loaded on another platform must restore the layout the checkpoint was written in.
    return {**cfg.to_dict(), "backend": backend, "hidden_sizes": list(cfg.hidden_sizes),
            "adam_layout": adam_form(cfg)}


def write_config(cfg: Config, out: Path, backend: backends.Backend, spread: parallel.Spread) -> None:
    resolved = resolved_config(cfg, backend.name)
    resolved["derived"] = {"replay_ratio": cfg.replay_ratio, "vector_steps": cfg.vector_steps,
                           "total_updates": total_updates(cfg, backend),
                           "platform": jax.default_backend(),
                           "critic_members": critic_form(cfg), **spread.describe()}
    write_atomic(out / "config.yaml", OmegaConf.to_yaml(OmegaConf.create(resolved)))


def total_updates(cfg: Config, backend: backends.Backend) -> int:
    """Gradient updates per seed the run will make (its driver says: the host one learns from
    the warm-up's last step)."""
    return backend.driver_class().updates_per_seed(cfg)


def save_params(out: Path, learner_state) -> None:
    """The final learner state (params, targets, the rule's own, α, optimiser states) as msgpack."""
    from flax import serialization

    write_atomic(out / "params.msgpack", serialization.to_bytes(jax.device_get(learner_state)))


def save_policy(out: Path, state) -> None:
    """Every seed's actor parameters and observation statistics (leading seed axis), for
    ``dea_mjx.load_policy``."""
    from flax import serialization

    data = {"format": 1, "actor_params": jax.device_get(state.learner.actor_params),
            "obs_stats": jax.device_get(state.obs_stats)}
    write_atomic(out / POLICY_FILE, serialization.msgpack_serialize(serialization.to_state_dict(data)))


def log_points(cfg: Config, start: int) -> list[int]:
    """Vector steps after ``start`` at which the loop stops to log: every multiple of the
    cadences (in env steps per seed), the end of warm-up, and the end."""
    E, end = cfg.parallel_envs, cfg.vector_steps
    points = {end, cfg.warmup_vector_steps}
    for every in (cfg.log_every, cfg.eval_every, cfg.checkpoint_every):
        if every > 0:
            points |= {-(-k * every // E) for k in range(1, end * E // every + 1)}
    return sorted(p for p in points if start < p <= end)


def header(cfg: Config, backend: backends.Backend, spread: parallel.Spread) -> list[str]:
    """What the run is, before the first compile; plus one-line warnings for odd scales."""
    updates = total_updates(cfg, backend)
    lines = [f"dea_mjx: {cfg.env} ({backend.name}) on {spread.describe()['device_kind']} x{spread.devices}"
             f" | {cfg.algo} N={cfg.ensemble_size} | {cfg.parallel_envs} envs x {cfg.seeds} seeds"
             f" | {cfg.total_steps:,} env steps, {updates:,} updates per seed"
             f" (U={cfg.updates_per_step}, batch {cfg.batch_size}, replay ratio {cfg.replay_ratio:.3g})"]
    if cfg.regime:  # which presets made these settings, so a task's own is never a surprise
        from envs import get_task

        files = [f"configs/env/{path.name}" for path, _ in env_presets(get_task(cfg.env), backend.name, cfg.regime)]
        lines.append(f"presets: regime={cfg.regime}, profile={cfg.profile or 'none'}"
                     + "".join(f", {name}" for name in files))
    if updates < 1000:
        lines.append(f"warning: this run makes only {updates} gradient updates per seed; "
                     f"raise total_steps or updates_per_step for a real run")
    if backend.envs_in_program and cfg.parallel_envs >= 256 and jax.default_backend() == "cpu":
        lines.append(f"warning: {cfg.parallel_envs} {backend.name} envs on a CPU step at a few "
                     f"thousand env steps/s at most; this size is meant for a GPU")
    return lines


def train(cfg: Config) -> dict:
    """Runs (or, with resume=true, continues) one job; returns its summary."""
    from envs import get_task

    started = time.time()
    task = get_task(cfg.env)
    backend = backends.resolve(task, cfg.backend)
    devices = parallel.device_count(cfg)
    parallel.check_divisible(cfg, devices, backend)
    spread = parallel.Spread(cfg, devices)
    estimate = reliability.preflight(cfg, estimate_bytes(cfg, task.obs_size, task.action_size))
    startup = {"device_ready_s": time.time() - started}  # the backend is up: preflight asked it
    out = make_out_dir(cfg)
    if cfg.resume:
        parallel.check_devices(out, spread)
    cache = enable_cache(cfg.compile_cache)
    ckpt = Checkpointer(out / "checkpoints", cfg.keep)
    meta = ckpt.meta(ckpt.latest()) if cfg.resume else None
    if cfg.resume:  # log points after the checkpoint we continue from are redone
        truncate_metrics(out / "metrics.jsonl", meta["env_steps"])
    write_config(cfg, out, backend, spread)
    logger = MetricsLogger(out, cfg.total_steps, cfg.seeds, cfg.progress, append=cfg.resume,
                           quiet_s=float(os.environ.get("DEA_MJX_QUIET_S", 20)))
    for line in header(cfg, backend, spread):
        logger.say(line)
    if meta:
        logger.say(f"resuming {out} from env_steps {meta['env_steps']:,}")
    programs = Programs(compiling=lambda name: logger.doing(f"compiling the {name} program"),
                        lowered=cache / "lowered" if cache else None,
                        fingerprint=fingerprint(cfg) if cache else None, started=started)
    driver = None
    try:
        with reliability.SignalStop() as stop:
            startup["driver_start_s"] = time.time() - started
            driver = backend.driver_class()(cfg, spread, programs)
            startup["driver_ready_s"] = time.time() - started  # envs built, init run, chunk compiled
            if meta:
                driver.restore(ckpt, ckpt.latest())
            summary = _loop(cfg, driver, logger, ckpt, stop, meta, out, started)
            summary["startup"] = startup | summary["startup"]
    finally:
        logger.close()
        ckpt.close()
        if driver is not None:
            driver.close()
    save_params(out, driver.run_state().learner)
    save_policy(out, driver.run_state())
    stats = jax.devices()[0].memory_stats() or {}
    summary |= {"out_dir": str(out), "backend": backend.name, "device": jax.devices()[0].device_kind,
                "host": host_description(),
                "compile": programs.summary() | {"cache_dir": cache_label(cfg.compile_cache)},
                "peak_device_bytes": stats.get("peak_bytes_in_use"),
                "estimated_bytes": estimate["total"], **spread.describe(),
                "replica_gap": spread.replica_gap(driver.state.learner)}
    write_json(out / "summary.json", summary)
    return summary


def _loop(cfg: Config, driver, logger, ckpt, stop, meta: dict | None, out: Path, started: float) -> dict:
    """Advances the driver from log point to log point; returns the summary's run fields."""
    meta = meta or {"iteration": 0, "env_steps": 0, "eval_count": 0, "last_eval": None, "elapsed": 0.0}
    t0 = started - meta["elapsed"]  # time/elapsed and wall_s continue across resumes
    iteration, warmup, E = meta["iteration"], cfg.warmup_vector_steps, cfg.parallel_envs
    first_learning_log, startup, evaluate_s = None, {}, 0.0
    points = log_points(cfg, iteration)
    for end in points:
        learning = iteration >= warmup
        logger.status("training" if learning else "warm-up (uniform random actions)")
        tick = time.time()
        metrics = driver.advance(iteration, end - iteration, learning)
        startup.setdefault("first_chunk_done_s", time.time() - started)
        before, iteration = iteration * E, end
        record = {"env_steps": end * E, "time/sps": (end * E - before) / max(time.time() - tick, 1e-9),
                  "time/learning": learning, **metrics}
        final = end == points[-1]
        if learning and (final or eval_due(cfg, before, end * E)):
            logger.status("evaluating")
            evaluating = time.time()
            record["eval/return"] = driver.evaluate(end * E)
            evaluate_s += time.time() - evaluating
            meta = meta | {"eval_count": meta["eval_count"] + 1, "last_eval": _listify(record["eval/return"])}
        record["updates"] = driver.updates()
        record["time/elapsed"] = time.time() - t0  # after the evaluation: the clock wall_s reads
        logger.log(record)
        if learning and first_learning_log is None:
            first_learning_log = time.time() - started
        meta = meta | {"iteration": end, "env_steps": end * E, "elapsed": record["time/elapsed"]}
        reliability.check_finite(metrics, driver.run_state().learner, end * E, ckpt.latest())
        if final or stop.requested or reliability.due(cfg.checkpoint_every, before, end * E):
            driver.save(ckpt, end * E, meta)
        if stop.requested and not final:
            raise reliability.StopRequested(
                f"stopped by {stop.requested} at env_steps={end * E:,}; checkpoint written: "
                f"continue with: python -m dea_mjx.run resume=true out_dir={out}")
    # wall_s is the last log point's time/elapsed: one clock for the summary and the curve.
    return {"env_steps": iteration * E, "eval_return": meta["last_eval"],
            "wall_s": meta["elapsed"], "start_to_first_learning_log_s": first_learning_log,
            "evaluate_s": evaluate_s,  # this process's evaluations, in wall_s
            "step_split": driver.step_split(),
            "startup": startup | {"first_learning_log_s": first_learning_log}}


def eval_due(cfg: Config, before: int, after: int) -> bool:
    """Whether a log point in (before, after] env steps evaluates (the last one always does):
    at multiples of ``eval_every``, except one closer to the end than half an interval, whose
    evaluation would show much the same policy as the end's and so count one point twice."""
    near_end = cfg.total_steps - after < cfg.eval_every / 2
    return reliability.due(cfg.eval_every, before, after) and not near_end


def _listify(x):
    return None if x is None else np.asarray(x).tolist()
