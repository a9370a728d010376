"""The ensemble critic's passes that need no gradient of its parameters, one Pallas kernel each.

XLA runs a critic of two hidden layers, q = relu(relu(x W1 + b1) W2 + b2) w3 + b3, as a matmul
per layer and writes each layer's activations, ``[N, B, H]``, to the GPU's memory for the next
kernel to read back. At the faithful regime's sizes (N = 10, B = 256, H = 256) such a tensor is as
large as the critics' parameters, and the update is bound by that traffic
(docs/benchmarks.md, the faithful update). Here one program takes a block of rows of one member
through every layer with the activations on chip, and writes only what the pass returns:
Q ``[N, B]`` (``ensemble_q``), and in its backward pass ∂Q/∂x, which a second kernel computes by
running the block's forward rows again instead of reading them.

Three of an update's five critic passes need nothing more: the target Q̄(s', a'), the rule's
inputs on the updated critics, and the actor's Q(s, a_φ), differentiated in the action only.
The critic step's own pass (line 6) needs every activation for its parameters' gradient and stays
XLA's. ``ensemble_q`` is nonetheless right under any differentiation: the cotangent of the
parameters comes from XLA's autodiff of the same function (``reference_q``), which XLA drops
where nothing reads it.

On a CPU the kernels run in Pallas's interpreter, so that the tests check them there; the
matmuls keep the precision XLA gives float32 on the platform (TF32 on a recent GPU), and with
``matmul_dtype=bfloat16`` they take bfloat16 operands, as the networks' do. On a GPU they beat
XLA's passes only with bfloat16 operands and several vmapped seeds: with float32 operands their
matmuls run slower than XLA's, and one seed's pass has too few programs to fill the card
(docs/benchmarks.md, the critic kernels).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.experimental import pallas as pl

from dea_mjx.networks import bf16_operands_dot

# The default tiles, the fastest of those ``python -m dea_mjx.bench --modes passes`` timed at the
# faithful sizes (docs/benchmarks.md, the critic kernels), one per matmul dtype: with float32
# operands a 128-column chunk of W2 does not fit a program's shared memory.
ROWS = 128  # rows of the minibatch per program
CHUNK = 128  # columns of the second hidden layer per step of a program's loop
WARPS = 8  # a program's GPU warps (its [ROWS, H] activations sit in their registers)
STAGES = 2  # loads of the loop's W2 chunks in flight (Triton's software pipelining)
COLUMNS = 0  # columns of the second hidden layer per program (0: all); their sums add outside


class Layers(NamedTuple):
    """One ensemble's parameters, member axis first: ``x[B, K] → [N, B]``."""

    w1: jax.Array  # [N, K, H1]
    b1: jax.Array  # [N, H1]
    w2: jax.Array  # [N, H1, H2]
    b2: jax.Array  # [N, H2]
    w3: jax.Array  # [N, H2]
    b3: jax.Array  # [N]


def layers_of(params) -> Layers:
    """The stacked ``EnsembleCritic`` parameters (two hidden layers, no LayerNorm) as ``Layers``."""
    mlp = params["params"]["members"]["MLP_0"]
    d0, d1, d2 = (mlp[f"Dense_{i}"] for i in range(3))
    return Layers(d0["kernel"], d0["bias"], d1["kernel"], d1["bias"], d2["kernel"][..., 0], d2["bias"][..., 0])


def supported(hidden: tuple[int, ...], layer_norm: bool) -> str | None:
    """Why the kernels cannot run a critic of these widths, or None where they can. A program's
    blocks are powers of two of at least 16 (the GPU's smallest matmul tile)."""
    if layer_norm:
        return "needs critic_layer_norm=false"
    if len(hidden) != 2:
        return f"needs two hidden layers, got hidden_sizes={list(hidden)}"
    if any(h < 16 or h & (h - 1) for h in hidden):  # then every tile's chunk divides the width
        return f"needs hidden widths that are powers of two >= 16, got hidden_sizes={list(hidden)}"
    return None


def reference_q(layers: Layers, x: jax.Array, matmul_dtype: str = "float32") -> jax.Array:
    """What the kernels compute, in XLA's ops: every member's Q on the shared input, ``[N, B]``."""
    dot = functools.partial(_dot, dtype=matmul_dtype)
    h1 = jax.nn.relu(jax.vmap(lambda w: dot(x, w))(layers.w1) + layers.b1[:, None])
    h2 = jax.nn.relu(jax.vmap(dot)(h1, layers.w2) + layers.b2[:, None])
    return jnp.einsum("nbh,nh->nb", _operand(h2, matmul_dtype), _operand(layers.w3, matmul_dtype)) + layers.b3[:, None]


