"""Actor (tanh-Gaussian) and ensemble critic, in flax.linen.

Shapes are API: observations ``[B, obs]``, actions ``[B, act]``, ensemble values
``q[N, B]`` (ensemble axis first, as everywhere in dea_mjx).
"""

from __future__ import annotations

import functools
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

LOG_STD_MIN = -20.0
LOG_STD_MAX = 2.0


MATMUL_DTYPES = ("float32", "bfloat16")
KERNEL_INITS = {"lecun_normal": nn.initializers.lecun_normal, "lecun_uniform": nn.initializers.lecun_uniform}
SOFTPLUS_MIN_STD = 1e-3  # Brax's NormalTanhDistribution: scale = softplus(raw) + 0.001


@jax.custom_vjp
def bfloat16_matmul(x: jax.Array, w: jax.Array) -> jax.Array:
    """``x @ w`` (x ``[..., in]``, w ``[in, out]``) on bfloat16 operands with float32 accumulation
    and result, in the forward pass and both backward matmuls alike (autodiff alone would run
    the backward ones on float32, the cotangent being float32)."""
    return bf16_operands_dot(x, w, (x.ndim - 1,), (0,))


def bf16_operands_dot(a: jax.Array, b: jax.Array, a_axes: tuple[int, ...], b_axes: tuple[int, ...]) -> jax.Array:
    """Contract ``a_axes`` of a with ``b_axes`` of b on bfloat16 operands, float32 result. XLA:CPU
    has no bf16 × bf16 → f32 dot: there the operands are rounded to bf16 and multiplied in
    float32, which gives the same products (a product of two bf16 numbers is exact in f32)."""
    operand = jnp.float32 if jax.default_backend() == "cpu" else jnp.bfloat16
    a, b = (v.astype(jnp.bfloat16).astype(operand) for v in (a, b))
    return jax.lax.dot_general(a, b, ((a_axes, b_axes), ((), ())), preferred_element_type=jnp.float32)


def _bfloat16_matmul_fwd(x, w):
    return bfloat16_matmul(x, w), (x, w)


def _bfloat16_matmul_bwd(residuals, g):
    x, w = residuals
    dx = bf16_operands_dot(g, w, (g.ndim - 1,), (1,))  # [..., out] · [in, out]ᵀ
    leading = tuple(range(x.ndim - 1))
    dw = bf16_operands_dot(x, g, leading, leading)  # Σ over the leading axes of x ⊗ g
    return dx.astype(x.dtype), dw.astype(w.dtype)


bfloat16_matmul.defvjp(_bfloat16_matmul_fwd, _bfloat16_matmul_bwd)


def _bfloat16_dot(lhs, rhs, dimension_numbers, precision=None, preferred_element_type=None):
    """The ``dot_general`` of a Dense layer (``x[..., in] · w[in, out]``) as ``bfloat16_matmul``:
    the parameters, biases, activations and everything after the matmul stay float32."""
    del precision, preferred_element_type
    assert dimension_numbers == (((lhs.ndim - 1,), (0,)), ((), ())) and rhs.ndim == 2, dimension_numbers
    return bfloat16_matmul(lhs, rhs)


def dense(width: int, matmul_dtype: str = "float32", kernel_init: str = "lecun_normal", **kwargs) -> nn.Dense:
    """``nn.Dense`` whose matmul runs in ``matmul_dtype`` (the parameters are float32 either way,
    so a checkpoint does not depend on it) and whose kernel starts from ``kernel_init``."""
    if matmul_dtype == "bfloat16":
        kwargs["dot_general"] = _bfloat16_dot
    return nn.Dense(width, kernel_init=KERNEL_INITS[kernel_init](), **kwargs)


class MLP(nn.Module):
    """Hidden layers of ``hidden`` units with ReLU, then a linear head of ``out`` units.

    ``layer_norm_at``: where LayerNorm sits in a hidden layer, ``pre_activation`` (Dense → LN →
    ReLU, ours) or ``post_activation`` (Dense → ReLU → LN, Brax's MLP with ``layer_norm``)."""

    hidden: Sequence[int]
    out: int
    layer_norm: bool = False
    matmul_dtype: str = "float32"
    layer_norm_at: str = "pre_activation"
    kernel_init: str = "lecun_normal"

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        layer = functools.partial(dense, matmul_dtype=self.matmul_dtype, kernel_init=self.kernel_init)
        for width in self.hidden:
            x = layer(width)(x)
            if self.layer_norm and self.layer_norm_at == "pre_activation":
                x = nn.LayerNorm()(x)
            x = nn.relu(x)
            if self.layer_norm and self.layer_norm_at == "post_activation":
                x = nn.LayerNorm()(x)
        return layer(self.out)(x)


