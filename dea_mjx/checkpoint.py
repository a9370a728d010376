"""Checkpoints of the complete training state, with orbax.

A checkpoint holds the device state (params, optimiser states, κ, α, replay contents and
cursor, env states, RNG keys, counters, observation statistics), a small JSON of the host
loop's position, and — on the host backend — a blob with the CPU MuJoCo envs' states.
Orbax writes each step into a temporary folder and renames it when complete, so a kill or an
exception mid-write leaves the previous checkpoint the newest valid one. The host blob is
written (atomically, by rename) *before* its step, so every finished step has one.
"""

from __future__ import annotations

import pickle
import re
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

from dea_mjx.io import write_atomic


class Checkpointer:
    def __init__(self, directory: Path, keep: int):
        self.directory = Path(directory).absolute()
        self.manager = ocp.CheckpointManager(
            self.directory, options=ocp.CheckpointManagerOptions(max_to_keep=keep, create=True))

    def latest(self) -> int | None:
        return self.manager.latest_step()

    def _host_path(self, step: int) -> Path:
        return self.directory / f"host_{step}.pkl"

    def save(self, step: int, state: Any, meta: dict, host: Any = None) -> None:
        if host is not None:
            write_atomic(self._host_path(step), pickle.dumps(host))
        self.manager.save(step, args=ocp.args.Composite(
            state=ocp.args.StandardSave(_nonempty_leaves(state)), meta=ocp.args.JsonSave(meta)))
        self.manager.wait_until_finished()
        kept = set(self.manager.all_steps())
        for path in self.directory.glob("host_*.pkl"):
            if int(re.findall(r"\d+", path.name)[0]) not in kept:
                path.unlink()

    def meta(self, step: int) -> dict:
        """The host loop's position saved with ``step``."""
        out = self.manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))
        return dict(out["meta"])

    def restore(self, step: int, like: Any) -> tuple[Any, dict, Any]:
        """Restores ``step`` onto the structure, shapes and shardings of ``like``."""
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, _nonempty_leaves(like))
        out = self.manager.restore(step, args=ocp.args.Composite(
            state=ocp.args.StandardRestore(abstract), meta=ocp.args.JsonRestore()))
        leaves, treedef = jax.tree.flatten(like)
        restored = [out["state"].get(str(i), leaf) for i, leaf in enumerate(leaves)]
        host_path = self._host_path(step)
        host = pickle.loads(host_path.read_bytes()) if host_path.exists() else None
        return jax.tree.unflatten(treedef, restored), dict(out["meta"]), host

    def close(self) -> None:
        self.manager.close()


def _nonempty_leaves(tree: Any) -> dict:
    """The tree's leaves by flat index, without zero-size arrays (orbax refuses those; MJX
    env states hold some, e.g. actuator activations of models without them)."""
    return {str(i): x for i, x in enumerate(jax.tree.leaves(tree)) if np.size(x) > 0}