def _dot(a: jax.Array, b: jax.Array, dtype: str = "float32", transpose_b: bool = False) -> jax.Array:
    """``a @ b`` (or ``a @ bᵀ``) of 2-D arrays, float32 result, on ``dtype`` operands (bfloat16
    as the networks' matmuls take them)."""
    contracted = ((1,), (1 if transpose_b else 0,))
    if dtype == "bfloat16":
        return bf16_operands_dot(a, b, *contracted)
    return jax.lax.dot_general(a, b, (contracted, ((), ())), preferred_element_type=jnp.float32)


def _operand(v: jax.Array, dtype: str) -> jax.Array:
    """v as an operand of the output layer's product, which the kernels do as a sum of products
    (a one-column matmul): rounded to bfloat16 where the matmuls take bfloat16 (each product of
    two is exact in float32, as in the networks' bfloat16 matmul of that layer)."""
    return v.astype(jnp.bfloat16).astype(jnp.float32) if dtype == "bfloat16" else v


def _first_layer(x_ref, w1_ref, b1_ref, dtype: str) -> jax.Array:
    """The block's first hidden layer, relu(x W1 + b1), ``[rows, H1]``."""
    return jax.nn.relu(_dot(x_ref[...], w1_ref[...], dtype) + b1_ref[...][None, :])


