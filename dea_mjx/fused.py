"""The ensemble critic's passes, one Pallas kernel each, forward and backward.

XLA runs a critic of two hidden layers, q = relu(relu(x W1 + b1) W2 + b2) w3 + b3, as a matmul
per layer and writes each layer's activations, ``[N, B, H]``, to the GPU's memory for the next
kernel to read back, and its backward pass writes as many again. At the faithful regime's sizes
(N = 10, B = 256, H = 256) such a tensor is as large as the critics' parameters, and the update is
bound by that traffic (docs/benchmarks.md, the faithful update). Here one program takes a block
of rows of one member through every layer with the activations on chip, and writes only what
the pass returns: Q ``[N, B]`` (``ensemble_q``). Under differentiation the forward kernel also
saves the two hidden layers' activations (in the matmuls' operand dtype, as they enter the
backward pass's products), and two kernels read them back:

- by rows (member, block of rows): ∂/∂x and the first layer's gradients, the second layer's
  columns in chunks, its backward product summed on chip;
- by columns (member, block of the second layer's columns): W2's, b2's and w3's gradients, the
  minibatch's rows in chunks, each a sum over rows kept on chip.

XLA drops the kernels whose outputs nothing reads: the actor's pass (∂/∂a only) runs no
by-columns kernel. ``critic_kernel=fused`` runs the three passes of an update that differentiate
no critic parameter through these kernels (the target Q̄(s', a'), the rule's inputs on the updated
critics, the actor's Q(s, a_φ)); ``fused_all`` also the critic step's own (line 6).

On a CPU the kernels run in Pallas's interpreter, so that the tests check them there; the
matmuls keep the precision XLA gives float32 on the platform (TF32 on a recent GPU), and with
``matmul_dtype=bfloat16`` they take bfloat16 operands, as the networks' do (the backward pass's
too). On a GPU they beat XLA's passes only with bfloat16 operands and several vmapped seeds: with
float32 operands their matmuls run slower than XLA's, and one seed's pass has too few programs to
fill the card (docs/benchmarks.md, the critic kernels).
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
GRAD_ROWS = 64  # rows per step of the by-columns gradient kernel's loop
GRAD_COLUMNS = 64  # the second hidden layer's columns per program of that kernel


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


def _dot(a: jax.Array, b: jax.Array, dtype: str = "float32", transpose_a: bool = False,
         transpose_b: bool = False) -> jax.Array:
    """``a @ b`` of 2-D arrays (``aᵀ``, ``bᵀ`` where asked), float32 result, on ``dtype`` operands
    (bfloat16 as the networks' matmuls take them)."""
    contracted = ((0 if transpose_a else 1,), (1 if transpose_b else 0,))
    if dtype == "bfloat16":
        return bf16_operands_dot(a, b, *contracted)
    return jax.lax.dot_general(a, b, (contracted, ((), ())), preferred_element_type=jnp.float32)


def _operand(v: jax.Array, dtype: str) -> jax.Array:
    """v as an operand of the output layer's product, which the kernels do as a sum of products
    (a one-column matmul): rounded to bfloat16 where the matmuls take bfloat16 (each product of
    two is exact in float32, as in the networks' bfloat16 matmul of that layer)."""
    v = v.astype(jnp.float32)
    return v.astype(jnp.bfloat16).astype(jnp.float32) if dtype == "bfloat16" else v


def _saved(dtype: str):
    """The dtype the forward kernel saves the activations in: the backward pass's products round
    them to it, and a ReLU's output keeps its sign there (so its derivative, 1 where positive)."""
    return jnp.bfloat16 if dtype == "bfloat16" else jnp.float32


def _first_layer(x_ref, w1_ref, b1_ref, dtype: str) -> jax.Array:
    """The block's first hidden layer, relu(x W1 + b1), ``[rows, H1]``."""
    return jax.nn.relu(_dot(x_ref[...], w1_ref[...], dtype) + b1_ref[...][None, :])


def _forward_kernel(x_ref, w1_ref, b1_ref, w2_ref, b2_ref, w3_ref, q_ref, *saved_refs, chunk: int, dtype: str):
    """Q of one member on one block of rows, less b3 (added outside), from the program's columns
    of the second hidden layer, in chunks, each folded into the output layer's sum at once; with
    ``saved_refs`` (h1, h2), the hidden layers' activations written for the backward pass."""
    h1 = _first_layer(x_ref, w1_ref, b1_ref, dtype)
    if saved_refs:
        saved_refs[0][...] = h1.astype(saved_refs[0].dtype)

    def step(j, q):
        cols = pl.ds(pl.multiple_of(j * chunk, chunk), chunk)
        h2 = jax.nn.relu(_dot(h1, w2_ref[:, cols], dtype) + b2_ref[cols][None, :])
        if saved_refs:
            saved_refs[1][:, cols] = h2.astype(saved_refs[1].dtype)
        return q + jnp.sum(_operand(h2, dtype) * _operand(w3_ref[cols], dtype)[None, :], axis=1)

    q_ref[...] = jax.lax.fori_loop(0, w2_ref.shape[1] // chunk, step, jnp.zeros(q_ref.shape, jnp.float32))


def _rows_grad_kernel(x_ref, w1_ref, b1_ref, w2_ref, b2_ref, w3_ref, g_ref, h1_ref, h2_ref, dx_ref, dw1_ref,
                      db1_ref, *, chunk: int, dtype: str):
    """For ``Σ_b g_b Q(x_b)``, one member on one block of rows: ∂/∂x_b, and this block's parts
    of ∂/∂W1 and ∂/∂b1, through the program's columns of the second hidden layer (linear in
    them: the columns' parts add). ReLU's derivative is 1 where its output is positive, 0
    elsewhere (as JAX's); the biases enter only through the saved activations."""
    del b1_ref, b2_ref
    g = _operand(g_ref[...], dtype)[:, None]

    def step(j, dh1):
        cols = pl.ds(pl.multiple_of(j * chunk, chunk), chunk)
        dz2 = jnp.where(h2_ref[:, cols] > 0, g * _operand(w3_ref[cols], dtype)[None, :], 0.0)
        return dh1 + _dot(dz2, w2_ref[:, cols], dtype, transpose_b=True)

    dh1 = jax.lax.fori_loop(0, w2_ref.shape[1] // chunk, step, jnp.zeros(h1_ref.shape, jnp.float32))
    dz1 = jnp.where(h1_ref[...] > 0, dh1, 0.0)
    dx_ref[...] = _dot(dz1, w1_ref[...], dtype, transpose_b=True)
    dw1_ref[...] = _dot(x_ref[...], dz1, dtype, transpose_a=True)
    db1_ref[...] = jnp.sum(dz1, axis=0)


def _columns_grad_kernel(h1_ref, h2_ref, g_ref, w3_ref, dw2_ref, db2_ref, dw3_ref, *, rows: int, dtype: str):
    """For ``Σ_b g_b Q(x_b)``, one member's ∂/∂W2, ∂/∂b2 and ∂/∂w3 on the program's block of
    the second hidden layer's columns: sums over the minibatch, ``rows`` rows a step."""
    w3 = _operand(w3_ref[...], dtype)[None, :]

    def step(r, sums):
        dw2, db2, dw3 = sums
        span = pl.ds(pl.multiple_of(r * rows, rows), rows)
        g = _operand(g_ref[span], dtype)[:, None]
        h2 = h2_ref[span, :]
        dz2 = jnp.where(h2 > 0, g * w3, 0.0)
        return (dw2 + _dot(h1_ref[span, :], dz2, dtype, transpose_a=True), db2 + jnp.sum(dz2, axis=0),
                dw3 + jnp.sum(g * _operand(h2, dtype), axis=0))

    columns = dw2_ref.shape
    dw2, db2, dw3 = jax.lax.fori_loop(0, h1_ref.shape[0] // rows, step,
                                      (jnp.zeros(columns, jnp.float32), jnp.zeros(columns[1:], jnp.float32),
                                       jnp.zeros(columns[1:], jnp.float32)))
    dw2_ref[...], db2_ref[...], dw3_ref[...] = dw2, db2, dw3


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
    program's warps and pipeline stages, and its columns of the second hidden layer (0: all);
    the by-columns gradient kernel's rows per step and columns per program."""

    rows: int = ROWS
    chunk: int = CHUNK
    warps: int = WARPS
    stages: int = STAGES
    columns: int = COLUMNS
    grad_rows: int = GRAD_ROWS
    grad_columns: int = GRAD_COLUMNS

    def fitted(self, batch: int, width: int) -> "Tile":
        """This tile within a minibatch of ``batch`` rows and a second layer ``width`` wide."""
        columns = min(self.columns or width, width)
        rows = min(self.rows, max(16, pl.next_power_of_2(batch)))
        return self._replace(rows=rows, columns=columns, chunk=min(self.chunk, columns),
                             grad_rows=min(self.grad_rows, rows), grad_columns=min(self.grad_columns, width))


def _call(kernel, grid, in_specs, out_specs, out_shape, tile: Tile, **static):
    """``kernel``'s Pallas call on the tile's warps and stages (on a CPU, interpreted)."""
    from jax.experimental.pallas import triton as plgpu

    return pl.pallas_call(
        functools.partial(kernel, **static),
        out_shape=out_shape,
        grid=grid,
        in_specs=in_specs,
        out_specs=out_specs,
        interpret=interpreted(),
        compiler_params=plgpu.CompilerParams(num_warps=tile.warps, num_stages=tile.stages),
        name=kernel.__name__.strip("_"),
    )


def _prepared(layers: Layers, x: jax.Array, dtype: str, tile: Tile | None, whole_columns: bool = False):
    """The tile fitted to this pass (default: ``TILES[dtype]``; with ``whole_columns``, every
    program on all of the second layer's columns), the padded operands and the number of
    column blocks whose parts the kernels' outputs hold."""
    tile = tile or TILES[dtype]
    tile = (tile._replace(columns=0) if whole_columns else tile).fitted(x.shape[0], layers.w2.shape[2])
    padded, xp = _padded(layers, x, tile.rows)
    return tile, padded, xp, layers.w2.shape[2] // tile.columns


def _grid(layers: Layers, xp: jax.Array, tile: Tile) -> tuple[int, int, int]:
    return layers.w1.shape[0], xp.shape[0] // tile.rows, layers.w2.shape[2] // tile.columns


def _forward(layers: Layers, x: jax.Array, dtype: str, tile: Tile | None, save: bool = False):
    """Q ``[N, B]``; with ``save``, also the saved activations and the padded operands."""
    batch, members = x.shape[0], layers.w1.shape[0]
    tile, padded, xp, parts = _prepared(layers, x, dtype, tile, whole_columns=save)
    out_shape = [jax.ShapeDtypeStruct((members, parts, xp.shape[0]), jnp.float32)]
    out_specs = [pl.BlockSpec((None, None, tile.rows), lambda n, i, j: (n, j, i))]
    if save:
        for width in (layers.w1.shape[2], layers.w2.shape[2]):
            out_shape.append(jax.ShapeDtypeStruct((members, xp.shape[0], width), _saved(dtype)))
            out_specs.append(pl.BlockSpec((None, tile.rows, width), lambda n, i, j: (n, i, 0)))
    outs = _call(_forward_kernel, _grid(padded, xp, tile), _specs(padded, xp, tile.rows, tile.columns),
                 out_specs, out_shape, tile, chunk=tile.chunk, dtype=dtype)(xp, *padded[:5])
    q = jnp.sum(outs[0], axis=1)[:, :batch] + layers.b3[:, None]
    return (q, (padded, xp, *outs[1:])) if save else q


def _rows_grad(padded: Layers, xp: jax.Array, h1, h2, gp: jax.Array, dtype: str, tile: Tile):
    """∂/∂x ``[B_pad, K_pad]``, ∂/∂W1 and ∂/∂b1, every member's and column block's parts summed."""
    (members, k, width), parts = padded.w1.shape, padded.w2.shape[2] // tile.columns
    blocks = xp.shape[0] // tile.rows
    extra_specs = [pl.BlockSpec((None, tile.rows), lambda n, i, j: (n, i)),
                   pl.BlockSpec((None, tile.rows, width), lambda n, i, j: (n, i, 0)),
                   pl.BlockSpec((None, tile.rows, tile.columns), lambda n, i, j: (n, i, j))]
    out_shape = [jax.ShapeDtypeStruct((members, parts) + xp.shape, jnp.float32),
                 jax.ShapeDtypeStruct((members, parts, blocks, k, width), jnp.float32),
                 jax.ShapeDtypeStruct((members, parts, blocks, width), jnp.float32)]
    out_specs = [pl.BlockSpec((None, None, tile.rows, k), lambda n, i, j: (n, j, i, 0)),
                 pl.BlockSpec((None, None, None, k, width), lambda n, i, j: (n, j, i, 0, 0)),
                 pl.BlockSpec((None, None, None, width), lambda n, i, j: (n, j, i, 0))]
    dx, dw1, db1 = _call(_rows_grad_kernel, _grid(padded, xp, tile),
                         [*_specs(padded, xp, tile.rows, tile.columns), *extra_specs], out_specs, out_shape,
                         tile, chunk=tile.chunk, dtype=dtype)(xp, *padded[:5], gp, h1, h2)
    return jnp.sum(dx, axis=(0, 1)), jnp.sum(dw1, axis=(1, 2)), jnp.sum(db1, axis=(1, 2))


def _columns_grad(padded: Layers, h1, h2, gp: jax.Array, dtype: str, tile: Tile):
    """∂/∂W2, ∂/∂b2 and ∂/∂w3 of every member."""
    members, rows, width = h1.shape
    columns = tile.grad_columns
    in_specs = [pl.BlockSpec((None, rows, width), lambda n, j: (n, 0, 0)),
                pl.BlockSpec((None, rows, columns), lambda n, j: (n, 0, j)),
                pl.BlockSpec((None, rows), lambda n, j: (n, 0)),
                pl.BlockSpec((None, columns), lambda n, j: (n, j))]
    out_shape = [jax.ShapeDtypeStruct(padded.w2.shape, jnp.float32),
                 jax.ShapeDtypeStruct(padded.b2.shape, jnp.float32),
                 jax.ShapeDtypeStruct(padded.w3.shape, jnp.float32)]
    out_specs = [pl.BlockSpec((None, width, columns), lambda n, j: (n, 0, j)),
                 pl.BlockSpec((None, columns), lambda n, j: (n, j)),
                 pl.BlockSpec((None, columns), lambda n, j: (n, j))]
    return _call(_columns_grad_kernel, (members, h2.shape[2] // columns), in_specs, out_specs, out_shape, tile,
                 rows=tile.grad_rows, dtype=dtype)(h1, h2, gp, padded.w3)


TILES = {"bfloat16": Tile(), "float32": Tile(chunk=64, columns=64)}


@functools.partial(jax.custom_vjp, nondiff_argnums=(2, 3))
def ensemble_q(layers: Layers, x: jax.Array, dtype: str = "float32", tile: Tile | None = None) -> jax.Array:
    """Every member's Q on the shared input x ``[B, K]``: ``[N, B]``, as ``EnsembleCritic.apply``
    on the stacked parameters; ``tile`` (default: ``TILES[dtype]``) says how the kernels split the
    work."""
    return _forward(layers, x, dtype, tile)


def _ensemble_q_fwd(layers, x, dtype, tile):
    q, saved = _forward(layers, x, dtype, tile, save=True)
    return q, (x, saved)


def _ensemble_q_bwd(dtype, tile, residuals, g):
    x, (padded, xp, h1, h2) = residuals
    batch, features = x.shape
    tile = (tile or TILES[dtype]).fitted(batch, padded.w2.shape[2])  # the forward's rows
    gp = jnp.pad(g, ((0, 0), (0, xp.shape[0] - batch)))  # padded rows: no cotangent, no gradient
    dx, dw1, db1 = _rows_grad(padded, xp, h1, h2, gp, dtype, tile)
    dw2, db2, dw3 = _columns_grad(padded, h1, h2, gp, dtype, tile)
    layers = Layers(dw1[:, :features], db1, dw2, db2, dw3, jnp.sum(g, axis=1))
    return layers, dx[:batch, :features]  # x is every member's input: their parts add


ensemble_q.defvjp(_ensemble_q_fwd, _ensemble_q_bwd)


def critic_q(params, obs: jax.Array, action: jax.Array, matmul_dtype: str = "float32",
             tile: Tile | None = None) -> jax.Array:
    """``EnsembleCritic.apply(params, obs, action)`` through the kernels: ``[N, B]``."""
    return ensemble_q(layers_of(params), jnp.concatenate([obs, action], axis=-1), matmul_dtype, tile)
