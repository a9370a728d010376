"""Replay invariants: wrap-around, sampling only filled rows, O(rows) insert."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dea_mjx import buffer


def rows(start, n):
    return {"x": jnp.arange(start, start + n, dtype=jnp.float32), "v": jnp.ones((n, 3)) * start}


def test_add_wraps_around_and_keeps_newest():
    state = buffer.init(5, {"x": jnp.zeros(()), "v": jnp.zeros(3)})
    state = buffer.add(state, rows(0, 3))
    assert int(state.size) == 3 and int(state.cursor) == 3
    state = buffer.add(state, rows(3, 4))  # 3, 4 at rows 3-4; 5, 6 wrap to rows 0-1
    assert int(state.size) == 5 and int(state.cursor) == 2
    np.testing.assert_array_equal(state.data["x"], [5, 6, 2, 3, 4])


def test_sample_draws_only_filled_rows():
    state = buffer.init(100, {"x": jnp.zeros(()), "v": jnp.zeros(3)})
    state = buffer.add(state, rows(1, 7))  # rows 0-6 filled with 1..7, the rest 0
    sample = buffer.sample(state, jax.random.PRNGKey(0), 2000)
    values = np.asarray(sample["x"])
    assert values.min() >= 1 and values.max() <= 7
    assert set(values.tolist()) == set(range(1, 8))  # every filled row reachable


def test_add_rejects_more_rows_than_capacity():
    state = buffer.init(2, {"x": jnp.zeros(()), "v": jnp.zeros(3)})
    with pytest.raises(ValueError, match="capacity 2"):
        buffer.add(state, rows(0, 3))


def test_insert_is_a_scatter_of_the_new_rows_not_a_copy():
    """The compiled insert touches R rows: one scatter per field, no concatenate/roll of the buffer."""
    state = buffer.init(1_000_000, {"x": jnp.zeros(()), "v": jnp.zeros(3)})
    jaxpr = jax.make_jaxpr(buffer.add)(state, rows(0, 8))
    prims = [eqn.primitive.name for eqn in jaxpr.jaxpr.eqns]
    assert prims.count("scatter") == 2
    assert not {"concatenate", "dynamic_update_slice", "pad"} & set(prims)
    # Every intermediate other than the scatters' outputs is row-sized, not buffer-sized.
    big = [e for e in jaxpr.jaxpr.eqns for v in e.outvars
           if np.prod(v.aval.shape) >= 1_000_000 and e.primitive.name != "scatter"]
    assert not big, [e.primitive.name for e in big]
