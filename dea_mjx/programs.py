"""Compiled programs: the persistent compilation cache, and what each compile cost.

A run compiles few programs (mjx: init, one chunk for warm-up and learning alike, evaluate),
ahead of time through ``jit(...).lower(...).compile()`` so that tracing, lowering and XLA
compilation are timed apart and a cache hit is seen. Two caches under ``cache_dir``:

* JAX's persistent cache stores every compiled executable, keyed by the lowered module: a
  second run of the same configuration (a resume, the next batch of seeds, the same study
  cell) loads them instead of compiling again;
* ``lowered/`` stores the lowered programs themselves (``jax.export``), keyed by the program's
  name, the config keys that enter it, the input shapes, the package versions and a hash of
  this project's source: tracing and lowering the MJX step into a program costs more than
  compiling it from the cache, and a hit skips both. Any change to the code, a package or a
  config key that enters the program is a new key, so a stale program is never used.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pickle
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from importlib import metadata, util
from pathlib import Path
from typing import Any, Callable, ContextManager

import jax

from dea_mjx.config import HOST_ONLY, ConfigError
from dea_mjx.io import write_atomic

_EVENTS = threading.local()  # per thread: programs compile on several at once (``background``)


def _events() -> dict:
    if not hasattr(_EVENTS, "counts"):
        _EVENTS.counts = {"hits": 0, "misses": 0}
    return _EVENTS.counts


def _count(event: str, **_) -> None:
    # JAX reports a cache lookup in the thread that compiles, so each thread counts its own.
    if event == "/jax/compilation_cache/cache_hits":
        _events()["hits"] += 1
    elif event == "/jax/compilation_cache/cache_misses":
        _events()["misses"] += 1


jax.monitoring.register_event_listener(_count)


def resolve_cache(setting: str) -> tuple[Path | None, str | None]:
    """(folder, how a summary names it) of a ``compile_cache`` setting: ``off`` → no cache; a
    folder → that folder, named as written; ``on`` → ``$JAX_COMPILATION_CACHE_DIR`` when set,
    else ``$XDG_CACHE_HOME/dea_mjx/jax`` (``~/.cache/dea_mjx/jax``), named by the variable or
    the home-relative folder, so that a run's summary names no folder of its machine."""
    if setting == "off":
        return None, None
    if setting != "on":
        return Path(setting).expanduser(), setting
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return Path(os.environ["JAX_COMPILATION_CACHE_DIR"]), "$JAX_COMPILATION_CACHE_DIR"
    if os.environ.get("XDG_CACHE_HOME"):
        base, name = Path(os.environ["XDG_CACHE_HOME"]), "$XDG_CACHE_HOME"
    else:
        base, name = Path.home() / ".cache", "~/.cache"
    return base / "dea_mjx" / "jax", f"{name}/dea_mjx/jax"


def cache_dir(setting: str) -> Path | None:
    """The cache folder of a ``compile_cache`` setting (``resolve_cache``)."""
    return resolve_cache(setting)[0]


def cache_label(setting: str) -> str | None:
    """The cache as a run's summary names it (``resolve_cache``)."""
    return resolve_cache(setting)[1]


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
    # JAX also points XLA's GPU autotuning cache into this folder, and that option enters every
    # entry's key: a cache copied elsewhere (another clone, a GPU machine it was carried to)
    # would then miss on every program. The autotuning is only needed on a miss anyway.
    try:
        jax.config.update("jax_persistent_cache_enable_xla_caches", "none")
    except AttributeError:  # a JAX without the option points no other cache into the folder
        pass
    return path


PACKAGES = ("jax", "jaxlib", "flax", "optax", "mujoco", "mujoco-mjx", "brax", "playground")


def source_hash() -> str:
    """A hash of this project's code (dea_mjx/ and envs/): a lowered program is only reused by
    the code that lowered it."""
    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for path in sorted([*root.glob("dea_mjx/**/*.py"), *root.glob("envs/*.py")]):
        digest.update(str(path.relative_to(root)).encode() + path.read_bytes())
    return digest.hexdigest()


