"""The replay behind one small interface, each kind one entry of ``REPLAYS``.

A replay is pure functions over a state pytree that lives on the device with the rest of the
training state:

    init(capacity, example_row) -> state          an empty replay of ``capacity`` rows
    add(state, rows) -> state                      rows with a leading axis R
    sample(state, key, num) -> (rows, picked)      ``num`` rows, and what ``observe`` needs of them
    observe(state, picked, td_error) -> state      the update's |TD error| per sampled row
    nbytes(capacity, example_row) -> int           the bytes of a replay of that size (no allocation)

``observe`` is how a prioritised replay would learn its priorities; one with ``uses_td`` false
(the uniform one) is not called, and the update's TD errors are not even collected. The
memory check (``dea_mjx/train.py: estimate_bytes``) reads ``nbytes``, and under data parallel
each device holds a replay of ``capacity / D`` rows (``dea_mjx/parallel.py``), so a new
replay is one entry here and its module.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax

from dea_mjx import buffer


class Replay(NamedTuple):
    name: str
    init: Callable[[int, Any], Any]
    add: Callable[[Any, Any], Any]
    sample: Callable[[Any, jax.Array, int], tuple[Any, Any]]
    observe: Callable[[Any, Any, jax.Array], Any]
    nbytes: Callable[[int, Any], int]
    uses_td: bool = False


def row_bytes(example: Any) -> int:
    """Bytes of one row shaped like ``example`` (a pytree of single-row arrays)."""
    return sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(example))


UNIFORM = Replay(
    name="uniform",
    init=buffer.init,
    add=buffer.add,
    sample=lambda state, key, num: buffer.sample_indexed(state, key, num),
    observe=lambda state, picked, td_error: state,
    nbytes=lambda capacity, example: capacity * row_bytes(example),
)

REPLAYS: dict[str, Replay] = {UNIFORM.name: UNIFORM}


def register(replay: Replay) -> Replay:
    """Adds (or replaces) a replay: ``replay=<name>`` then uses it."""
    REPLAYS[replay.name] = replay
    return replay
