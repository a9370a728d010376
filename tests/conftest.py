"""Shared test setup: CPU only, and small helpers."""

import os
import time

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


def merged(*arg_lists) -> list[str]:
    """``key=value`` lists joined, a later value replacing an earlier one (the CLI itself
    refuses a key given twice)."""
    out = {}
    for args in arg_lists:
        for arg in args:
            out[arg.split("=", 1)[0]] = arg
    return list(out.values())


@pytest.fixture
def batch():
    return random_batch(jax.random.PRNGKey(7))


# Identical programs (same config in two tests, CLI runs in subprocesses) compile once: the
# runs' own compile_cache=on reads this variable, so every test shares the project's cache.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR",
                      os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".jax_cache"))
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])


def pytest_configure(config):
    # The default set compiles far more than it computes: LLVM's lowest optimisation level cuts
    # XLA's CPU compile time by about a fifth (a subset of it: 264 s -> 215 s on a 2-core CPU).
    # It changes machine code, not what a program computes, and the CLI runs the tests start
    # inherit it. The slow set keeps the default level: its learning test trains for minutes
    # and took 2.1x as long at the lowest one. (Set before any test module starts the backend.)
    flags = os.environ.get("XLA_FLAGS", "")
    if config.option.markexpr == "not slow" and "xla_backend_optimization_level" not in flags:
        os.environ["XLA_FLAGS"] = (flags + " --xla_backend_optimization_level=0").strip()


# A run with a time limit (CI's) spends what is left of it on as many tests as fit: a test
# that would start after ``--time-budget`` seconds is skipped and says why, rather than the
# whole run being killed at the limit with nothing reported.
_START = time.monotonic()


def pytest_addoption(parser):
    parser.addoption("--time-budget", type=float, default=None, metavar="S",
                     help="skip the tests that would start more than S seconds into the run")


def pytest_runtest_setup(item):
    budget = item.config.getoption("--time-budget")
    if budget is not None and time.monotonic() - _START > budget:
        pytest.skip(f"the run's --time-budget of {budget:.0f} s is spent")