def fingerprint(cfg) -> str:
    """What besides the inputs decides a program: the config keys that enter it (the schema's
    ``program`` fact), the packages' versions, the device kind and this project's source."""
    def version(name):
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return None

    keys = {k: v for k, v in cfg.to_dict().items() if k not in HOST_ONLY}
    data = {"config": keys, "versions": {p: version(p) for p in PACKAGES},
            "device": jax.devices()[0].device_kind, "source": source_hash()}
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()


def _deferred(compile_for: Callable) -> Callable:
    """A function that builds its program from its first call's arguments, then reuses it."""
    box: dict = {}

    def call(*args):
        if "fn" not in box:
            box["fn"] = compile_for(*args)
        return box["fn"](*args)

    return call


def _pickled(tree) -> bytes | None:
    """A treedef as bytes, or None where a node's data does not pickle."""
    try:
        return pickle.dumps(tree)
    except (pickle.PicklingError, TypeError, AttributeError):
        return None


def _store(path: Path, data: bytes | None) -> None:
    """Writes ``data`` to ``path`` atomically (a reader never sees half a file); None: nothing."""
    if data is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, data)


def _read_cached(path: Path, tree_path: Path):
    """(exported program, output treedef) from the lowered cache, or None when either is
    missing or cannot be read (a damaged file, or a class its treedef names that is gone):
    the program is then lowered again and the entry rewritten."""
    from jax import export

    if not (path.exists() and tree_path.exists()):
        return None
    try:
        return export.deserialize(bytearray(path.read_bytes())), pickle.loads(tree_path.read_bytes())
    except Exception:  # noqa: BLE001 - any unreadable entry is a miss, never a failed run
        return None


def _can_serialize() -> bool:
    """Exported programs serialize through flatbuffers; without it only the XLA cache is used."""
    return util.find_spec("flatbuffers") is not None


