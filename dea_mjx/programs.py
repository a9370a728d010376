"""Compiled programs: the persistent compilation cache, and what each compile cost.

A run compiles few programs (mjx: init, one chunk for warm-up and learning alike, evaluate),
ahead of time through ``jit(...).lower(...).compile()`` so that tracing, lowering and XLA
compilation are timed apart and a cache hit is seen. JAX's persistent cache stores every
compiled executable under ``cache_dir``; a second run of the same configuration (a resume, the
next batch of seeds, the same study cell) loads them instead of compiling again.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Callable

import jax

from dea_mjx.config import ConfigError

_EVENTS = {"hits": 0, "misses": 0}


def _count(event: str, **_) -> None:
    if event == "/jax/compilation_cache/cache_hits":
        _EVENTS["hits"] += 1
    elif event == "/jax/compilation_cache/cache_misses":
        _EVENTS["misses"] += 1


jax.monitoring.register_event_listener(_count)


def cache_dir(setting: str) -> Path | None:
    """``off`` → None; a folder → that folder; ``on`` → ``$JAX_COMPILATION_CACHE_DIR`` when set,
    else ``$XDG_CACHE_HOME/dea_mjx/jax`` (``~/.cache/dea_mjx/jax``)."""
    if setting == "off":
        return None
    if setting != "on":
        return Path(setting).expanduser()
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return Path(os.environ["JAX_COMPILATION_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "dea_mjx" / "jax"


def enable_cache(setting: str) -> Path | None:
    """Points JAX's persistent cache at ``cache_dir(setting)`` (or turns it off); returns it."""
    from jax.experimental.compilation_cache import compilation_cache

    path = cache_dir(setting)
    if path is not None:
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ConfigError(f"compile_cache={setting}: cannot create {path} ({err.strerror})") from None
    target = str(path) if path is not None else None
    if jax.config.jax_compilation_cache_dir != target:
        compilation_cache.reset_cache()  # the cache binds its folder at first use
    jax.config.update("jax_enable_compilation_cache", path is not None)
    jax.config.update("jax_compilation_cache_dir", target)
    # Every program is worth keeping: even the small ones cost a second each on a GPU.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


class Programs:
    """Compiles jitted functions ahead of time and records, per program, its seconds spent
    tracing and lowering, compiling (or loading from the cache), and whether it was a hit."""

    def __init__(self, on_compile: Callable[[str], None] | None = None):
        self.records: dict[str, dict] = {}
        self._on_compile = on_compile or (lambda name: None)

    def compile(self, name: str, jitted, *args) -> Any:
        self._on_compile(name)
        start = time.perf_counter()
        lowered = jitted.lower(*args)
        lowered_at = time.perf_counter()
        hits, misses = _EVENTS["hits"], _EVENTS["misses"]
        compiled = lowered.compile()
        done = time.perf_counter()
        self.records[name] = {"lower_s": round(lowered_at - start, 3),
                              "compile_s": round(done - lowered_at, 3),
                              "cache_hit": _EVENTS["hits"] > hits and _EVENTS["misses"] == misses}
        return compiled

    def lazy(self, name: str, jitted) -> Callable:
        """A function that compiles ``jitted`` for its first arguments, then calls the result."""
        box: dict = {}

        def call(*args):
            if "fn" not in box:
                box["fn"] = self.compile(name, jitted, *args)
            return box["fn"](*args)

        return call

    def summary(self) -> dict:
        total = sum(r["lower_s"] + r["compile_s"] for r in self.records.values())
        return {"programs": self.records, "seconds": round(total, 3),
                "cache_hits": sum(r["cache_hit"] for r in self.records.values()),
                "compiled": len(self.records)}
