"""The critic kernels (``critic_kernel=fused`` and ``fused_all``): the same function as the
critics XLA runs, its gradients, under the seeds' vmap and in a whole update; and their GPU
lowering, which a CPU can produce (Pallas emits Triton's IR before any GPU compiler sees it)."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import random_batch
from dea_mjx import fused
from dea_mjx.config import load_config
from dea_mjx.learner import make_learner
from dea_mjx.networks import EnsembleCritic


def critic_and_params(n=4, obs=5, act=2, hidden=(32, 64), seed=0):
    critic = EnsembleCritic(n, hidden)
    params = critic.init(jax.random.PRNGKey(seed), jnp.zeros((1, obs)), jnp.zeros((1, act)))
    # away from the initialisation, so that every member and ReLU pattern differs
    leaves, tree = jax.tree.flatten(params)
    keys = jax.random.split(jax.random.PRNGKey(seed + 1), len(leaves))
    return critic, jax.tree.unflatten(tree, [w + 0.1 * jax.random.normal(k, w.shape) for w, k in zip(leaves, keys)])


@pytest.mark.parametrize("batch_size, tile", [(37, fused.Tile()), (64, fused.Tile(rows=16, chunk=16, warps=4)),
                                              (40, fused.Tile(rows=16, chunk=16, columns=32))])
def test_the_kernel_computes_every_members_q_as_the_critic_does(batch_size, tile):
    critic, params = critic_and_params()
    rows = random_batch(jax.random.PRNGKey(3), batch_size)
    x = jnp.concatenate([rows.obs, rows.action], -1)
    expected = critic.apply(params, rows.obs, rows.action)
    got = fused.ensemble_q(fused.layers_of(params), x, "float32", tile)
    assert got.shape == expected.shape == (4, batch_size)
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)


def test_the_gradients_are_the_critics_in_the_action_and_in_the_parameters():
    critic, params = critic_and_params()
    rows = random_batch(jax.random.PRNGKey(4), 48)
    weights = jax.random.normal(jax.random.PRNGKey(5), (4, 48))  # a cotangent unlike every member's

    def loss(q_fn, p, action):
        return jnp.sum(weights * jnp.tanh(q_fn(p, rows.obs, action)))

    # the second layer's columns in two programs' parts
    split = functools.partial(fused.critic_q, tile=fused.Tile(rows=16, chunk=16, columns=32))

    for q_fn in (fused.critic_q, split):
        for argnum in (0, 1):
            expected = jax.grad(lambda *a: loss(critic.apply, *a), argnum)(params, rows.action)
            got = jax.grad(lambda *a: loss(q_fn, *a), argnum)(params, rows.action)
            for e, g in zip(jax.tree.leaves(expected), jax.tree.leaves(got)):
                np.testing.assert_allclose(g, e, rtol=1e-4, atol=1e-5)


def test_bfloat16_operands_match_the_networks_bfloat16_matmuls():
    critic, params = critic_and_params()
    bf16 = EnsembleCritic(4, (32, 64), matmul_dtype="bfloat16")
    rows = random_batch(jax.random.PRNGKey(6), 32)
    expected = bf16.apply(params, rows.obs, rows.action)
    got = fused.critic_q(params, rows.obs, rows.action, "bfloat16")
    np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-4)
    assert float(jnp.max(jnp.abs(got - critic.apply(params, rows.obs, rows.action)))) > 0  # bf16 did round


def test_bfloat16_gradients_match_the_networks_bfloat16_backward_pass():
    """The backward kernels round each product's operands to bfloat16 as the networks' bfloat16
    matmuls do (``networks.bfloat16_matmul``'s backward), the cotangents too."""
    _, params = critic_and_params()
    bf16 = EnsembleCritic(4, (32, 64), matmul_dtype="bfloat16")
    rows = random_batch(jax.random.PRNGKey(9), 40)
    weights = jax.random.normal(jax.random.PRNGKey(10), (4, 40))

    def loss(q_fn, p, action):
        return jnp.sum(weights * q_fn(p, rows.obs, action) ** 2)

    fused_bf16 = functools.partial(fused.critic_q, matmul_dtype="bfloat16")
    expected = jax.grad(lambda *a: loss(bf16.apply, *a), (0, 1))(params, rows.action)
    got = jax.grad(lambda *a: loss(fused_bf16, *a), (0, 1))(params, rows.action)
    for e, g in zip(jax.tree.leaves(expected), jax.tree.leaves(got)):
        np.testing.assert_allclose(g, e, rtol=1e-5, atol=1e-5)  # float32 operands: off by several percent


def test_the_kernels_map_over_seeds():
    """Q and its gradients in the parameters and the action, the seeds vmapped as training maps
    them (a grid axis more for every kernel)."""
    critic, params = critic_and_params()
    seeds = jax.tree.map(lambda w: jnp.stack([w, 0.5 * w, -w]), params)
    rows = random_batch(jax.random.PRNGKey(7), 16)

    def loss(q_fn, p, action):
        return jnp.sum(q_fn(p, rows.obs, action) ** 2)

    got = jax.vmap(fused.critic_q, in_axes=(0, None, None))(seeds, rows.obs, rows.action)
    grads = jax.vmap(jax.grad(lambda *a: loss(fused.critic_q, *a), (0, 1)), in_axes=(0, None))(seeds, rows.action)
    for i in range(3):
        one = jax.tree.map(lambda w: w[i], seeds)
        np.testing.assert_allclose(got[i], critic.apply(one, rows.obs, rows.action), rtol=1e-5, atol=1e-5)
        expected = jax.grad(lambda *a: loss(critic.apply, *a), (0, 1))(one, rows.action)
        for e, g in zip(jax.tree.leaves(expected), jax.tree.leaves(grads)):
            np.testing.assert_allclose(g[i], e, rtol=1e-4, atol=1e-5)


def test_the_actors_pass_computes_no_gradient_of_the_critics_parameters():
    """The by-columns kernel (W2's gradient) runs only where its outputs are read: the compiled
    gradient in the action has no matmul of W2's gradient block ``[H1, grad_columns]``, the
    gradient in the parameters has it and no ∂/∂x block ``[rows, K]``."""
    _, params = critic_and_params(hidden=(32, 64))
    obs = jnp.zeros((48, 5))
    in_action = jax.jit(jax.grad(lambda a: jnp.sum(fused.critic_q(params, obs, a))))
    in_params = jax.jit(jax.grad(lambda p: jnp.sum(fused.critic_q(p, obs, jnp.zeros((48, 2))))))
    action_text = in_action.lower(jnp.zeros((48, 2))).compile().as_text()
    params_text = in_params.lower(params).compile().as_text()
    w2_block, dx_block = "f32[32,64]{1,0} dot(", "f32[64,16]{1,0} dot("
    assert w2_block in params_text and dx_block not in params_text
    assert w2_block not in action_text and dx_block in action_text


@pytest.mark.parametrize("algo, kernel", [("dea", "fused"), ("sac", "fused"), ("dea", "fused_all")])
def test_an_update_with_the_kernels_is_the_update_with_xlas_passes(algo, kernel):
    batch = random_batch(jax.random.PRNGKey(8), 32)
    states = []
    for kernel in ("xla", kernel):
        cfg = load_config([f"algo={algo}", "ensemble_size=4", "hidden_sizes=[32,32]", f"critic_kernel={kernel}"])
        learner = make_learner(cfg, 5, 2)
        state, update = learner.init(jax.random.PRNGKey(0)), jax.jit(learner.update)
        for i in range(3):
            state, metrics = update(state, batch, jax.random.PRNGKey(10 + i))
        states.append((state, metrics))
    (a, ma), (b, mb) = states
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(y, x, rtol=1e-4, atol=1e-5)
    assert ma.keys() == mb.keys()


@pytest.mark.parametrize("dtype", ["float32", "bfloat16"])
def test_the_kernels_lower_for_a_gpu_on_this_cpu(dtype, monkeypatch):
    """A pass differentiated in the parameters and the action, lowered for CUDA, holds the three
    kernels (forward, by rows, by columns) as Triton calls: what Pallas refuses to lower fails
    here, without a GPU."""
    monkeypatch.setattr(fused, "interpreted", lambda: False)
    critic, params = critic_and_params(n=10, obs=11, act=3, hidden=(256, 256))
    seeds = jax.tree.map(lambda w: jnp.stack([w, w]), params)
    obs = jnp.zeros((2, 256, 11))

    def critic_pass(p, action):
        return jnp.sum(jax.vmap(fused.critic_q, in_axes=(0, 0, 0, None))(p, obs, action, dtype) ** 2)

    lowered = jax.jit(jax.grad(critic_pass, (0, 1))).trace(seeds, jnp.zeros((2, 256, 3))).lower(
        lowering_platforms=("cuda",))
    assert lowered.as_text().count("__gpu$xla.gpu.triton") == 3


@pytest.mark.parametrize("dtype", ["float32", "bfloat16"])
def test_the_default_tiles_fit_a_programs_shared_memory(dtype):
    """The pipelined chunks of W2 a program holds (``stages`` of ``[H1, chunk]``, at the width the
    paper's critics have) within the 227 KiB an H100's or H200's block may use: a 128-column
    float32 chunk at 2 stages asked for 256 KiB there and did not compile."""
    tile = fused.TILES[dtype]
    assert 256 * tile.chunk * jnp.dtype(dtype).itemsize * tile.stages <= 227 * 1024
