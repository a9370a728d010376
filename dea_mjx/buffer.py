"""Device-resident replay: a ring buffer as pure functions over a state pytree.

``add`` scatters the new rows at the cursor, so inserting R rows costs O(R) — never a
copy of the whole buffer (Brax's replay shifts everything with ``jnp.roll``). Under
``jit`` with the state donated, XLA updates the buffer in place. ``sample`` draws
uniformly from the filled rows only.
"""

from __future__ import annotations

from typing import Any

import flax.struct
import jax
import jax.numpy as jnp


@flax.struct.dataclass
class ReplayState:
    data: Any  # pytree of arrays [capacity, ...]
    cursor: jax.Array  # next row to write
    size: jax.Array  # filled rows, ≤ capacity

    @property
    def capacity(self) -> int:
        return jax.tree.leaves(self.data)[0].shape[0]


def init(capacity: int, example: Any) -> ReplayState:
    """An empty buffer whose rows look like ``example`` (a pytree of single-row arrays)."""
    data = jax.tree.map(lambda x: jnp.zeros((capacity,) + jnp.shape(x), jnp.asarray(x).dtype), example)
    return ReplayState(data=data, cursor=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))


def add(state: ReplayState, rows: Any) -> ReplayState:
    """Writes ``rows`` (leading axis R ≤ capacity) at the cursor, wrapping around."""
    num_rows = jax.tree.leaves(rows)[0].shape[0]
    capacity = state.capacity
    if num_rows > capacity:
        raise ValueError(f"cannot add {num_rows} rows to a buffer of capacity {capacity}")
    index = (state.cursor + jnp.arange(num_rows)) % capacity
    data = jax.tree.map(lambda buf, new: buf.at[index].set(new.astype(buf.dtype)), state.data, rows)
    return ReplayState(
        data=data,
        cursor=(state.cursor + num_rows) % capacity,
        size=jnp.minimum(state.size + num_rows, capacity),
    )


def sample(state: ReplayState, key: jax.Array, num: int) -> Any:
    """``num`` rows drawn uniformly (with replacement) from the filled part of the buffer."""
    return sample_indexed(state, key, num)[0]


def sample_indexed(state: ReplayState, key: jax.Array, num: int) -> tuple[Any, jax.Array]:
    """``sample``'s rows and the row indices they were read from."""
    index = jax.random.randint(key, (num,), 0, jnp.maximum(state.size, 1))
    return jax.tree.map(lambda buf: buf[index], state.data), index


def nbytes(state: ReplayState) -> int:
    return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(state.data))