def _forward_kernel(x_ref, w1_ref, b1_ref, w2_ref, b2_ref, w3_ref, q_ref, *, chunk: int, dtype: str):
    """Q of one member on one block of rows, less b3 (added outside), from the program's columns
    of the second hidden layer, in chunks, each folded into the output layer's sum at once."""
    h1 = _first_layer(x_ref, w1_ref, b1_ref, dtype)

    def step(j, q):
        cols = pl.ds(pl.multiple_of(j * chunk, chunk), chunk)
        h2 = jax.nn.relu(_dot(h1, w2_ref[:, cols], dtype) + b2_ref[cols][None, :])
        return q + jnp.sum(_operand(h2, dtype) * _operand(w3_ref[cols], dtype)[None, :], axis=1)

    q_ref[...] = jax.lax.fori_loop(0, w2_ref.shape[1] // chunk, step, jnp.zeros(q_ref.shape, jnp.float32))


def _input_grad_kernel(x_ref, w1_ref, b1_ref, w2_ref, b2_ref, w3_ref, g_ref, dx_ref, *, chunk: int,
                       dtype: str):
    """∂(Σ_b g_b Q(x_b))/∂x_b of one member on one block of rows through the program's columns
    of the second hidden layer (linear in them: the columns' parts add), the forward rows run
    again. ReLU's derivative is 1 where its input is positive, 0 elsewhere (as JAX's)."""
    h1 = _first_layer(x_ref, w1_ref, b1_ref, dtype)
    g = _operand(g_ref[...], dtype)[:, None]

    def step(j, dh1):
        cols = pl.ds(pl.multiple_of(j * chunk, chunk), chunk)
        w2 = w2_ref[:, cols]
        z2 = _dot(h1, w2, dtype) + b2_ref[cols][None, :]
        dz2 = jnp.where(z2 > 0, g * _operand(w3_ref[cols], dtype)[None, :], 0.0)
        return dh1 + _dot(dz2, w2, dtype, transpose_b=True)

    dh1 = jax.lax.fori_loop(0, w2_ref.shape[1] // chunk, step, jnp.zeros(h1.shape, jnp.float32))
    dx_ref[...] = _dot(jnp.where(h1 > 0, dh1, 0.0), w1_ref[...], dtype, transpose_b=True)  # h1 > 0 iff z1 > 0


def _padded(layers: Layers, x: jax.Array, rows: int) -> tuple[Layers, jax.Array]:
    """x's features and W1's rows padded with zeros to a power of two >= 16, x's rows to a
    multiple of ``rows``: the same Q on the first B rows."""
    batch, features = x.shape
    k = max(16, pl.next_power_of_2(features))
    b = -(-batch // rows) * rows
    x = jnp.pad(x, ((0, b - batch), (0, k - features)))
    return layers._replace(w1=jnp.pad(layers.w1, ((0, 0), (0, k - features), (0, 0)))), x


def _specs(layers: Layers, x: jax.Array, rows: int, columns: int) -> list:
    """Each operand's block for program (member n, row block i, column block j)."""
    _, k, h1 = layers.w1.shape
    return [pl.BlockSpec((rows, k), lambda n, i, j: (i, 0)),
            pl.BlockSpec((None, k, h1), lambda n, i, j: (n, 0, 0)),
            pl.BlockSpec((None, h1), lambda n, i, j: (n, 0)),
            pl.BlockSpec((None, h1, columns), lambda n, i, j: (n, 0, j)),
            pl.BlockSpec((None, columns), lambda n, i, j: (n, j)),
            pl.BlockSpec((None, columns), lambda n, i, j: (n, j))]


def interpreted() -> bool:
    """Whether the kernels run in Pallas's interpreter: on a CPU, which has no Pallas compiler."""
    return jax.default_backend() == "cpu"


class Tile(NamedTuple):
    """How the kernels split the work: rows per program, the loop's chunk of columns, the
    program's warps and pipeline stages, and its columns of the second hidden layer (0: all)."""

    rows: int = ROWS
    chunk: int = CHUNK
    warps: int = WARPS
    stages: int = STAGES
    columns: int = COLUMNS

    def fitted(self, batch: int, width: int) -> "Tile":
        """This tile within a minibatch of ``batch`` rows and a second layer ``width`` wide."""
        columns = min(self.columns or width, width)
        return self._replace(rows=min(self.rows, max(16, pl.next_power_of_2(batch))), columns=columns,
                             chunk=min(self.chunk, columns))


def _call(kernel, layers: Layers, x: jax.Array, out_shape, out_spec, tile: Tile, dtype: str, extra=(),
          extra_specs=()):
    from jax.experimental.pallas import triton as plgpu

    members, batch = layers.w1.shape[0], x.shape[0]
    return pl.pallas_call(
        functools.partial(kernel, chunk=tile.chunk, dtype=dtype),
        out_shape=out_shape,
        grid=(members, batch // tile.rows, layers.w2.shape[2] // tile.columns),
        in_specs=[*_specs(layers, x, tile.rows, tile.columns), *extra_specs],
        out_specs=out_spec,
        interpret=interpreted(),
        compiler_params=plgpu.CompilerParams(num_warps=tile.warps, num_stages=tile.stages),
        name=kernel.__name__.strip("_"),
    )(x, *layers[:5], *extra)


def _prepared(layers: Layers, x: jax.Array, dtype: str, tile: Tile | None):
    """The tile fitted to this pass (default: ``TILES[dtype]``), the padded operands and the
    number of column blocks whose parts the kernels' outputs hold."""
    tile = (tile or TILES[dtype]).fitted(x.shape[0], layers.w2.shape[2])
    padded, xp = _padded(layers, x, tile.rows)
    return tile, padded, xp, layers.w2.shape[2] // tile.columns


def _forward(layers: Layers, x: jax.Array, dtype: str, tile: Tile | None) -> jax.Array:
    batch, members = x.shape[0], layers.w1.shape[0]
    tile, padded, xp, parts = _prepared(layers, x, dtype, tile)
    q = _call(_forward_kernel, padded, xp, jax.ShapeDtypeStruct((members, parts, xp.shape[0]), jnp.float32),
              pl.BlockSpec((None, None, tile.rows), lambda n, i, j: (n, j, i)), tile, dtype)
    return jnp.sum(q, axis=1)[:, :batch] + layers.b3[:, None]


def _input_grad(layers: Layers, x: jax.Array, g: jax.Array, dtype: str, tile: Tile | None) -> jax.Array:
    (batch, features), members = x.shape, layers.w1.shape[0]
    tile, padded, xp, parts = _prepared(layers, x, dtype, tile)
    gp = jnp.pad(g, ((0, 0), (0, xp.shape[0] - batch)))
    dx = _call(_input_grad_kernel, padded, xp, jax.ShapeDtypeStruct((members, parts) + xp.shape, jnp.float32),
               pl.BlockSpec((None, None, tile.rows, xp.shape[1]), lambda n, i, j: (n, j, i, 0)), tile, dtype,
               extra=(gp,), extra_specs=[pl.BlockSpec((None, tile.rows), lambda n, i, j: (n, i))])
    return jnp.sum(dx, axis=(0, 1))[:batch, :features]  # x is every member's input: their parts add


TILES = {"bfloat16": Tile(), "float32": Tile(chunk=64, columns=64)}


@functools.partial(jax.custom_vjp, nondiff_argnums=(2, 3))
def ensemble_q(layers: Layers, x: jax.Array, dtype: str = "float32", tile: Tile | None = None) -> jax.Array:
    """Every member's Q on the shared input x ``[B, K]``: ``[N, B]``, as ``reference_q``; ``tile``
    (default: ``TILES[dtype]``) says how the kernels split the work."""
    return _forward(layers, x, dtype, tile)


def _ensemble_q_fwd(layers, x, dtype, tile):
    return _forward(layers, x, dtype, tile), (layers, x)


def _ensemble_q_bwd(dtype, tile, residuals, g):
    layers, x = residuals
    _, vjp = jax.vjp(lambda ls: reference_q(ls, x, dtype), layers)  # dropped by XLA where unread
    return vjp(g)[0], _input_grad(layers, x, g, dtype, tile)


ensemble_q.defvjp(_ensemble_q_fwd, _ensemble_q_bwd)


def critic_q(params, obs: jax.Array, action: jax.Array, matmul_dtype: str = "float32",
             tile: Tile | None = None) -> jax.Array:
    """``EnsembleCritic.apply(params, obs, action)`` through the kernels: ``[N, B]``."""
    return ensemble_q(layers_of(params), jnp.concatenate([obs, action], axis=-1), matmul_dtype, tile)
