"""Hand-checkable math of the aggregation rules (paper Table 1 and Sec. 5)."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dea_mjx import aggregation as agg


def brute_force_disagreement(q):
    q = np.asarray(q, np.float64)
    n = q.shape[0]
    pairs = list(itertools.combinations(range(n), 2))
    return sum(np.abs(q[i] - q[j]) for i, j in pairs) / len(pairs)


@pytest.mark.parametrize("n", [2, 3, 10])
def test_disagreement_matches_pairwise_loop(n):
    q = jax.random.normal(jax.random.PRNGKey(n), (n, 4, 6)) * 3.0
    np.testing.assert_allclose(agg.disagreement(q), brute_force_disagreement(q), rtol=1e-5, atol=1e-5)


def test_disagreement_gradient_is_the_pairwise_signs():
    """dδ/dq_k = Σ_j sign(q_k − q_j) / C(N, 2): the actor's gradient through Q̃_κ = m + κ δ."""
    n = 5
    q = jax.random.normal(jax.random.PRNGKey(7), (n, 3))
    grad = jax.grad(lambda v: jnp.sum(agg.disagreement(v)))(q)
    signs = np.sign(np.asarray(q)[:, None] - np.asarray(q)[None, :]).sum(axis=1)
    np.testing.assert_allclose(grad, signs / (n * (n - 1) / 2), rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("n", [2, 3, 10])
def test_disagreement_has_the_sorted_forms_value_and_gradient_ties_included(n):
    """The pairwise sum is the sorted form Σ_k (2k − N + 1) q_(k) / C(N, 2): the same value (for
    N = 2 bit for bit) and the same gradient, at ties too, where a stable sort ranks the later
    member higher (a different subgradient there would change a run's path after a tie)."""
    def sorted_form(q):
        k = jnp.arange(n, dtype=q.dtype).reshape((n,) + (1,) * (q.ndim - 1))
        return jnp.sum((2 * k - n + 1) * jnp.sort(q, axis=0, stable=True), axis=0) / (n * (n - 1) / 2)

    q = jax.random.normal(jax.random.PRNGKey(n), (n, 64))
    q = q.at[1].set(q[0]).at[:, :8].set(0.25)  # ties: members 0 and 1 everywhere, all of them in 8 columns
    value, grad = jax.value_and_grad(lambda v: jnp.sum(agg.disagreement(v)))(q)
    want_value, want_grad = jax.value_and_grad(lambda v: jnp.sum(sorted_form(v)))(q)
    np.testing.assert_allclose(value, want_value, rtol=1e-6)
    np.testing.assert_allclose(grad, want_grad, atol=1e-6)
    if n == 2:
        np.testing.assert_array_equal(agg.disagreement(q), sorted_form(q))


def test_disagreement_hand_values():
    q = jnp.array([[1.0], [4.0], [0.0]])  # pairs: 3, 1, 4 -> mean 8/3
    np.testing.assert_allclose(agg.disagreement(q), [8.0 / 3.0], rtol=1e-6)
    assert float(agg.disagreement(jnp.full((5, 1), 2.5))[0]) == 0.0


def test_disagreement_rejects_single_member():
    with pytest.raises(ValueError, match="at least 2"):
        agg.disagreement(jnp.ones((1, 3)))


def test_dea_with_two_members_and_minus_half_is_min():
    q = jax.random.normal(jax.random.PRNGKey(0), (2, 1000)) * 10.0
    np.testing.assert_allclose(agg.dea(q, -0.5), jnp.min(q, axis=0), atol=1e-5)
    np.testing.assert_allclose(agg.dea(q, 0.0), jnp.mean(q, axis=0), atol=1e-6)
    np.testing.assert_allclose(agg.dea(q, 0.5), jnp.max(q, axis=0), atol=1e-5)


def test_dea_gradient_in_kappa_is_disagreement():
    q = jax.random.normal(jax.random.PRNGKey(1), (4, 3))
    grad = jax.grad(lambda k: jnp.sum(agg.dea(q, k)))(0.3)
    np.testing.assert_allclose(grad, jnp.sum(agg.disagreement(q)), rtol=1e-5)


def test_rules_table():
    from dea_mjx.config import Config
    from dea_mjx.rules import RULES

    q = jnp.array([[1.0, 5.0], [3.0, 2.0], [2.0, 9.0]])
    mask = jnp.array([True, False, True])
    np.testing.assert_allclose(agg.ensemble_min(q), [1.0, 2.0])
    np.testing.assert_allclose(agg.subset_min(q, mask), [1.0, 5.0])
    cfg = Config(algo="redq", ensemble_size=3, redq_subset_size=2)
    np.testing.assert_allclose(RULES["redq"].actor_reference(cfg, q, ()), [2.0, 16.0 / 3.0], rtol=1e-6)
    np.testing.assert_allclose(RULES["sac"].actor_reference(cfg, q, ()), [1.0, 2.0])
    np.testing.assert_allclose(RULES["sac"].target_reference(cfg, q, (), jax.random.PRNGKey(0)), [1.0, 2.0])
    # REDQ's target: the min over the subset its key draws (the draw is the mask's function).
    key = jax.random.PRNGKey(3)
    drawn = agg.random_subset_mask(key, 3, 2)
    np.testing.assert_allclose(RULES["redq"].target_reference(cfg, q, (), key), agg.subset_min(q, drawn))
    kappa = RULES["dea"].init(Config(kappa_bar_init=-0.5, kappa_init=0.25))
    np.testing.assert_allclose(RULES["dea"].target_reference(cfg, q, kappa, key), agg.dea(q, -0.5), rtol=1e-6)
    np.testing.assert_allclose(RULES["dea"].actor_reference(cfg, q, kappa), agg.dea(q, 0.25), rtol=1e-6)
    assert set(RULES) == {"dea", "redq", "sac"}


def test_redq_subset_has_distinct_members_and_changes():
    masks = [agg.random_subset_mask(jax.random.PRNGKey(i), 10, 2) for i in range(20)]
    assert all(int(m.sum()) == 2 for m in masks)
    assert len({tuple(np.asarray(m)) for m in masks}) > 5


def test_kappa_parameterisation_round_trip_and_bounds():
    for kappa in (-0.8, 0.0, 0.5):
        np.testing.assert_allclose(agg.kappa_from_rho(agg.rho_from_kappa(kappa)), kappa, atol=1e-6)
    assert float(agg.kappa_from_rho(jnp.array(50.0))) <= 1.0
    with pytest.raises(ValueError, match="open interval"):
        agg.rho_from_kappa(1.0)
