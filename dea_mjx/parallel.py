"""Past one device with JAX's own SPMD machinery: a 1-D device mesh and ``shard_map``.

Two strategies (``device_strategy``), over ``devices`` = D devices:

* ``seeds``: the vmapped seed axis is split over the devices; each runs ``seeds / D`` seeds,
  with no communication at all. A seed's computation is the one a 1-seed run does.
* ``data``: every seed is spread over all devices. Each holds ``parallel_envs / D`` envs and
  ``buffer_size / D`` replay rows and draws ``batch_size / D`` of each minibatch; the learner
  averages every gradient over the devices (``lax.pmean``), so the parameters, replicated on
  every device, stay identical. Arrays carry a leading device axis: ``[D, seeds, ...]``.

Several hosts: call ``jax.distributed.initialize()`` first (``dea_mjx.run`` does when
``DEA_MJX_COORDINATOR`` is set, see README); ``jax.devices()`` then lists every host's devices
and the same program runs on all of them.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any, Callable

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from dea_mjx.backends import BACKENDS
from dea_mjx.config import Config, ConfigError

AXIS = "devices"
SEEDS = "seeds"  # the vmapped seed axis: env steps reduce "did any env finish?" over it


def map_seeds(fn: Callable, seeds: int, seeded: int = 1, shared: int = 0, squeeze: bool = True) -> Callable:
    """``fn`` over a leading seed axis of ``seeds`` entries in its first ``seeded`` arguments
    (the ``shared`` ones after them are the same for every seed).

    Several seeds: ``vmap`` with axis name ``SEEDS``. One seed (with ``squeeze``): ``fn`` on
    the arrays without that axis, the axis put back on the outputs: XLA on CPU runs
    reductions over the middle axis of a ``[1, B, F]`` array far slower than over ``[B, F]``
    (LayerNorm's parameter gradients), and an unbatched predicate keeps every ``lax.cond`` a
    real branch."""
    if seeds > 1 or not squeeze:
        return jax.vmap(fn, in_axes=(0,) * seeded + (None,) * shared, axis_name=SEEDS)

    def squeezed(*args):  # reshapes (bitcasts to XLA), so donated buffers stay in place
        args = [jax.tree.map(lambda x: jax.lax.squeeze(x, (0,)), a) for a in args[:seeded]] + list(args[seeded:])
        return jax.tree.map(lambda x: jax.lax.expand_dims(x, (0,)), fn(*args))

    return squeezed


def maybe_initialize_distributed() -> None:
    """Joins a multi-host job when ``DEA_MJX_COORDINATOR`` (host:port) is set: the process
    count and this process's index come from ``DEA_MJX_NUM_PROCESSES`` / ``DEA_MJX_PROCESS_ID``."""
    address = os.environ.get("DEA_MJX_COORDINATOR")
    if not address:
        return
    try:
        jax.distributed.initialize(coordinator_address=address,
                                   num_processes=int(os.environ["DEA_MJX_NUM_PROCESSES"]),
                                   process_id=int(os.environ["DEA_MJX_PROCESS_ID"]))
    except KeyError as err:
        raise ConfigError(f"DEA_MJX_COORDINATOR is set but {err.args[0]} is not") from None


def device_count(cfg: Config) -> int:
    """The devices a run uses: ``devices``, or with 0 all of them on GPU and one on CPU. With
    ``devices=0`` and strategy ``seeds``, the largest count that divides ``seeds``."""
    available = jax.device_count()
    if cfg.devices > available:
        raise ConfigError(f"devices={cfg.devices} but only {available} {jax.default_backend()} "
                          f"device(s) are visible")
    if cfg.devices:
        return cfg.devices
    if jax.default_backend() == "cpu":
        return 1
    return math.gcd(cfg.seeds, available) if cfg.device_strategy == "seeds" else available


def check_divisible(cfg: Config, devices: int, backend) -> None:
    """One-line errors for layouts the strategy cannot split evenly (``backend``: its entry in
    ``dea_mjx.backends.BACKENDS``)."""
    if devices == 1:
        return
    if cfg.device_strategy == "seeds":
        if cfg.seeds % devices:
            raise ConfigError(f"device_strategy=seeds splits seeds={cfg.seeds} over devices={devices}: "
                              f"seeds must be a multiple of devices")
        return
    if not backend.envs_in_program:
        in_program = ", ".join(b.name for b in BACKENDS.values() if b.envs_in_program)
        raise ConfigError(f"device_strategy=data needs a backend whose envs step inside the compiled "
                          f"program (backend={in_program}); {backend.name} envs step outside it: "
                          f"use device_strategy=seeds")
    for key in ("parallel_envs", "batch_size", "buffer_size"):
        if getattr(cfg, key) % devices:
            raise ConfigError(f"device_strategy=data splits {key}={getattr(cfg, key)} over "
                              f"devices={devices}: it must be a multiple of devices")


def local_config(cfg: Config, devices: int) -> Config:
    """One device's slice of a data-parallel seed: its envs, its minibatch share, and a replay
    of ``buffer_size / D`` rows (each device's replay holds what its own envs collect)."""
    if cfg.device_strategy != "data" or devices == 1:
        return cfg
    return dataclasses.replace(cfg, parallel_envs=cfg.parallel_envs // devices,
                               batch_size=cfg.batch_size // devices,
                               buffer_size=cfg.buffer_size // devices)


def make_mesh(devices: int) -> Mesh:
    return Mesh(np.asarray(jax.devices()[:devices]), (AXIS,))


class Spread:
    """Wraps per-seed functions into whole-run ones for a strategy and device count.

    ``per_seed(fn, seeded, shared)`` maps ``fn``'s first ``seeded`` arguments over the seed
    axis (leaves ``[seeds, ...]``, or ``[D, seeds, ...]`` for ``data``) and splits them over the
    devices; the ``shared`` arguments after them are the same on every device. ``first_device`` gives the replicated
    view of a data-parallel state (device 0's copy), which evaluation and the final params use.
    """

    def __init__(self, cfg: Config, devices: int):
        self.devices = devices
        self.data = cfg.device_strategy == "data" and devices > 1
        self.mesh = make_mesh(devices) if devices > 1 else None
        self.axis_name = AXIS if self.data else None
        # Seeds in one device's program: all of them under data, a D-th under seeds.
        self.local_seeds = cfg.seeds if self.data else cfg.seeds // devices
        # The name a program's env steps reduce their reset predicate over (None: one seed).
        self.seeds_axis = SEEDS if self.local_seeds > 1 else None

    def per_seed(self, fn: Callable, seeded: int = 1, shared: int = 0, squeeze: bool = True) -> Callable:
        mapped = map_seeds(fn, self.local_seeds, seeded, shared, squeeze)
        if self.mesh is None:
            return mapped
        body = _without_device_axis(mapped, seeded) if self.data else mapped
        return jax.shard_map(body, mesh=self.mesh, in_specs=(P(AXIS),) * seeded + (P(),) * shared,
                             out_specs=P(AXIS), check_vma=False)

    def init_keys(self, keys: jax.Array) -> jax.Array:
        """Seed keys [seeds, 2] laid out for ``per_seed(init)``: ``[D, seeds, 2]`` for data."""
        if not self.data:
            return self.place_seeds(keys)
        return self._split(np.broadcast_to(np.asarray(keys), (self.devices,) + keys.shape))

    def place_seeds(self, tree: Any) -> Any:
        """Arrays with a leading seed axis, split over the devices under ``seeds`` (under
        ``data`` they are used on the replicated view and stay where they are)."""
        return tree if self.data else self._split(tree)

    def _split(self, tree: Any) -> Any:
        if self.mesh is None:
            return tree
        return jax.device_put(tree, NamedSharding(self.mesh, P(AXIS)))

    def first_device(self, state: Any) -> Any:
        return jax.tree.map(lambda x: x[0], state) if self.data else state

    def replica_gap(self, tree: Any) -> float:
        """Largest difference between a data-parallel tree's device copies (0.0 = in sync)."""
        if not self.data:
            return 0.0
        return max((float(np.max(np.abs(np.asarray(x) - np.asarray(x)[:1]))) for x in jax.tree.leaves(tree)
                    if np.size(x)), default=0.0)

    def describe(self) -> dict:
        return {"devices": self.devices, "device_strategy": "data" if self.data else "seeds",
                "device_kind": jax.devices()[0].device_kind}


def _without_device_axis(fn: Callable, seeded: int) -> Callable:
    """Under ``data`` each device sees its seeded arguments as ``[1, seeds, ...]``: ``fn`` runs
    on ``[seeds, ...]`` and its outputs get the device axis back."""
    def body(*args):
        args = [jax.tree.map(lambda x: x[0], a) for a in args[:seeded]] + list(args[seeded:])
        return jax.tree.map(lambda x: x[None], fn(*args))
    return body


def device_change(out: Path, spread: "Spread") -> str | None:
    """How ``spread``'s device layout differs from the run's in ``out`` ("devices: 2 -> 1"),
    or None: a checkpoint's shapes follow the layout (data parallel changes them)."""
    from omegaconf import OmegaConf

    saved = (OmegaConf.to_container(OmegaConf.load(Path(out) / "config.yaml")) or {}).get("derived", {})
    now = spread.describe()
    for name in ("devices", "device_strategy"):
        if name in saved and saved[name] != now[name]:
            return f"{name}: {saved[name]} -> {now[name]}"
    return None


def check_devices(out: Path, spread: "Spread") -> None:
    """A resume keeps the device layout."""
    change = device_change(out, spread)
    if change:
        raise ConfigError(f"resume=true cannot change {change}; start a new out_dir instead")