class Actor(nn.Module):
    """Outputs the mean and the log-std of the pre-tanh Gaussian.

    ``policy_std``: ``exp_clip`` (σ = exp(log σ), log σ clamped to [−20, 2]; ours) or ``softplus``
    (σ = softplus(raw) + 0.001, Brax's ``NormalTanhDistribution``), returned as log σ either way."""

    action_size: int
    hidden: Sequence[int] = (256, 256)
    matmul_dtype: str = "float32"
    policy_std: str = "exp_clip"
    kernel_init: str = "lecun_normal"

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        out = MLP(self.hidden, 2 * self.action_size, matmul_dtype=self.matmul_dtype,
                  kernel_init=self.kernel_init)(obs)
        mean, raw = jnp.split(out, 2, axis=-1)
        if self.policy_std == "softplus":
            return mean, jnp.log(jax.nn.softplus(raw) + SOFTPLUS_MIN_STD)
        return mean, jnp.clip(raw, LOG_STD_MIN, LOG_STD_MAX)


class Critic(nn.Module):
    """One Q(s, a) network: ``[B, obs], [B, act] -> [B]``."""

    hidden: Sequence[int] = (256, 256)
    layer_norm: bool = False
    matmul_dtype: str = "float32"
    layer_norm_at: str = "pre_activation"
    kernel_init: str = "lecun_normal"

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        x = jnp.concatenate([obs, action], axis=-1)
        return MLP(self.hidden, 1, self.layer_norm, self.matmul_dtype, self.layer_norm_at,
                   self.kernel_init)(x)[..., 0]


class EnsembleCritic(nn.Module):
    """N critics as one module via ``nn.vmap``: each member gets its own init; output ``[N, B]``.

    The parameters are always stacked on a leading member axis; ``form`` says how they run,
    the same function in each up to float rounding in the reductions:

    - ``vmap``: one input for all members. XLA folds the first layer of all members into one
      matmul, ``[B, in] · [in, N · out]``, so on a GPU it transposes the stored ``[N, in, out]``
      kernels (online and target) to that layout on every pass.
    - ``batched``: the input broadcast on the member axis, so that every layer, the first too,
      is a batched matmul over the kernels as they are stored: no transposes of them.
    - ``loop``: member by member, N matmuls per layer. On a CPU with LayerNorm the loop is the
      faster one (the benchmark's ``members`` mode measures it); on a GPU the batched forms
      launch one kernel per layer for all members.
    """

    ensemble_size: int
    hidden: Sequence[int] = (256, 256)
    layer_norm: bool = False
    form: str = "vmap"
    matmul_dtype: str = "float32"
    layer_norm_at: str = "pre_activation"
    kernel_init: str = "lecun_normal"

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        member_args = (self.hidden, self.layer_norm, self.matmul_dtype, self.layer_norm_at, self.kernel_init)
        if self.form == "loop" and not self.is_initializing():
            stacked = self.variables["params"]["members"]
            member = Critic(*member_args)
            return jnp.stack([member.apply({"params": jax.tree.map(lambda w: w[i], stacked)}, obs, action)
                              for i in range(self.ensemble_size)])
        shared = self.form == "vmap" or self.is_initializing()  # one init either way
        if not shared:
            obs, action = (jnp.broadcast_to(x, (self.ensemble_size,) + x.shape) for x in (obs, action))
        members = nn.vmap(
            Critic,
            variable_axes={"params": 0},
            split_rngs={"params": True},
            in_axes=None if shared else 0,
            out_axes=0,
            axis_size=self.ensemble_size,
        )
        return members(*member_args, name="members")(obs, action)


def tanh_gaussian_log_prob(mean: jax.Array, log_std: jax.Array, u: jax.Array) -> jax.Array:
    """log π(tanh(u)) for u ~ N(mean, std), with the tanh change-of-variables correction.

    log(1 − tanh(u)²) = 2 (log 2 − u − softplus(−2u)), the numerically stable form.
    """
    gaussian = -0.5 * (((u - mean) / jnp.exp(log_std)) ** 2) - log_std - 0.5 * jnp.log(2 * jnp.pi)
    correction = 2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u))
    return jnp.sum(gaussian - correction, axis=-1)


def sample_action(
    actor: Actor, params, obs: jax.Array, key: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """a = tanh(u), u ~ N(mean, std), reparameterised; returns ``(a[B, act], log_prob[B])``."""
    mean, log_std = actor.apply(params, obs)
    u = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape, mean.dtype)
    return jnp.tanh(u), tanh_gaussian_log_prob(mean, log_std, u)


def deterministic_action(actor: Actor, params, obs: jax.Array) -> jax.Array:
    """The evaluation action tanh(mean)."""
    mean, _ = actor.apply(params, obs)
    return jnp.tanh(mean)
