"""A run on disk, opened again: its config, and its training state at a checkpoint.

``open_run(RUN_DIR)`` reads ``RUN_DIR/config.yaml`` back into a Config (as the run resolved
it); ``open_state(RUN_DIR)`` also builds the run's driver on one device and lists its kept
checkpoints, so a tool can restore one (``driver.restore(ckpt, step)``) and read or train on
from there. Every failure is one line (``RunError``) naming the run and what is missing.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

from dea_mjx.backends import Backend
from dea_mjx.backends import resolve as resolve_backend
from dea_mjx.config import Config, ConfigError, load_config, saved_config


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
    from dea_mjx.runner import device_change

    run_dir = Path(run_dir)
    cfg, backend = open_run(run_dir)
    if compile_programs is None:
        cache = enable_cache(str(saved_config(str(run_dir)).get("compile_cache") or "on"))
        compile_programs = Programs(lowered=cache / "lowered" if cache else None,
                                    fingerprint=fingerprint(cfg) if cache else None)
    spread = parallel.Spread(cfg, 1)
    change = device_change(run_dir, spread)
    if change:
        raise RunError(f"{run_dir} ran on another device layout ({change}); it opens on the same layout only")
    ckpt = Checkpointer(run_dir / "checkpoints", cfg.keep)
    steps = sorted(ckpt.manager.all_steps())
    if not steps:
        ckpt.close()
        raise RunError(f"{run_dir} has no checkpoint (a run saves one at its end)")
    return RunState(cfg, backend.driver_class()(cfg, spread, compile_programs), ckpt, steps)
