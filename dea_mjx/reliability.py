"""What keeps a long run's results safe: memory preflight, divergence guard, stop on signal."""

from __future__ import annotations

import math
import os
import signal

import jax
import jax.numpy as jnp
import numpy as np

from dea_mjx.config import Config, ConfigError


class DivergenceError(RuntimeError):
    """Training produced a non-finite loss, Q value or parameter; the message is one line."""


class StopRequested(RuntimeError):
    """SIGINT/SIGTERM arrived; a checkpoint was written at the last chunk boundary."""


# ---------------------------------------------------------------- memory preflight

def device_capacity() -> tuple[int | None, str]:
    """Bytes the default device can hold, and what it is (GPU memory or the host's RAM)."""
    dev = jax.devices()[0]
    stats = dev.memory_stats() or {}
    if "bytes_limit" in stats:
        return int(stats["bytes_limit"]), f"{dev.device_kind} memory"
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"), "host RAM"
    except (ValueError, OSError):
        return None, "unknown"


def preflight(cfg: Config, est: dict) -> dict:
    """Refuses, in one line, a run whose replay and model (``est``, from
    ``dea_mjx.train.estimate_bytes``) cannot fit the device."""
    capacity, what = device_capacity()
    if capacity is not None and est["total"] > capacity:
        raise ConfigError(
            f"run does not fit: replay {est['replay'] / 2**30:.2f} GiB + model "
            f"{est['model'] / 2**30:.2f} GiB for seeds={cfg.seeds}, buffer_size={cfg.buffer_size} "
            f"exceeds {what} of {capacity / 2**30:.2f} GiB; lower buffer_size or seeds")
    return est | {"capacity": capacity}


# ---------------------------------------------------------------- divergence guard

GUARDED = ("critic/loss", "critic/q_mean", "actor/loss")


@jax.jit
def _all_finite(tree) -> jax.Array:
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)
              if jnp.issubdtype(x.dtype, jnp.floating)]
    return jnp.all(jnp.stack(leaves))


def check_finite(metrics: dict, learner_state, env_steps: int, last_good: int | None) -> None:
    """Raises DivergenceError naming the step and the first non-finite metric (or parameters)."""
    where = f"last good checkpoint: step {last_good}" if last_good is not None else "no checkpoint yet"
    for key in GUARDED:
        if key in metrics:
            value = np.asarray(metrics[key])
            if not np.all(np.isfinite(value)):
                shown = value.tolist() if value.size > 1 else float(value.reshape(-1)[0])
                raise DivergenceError(f"diverged at env_steps={env_steps}: {key} = {shown}; {where}")
    if not bool(_all_finite(learner_state)):
        raise DivergenceError(f"diverged at env_steps={env_steps}: non-finite parameters; {where}")


# ---------------------------------------------------------------- stop on signal

class SignalStop:
    """Within ``with``: SIGINT/SIGTERM set ``requested``; the loop checkpoints, then stops."""

    def __init__(self):
        self.requested = None

    def _handler(self, signum, frame):
        self.requested = signal.Signals(signum).name

    def __enter__(self):
        self._old = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[sig] = signal.signal(sig, self._handler)
            except ValueError:  # not the main thread: signals stay as they are
                pass
        return self

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        return False


def due(every: int, before: int, after: int) -> bool:
    """Whether a multiple of ``every`` lies in (before, after]."""
    return every > 0 and math.floor(after / every) > math.floor(before / every)
