"""Ensemble aggregation rules: the pure math of Table 1 of the DEA paper.

Every function takes ensemble values with the ensemble axis first, ``q[N, ...]``,
and reduces it away. Nothing here knows about networks or optimisers; the rules themselves
(which reference each one uses, what it learns) are objects in ``dea_mjx/rules.py``.

| rule | target reference  Q̄(s', a')              | actor reference  Q̃(s, a) |
|------|-------------------------------------------|---------------------------|
| sac  | min_i Q̄_i                                 | min_i Q_i                 |
| redq | min over a random subset S, |S| = M        | mean_i Q_i                |
| dea  | mean_i Q̄_i + κ̄ · δ̄                        | mean_i Q_i + κ · δ        |
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

def disagreement(q: jax.Array) -> jax.Array:
    """Ensemble disagreement δ({q_i}) = (1 / C(N, 2)) Σ_{i>j} |q_i − q_j| (paper, Sec. 5).

    Summed over the member pairs directly: for the ensembles a critic has (N of 2 to a few
    tens) the N² differences of a broadcast, the pairs i < j kept by a constant mask, are one
    elementwise pass and one reduction that fuse with their neighbours, where a sort would be
    a kernel of its own, and picking the pairs by index a gather (a scatter in the backward
    pass). The result is exactly 0 (and finite) when all members agree; for N = 2 it is
    |q₁ − q₂| exactly, for larger N the sorted form Σ_k (2k − N + 1) q_(k) / C(N, 2) up to the
    order of the sum.

    At a tie (q_i = q_j, i < j) the later member counts as the larger, as a stable sort ranks
    them: the gradient, subgradients at ties included, is the sorted form's, (2k − N + 1) /
    C(N, 2) for the member of rank k. ``q[N, ...] -> [...]``.
    """
    n = q.shape[0]
    if n < 2:
        raise ValueError(f"disagreement needs an ensemble of at least 2 members, got N={n}")
    gap = q[None, :] - q[:, None]  # gap[i, j] = q_j − q_i, every ordered pair
    gap = jnp.where(gap >= 0, gap, -gap)  # |gap|, with the derivative +1 at a tie
    upper = np.triu(np.ones((n, n), bool), k=1).reshape((n, n) + (1,) * (q.ndim - 1))  # i < j
    return jnp.sum(jnp.where(upper, gap, 0.0), axis=(0, 1)) / (n * (n - 1) / 2.0)


def dea(q: jax.Array, kappa: jax.Array) -> jax.Array:
    """DEA reference: mean_i q_i + κ · δ({q_i}) (paper, Table 1). Differentiable in κ."""
    return dea_from(jnp.mean(q, axis=0), disagreement(q), kappa)


def dea_from(mean: jax.Array, delta: jax.Array, kappa: jax.Array) -> jax.Array:
    """The DEA reference from an ensemble's mean and disagreement: m + κ · δ."""
    return mean + kappa * delta


def ensemble_min(q: jax.Array) -> jax.Array:
    """SAC reference: the minimum over all members."""
    return jnp.min(q, axis=0)


def ensemble_mean(q: jax.Array) -> jax.Array:
    """REDQ actor reference: the mean over all members."""
    return jnp.mean(q, axis=0)


def random_subset_mask(key: jax.Array, ensemble_size: int, subset_size: int) -> jax.Array:
    """A boolean mask ``[N]`` with exactly ``subset_size`` distinct members set (REDQ's S)."""
    if not 1 <= subset_size <= ensemble_size:
        raise ValueError(
            f"subset_size must be in [1, ensemble_size={ensemble_size}], got {subset_size}"
        )
    # A random permutation's first M entries: distinct by construction.
    chosen = jax.random.permutation(key, ensemble_size)[:subset_size]
    return jnp.zeros((ensemble_size,), bool).at[chosen].set(True)


def subset_min(q: jax.Array, mask: jax.Array) -> jax.Array:
    """REDQ target reference: min over the members selected by ``mask[N]``."""
    mask = mask.reshape((q.shape[0],) + (1,) * (q.ndim - 1))
    return jnp.min(jnp.where(mask, q, jnp.inf), axis=0)


def kappa_from_rho(rho: jax.Array) -> jax.Array:
    """κ = tanh(ρ): the paper's "tangent transformation" into (−1, 1) (Sec. 6)."""
    return jnp.tanh(rho)


def rho_from_kappa(kappa: float) -> jax.Array:
    """Inverse of :func:`kappa_from_rho`, for initial values κ̄₀ = −0.8, κ₀ = 0."""
    if not -1.0 < kappa < 1.0:
        raise ValueError(f"kappa must lie in the open interval (-1, 1), got {kappa}")
    return jnp.arctanh(jnp.asarray(kappa, jnp.float32))
