"""Shared test setup: CPU only, and small helpers."""

import importlib.util
import os
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import pytest  # noqa: E402

from dea_mjx.learner import Batch  # noqa: E402


def random_batch(key, batch_size=32, obs_size=5, action_size=2, terminal_rate=0.2) -> Batch:
    k = jax.random.split(key, 5)
    return Batch(
        obs=jax.random.normal(k[0], (batch_size, obs_size)),
        action=jnp.tanh(jax.random.normal(k[1], (batch_size, action_size))),
        reward=jax.random.normal(k[2], (batch_size,)),
        next_obs=jax.random.normal(k[3], (batch_size, obs_size)),
        terminated=(jax.random.uniform(k[4], (batch_size,)) < terminal_rate).astype(jnp.float32),
    )


def load_tool(name: str):
    """``tools/<name>.py`` as a module (tools/ is scripts, not a package)."""
    path = Path(__file__).resolve().parent.parent / "tools" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def batch():
    return random_batch(jax.random.PRNGKey(7))


# Identical programs (same config in two tests) compile once per session.
jax.config.update("jax_compilation_cache_dir", os.path.join(os.path.dirname(__file__), "..", ".jax_cache"))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