class Programs:
    """Compiles jitted functions ahead of time and records, per program, its seconds spent
    tracing and lowering, compiling (or loading from the cache), and whether it was a hit.
    With a ``lowered`` folder and a config ``fingerprint``, ``compile_flat`` also reuses
    lowered programs (module docstring)."""

    def __init__(self, compiling: Callable[[str], ContextManager] | None = None,
                 lowered: Path | None = None, fingerprint: str | None = None, started: float | None = None):
        self.records: dict[str, dict] = {}
        self._started = started  # time.time() of the run's start: records say when each began
        # Entered while a program compiles (the run's status says so, then what it said before:
        # a chunk compiled at its first call then runs under its own status, not "compiling").
        self._compiling = compiling or (lambda name: contextlib.nullcontext())
        self._lowered = lowered if fingerprint and _can_serialize() else None
        self._fingerprint = fingerprint
        self._pool: ThreadPoolExecutor | None = None  # for programs compiled in the background
        self._pending: list = []

    def compile(self, name: str, jitted, *args, quiet: bool = False) -> Any:
        with self._status(name, quiet):
            start = time.perf_counter()
            return self._finish(name, start, jitted.lower(*args))

    def _status(self, name: str, quiet: bool) -> ContextManager:
        return contextlib.nullcontext() if quiet else self._compiling(name)

    def _finish(self, name: str, start: float, lowered, **extra) -> Any:
        """XLA-compiles ``lowered`` (lowering began at ``start``) and records the program."""
        lowered_at = time.perf_counter()
        began = time.time() - (lowered_at - start)
        counts, on_worker = _events(), threading.current_thread() is not threading.main_thread()
        hits, misses = counts["hits"], counts["misses"]
        compiled = lowered.compile()
        self.records[name] = {**({"at_s": round(began - self._started, 3)} if self._started else {}),
                              "lower_s": round(lowered_at - start, 3),
                              "compile_s": round(time.perf_counter() - lowered_at, 3),
                              "cache_hit": counts["hits"] > hits and counts["misses"] == misses,
                              **({"background": True} if on_worker else {}), **extra}
        return compiled

    def in_background(self, name: str, fn: Callable, *args, **kw) -> Callable:
        """``compile_flat`` on a worker thread, tracing included, while the caller goes on (a
        run that trains on an accelerator leaves the host idle meanwhile); ``args`` may be
        ``jax.ShapeDtypeStruct`` s. The first call waits for the program, and its record says
        how long (``waited_s``)."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="compile")
        future = self._pool.submit(self.compile_flat, name, fn, *args, quiet=True, **kw)
        self._pending.append(future)

        def call(*call_args):
            if not future.done():
                waited = time.perf_counter()
                future.result()
                self.records[name]["waited_s"] = round(time.perf_counter() - waited, 3)
            return future.result()(*call_args)

        return call

    def lazy(self, name: str, jitted) -> Callable:
        """A function that compiles ``jitted`` for its first arguments, then calls the result."""
        return _deferred(lambda *args: self.compile(name, jitted, *args))

    def lazy_flat(self, name: str, fn: Callable, **kw) -> Callable:
        """``compile_flat`` at the first call, for its arguments."""
        return _deferred(lambda *args: self.compile_flat(name, fn, *args, **kw))

    def compile_flat(self, name: str, fn: Callable, *args, donate_state: bool = False,
                     quiet: bool = False) -> Callable:
        """Like ``compile(name, jax.jit(fn), *args)`` on one device, the lowered program kept in
        (and read from) the ``lowered`` cache. Exported programs keep only built-in pytrees, so
        the program works on flat leaves and the output's structure is kept beside it (a
        pickled treedef: with it a hit traces nothing, not even to learn what ``fn`` returns).
        ``donate_state`` donates the first argument's buffers; ``quiet`` skips ``compiling``
        (a program compiled in the background is not what the run is doing)."""
        if self._lowered is None or jax.device_count() > 1:
            return self.compile(name, jax.jit(fn, donate_argnums=0 if donate_state else ()), *args,
                                quiet=quiet)
        from jax import export

        leaves, in_tree = jax.tree.flatten(args)
        traced: dict = {}

        def flat(*xs):
            out_leaves, traced["tree"] = jax.tree.flatten(fn(*jax.tree.unflatten(in_tree, xs)))
            return out_leaves

        donate = tuple(range(jax.tree.structure(args[0]).num_leaves)) if donate_state else ()
        with self._status(name, quiet):
            start = time.perf_counter()
            path = self._lowered / f"{name}-{self._key(name, args)}.bin"
            tree_path = path.with_suffix(".tree")
            cached = _read_cached(path, tree_path)
            from_cache = cached is not None
            if from_cache:
                exported, out_tree = cached
            else:
                exported = export.export(jax.jit(flat, donate_argnums=donate))(*leaves)
                out_tree = traced["tree"]
                _store(tree_path, _pickled(out_tree))
                _store(path, exported.serialize())
            lowered = jax.jit(exported.call, donate_argnums=donate).lower(*leaves)
            compiled = self._finish(name, start, lowered, lowered_from_cache=from_cache)
        return lambda *call_args: jax.tree.unflatten(out_tree, compiled(*jax.tree.leaves(call_args)))

    def _key(self, name: str, args) -> str:
        """The inputs' structure by key paths (a treedef's text holds object addresses), with
        each leaf's shape and dtype."""
        avals = [(jax.tree_util.keystr(path), tuple(x.shape), str(x.dtype))
                 for path, x in jax.tree_util.tree_flatten_with_path(args)[0]]
        data = json.dumps([name, self._fingerprint, avals])
        return hashlib.sha256(data.encode()).hexdigest()[:32]

    def summary(self) -> dict:
        for future in self._pending:  # a program still compiling in the background: its record
            future.exception()  # waits; a failed compile is the caller's error, not the summary's
        total = sum(r["lower_s"] + r["compile_s"] for r in self.records.values())
        return {"programs": self.records, "seconds": round(total, 3),
                "cache_hits": sum(r["cache_hit"] for r in self.records.values()),
                "lowered_from_cache": sum(r.get("lowered_from_cache", False) for r in self.records.values()),
                "compiled": len(self.records)}
