"""Algorithm 1's update: the κ gradients, the SAC identity, trace-once and learning sanity."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import random_batch

from dea_mjx import aggregation as agg
from dea_mjx.config import Config
from dea_mjx.learner import adam_form, critic_form, make_learner
from dea_mjx.rules import RULES, kappa_bar_loss, kappa_loss, unread_keys

GAMMA = 0.99


def hand_batch():
    """Four samples: two terminal, residual signs mixed, and one zero disagreement."""
    q_tilde = jnp.array([1.0, 2.0, -1.0, 0.5])
    reward = jnp.array([0.5, 3.0, 0.0, 1.0])
    terminated = jnp.array([0.0, 1.0, 0.0, 1.0])
    log_prob = jnp.array([-1.0, 0.2, 0.0, -0.5])
    m_bar = jnp.array([0.3, 1.0, -2.0, 0.0])
    d_bar = jnp.array([0.2, 0.5, 1.0, 0.0])
    return q_tilde, reward, terminated, log_prob, m_bar, d_bar


def test_kappa_bar_gradient_is_the_closed_form():
    q_tilde, reward, terminated, log_prob, m_bar, d_bar = hand_batch()
    alpha, rho_bar = 0.7, jnp.arctanh(-0.8)
    discount = GAMMA * (1.0 - terminated)
    base = reward - discount * alpha * log_prob
    grad = jax.grad(lambda r: kappa_bar_loss(r, q_tilde, base, m_bar, d_bar, discount)[0])(rho_bar)
    y = base + discount * (m_bar + jnp.tanh(rho_bar) * d_bar)
    closed = -GAMMA * jnp.mean((1.0 - terminated) * jnp.sign(q_tilde - y)) * (1 - jnp.tanh(rho_bar) ** 2)
    assert np.isfinite(float(grad))
    np.testing.assert_allclose(grad, closed, rtol=1e-6)
    # Worked by hand: y = [0.5+.99*(.7+.3-.64*... )] -> signs (+?); check the mask explicitly:
    # the terminal samples (1, 3) contribute 0, samples 0 and 2 contribute -γ·sign each.
    signs = np.sign(np.asarray(q_tilde - y))
    expected = -GAMMA * (signs[0] + signs[2]) / 4 * (1 - 0.8**2)
    np.testing.assert_allclose(grad, expected, rtol=1e-5)


def test_kappa_bar_gradient_equals_autodiff_of_literal_loss_where_defined():
    key = jax.random.PRNGKey(3)
    k = jax.random.split(key, 5)
    q_tilde = jax.random.normal(k[0], (64,))
    base = jax.random.normal(k[1], (64,))
    m_bar = jax.random.normal(k[2], (64,))
    d_bar = jax.random.uniform(k[3], (64,), minval=0.1, maxval=2.0)
    discount = GAMMA * (jax.random.uniform(k[4], (64,)) > 0.3)

    def literal(rho_bar):
        y = base + discount * (m_bar + jnp.tanh(rho_bar) * d_bar)
        return jnp.mean(jnp.abs(q_tilde - y) / d_bar)

    rho_bar = jnp.array(-0.4)
    ours = kappa_bar_loss(rho_bar, q_tilde, base, m_bar, d_bar, discount)[0]
    np.testing.assert_allclose(ours, literal(rho_bar), rtol=1e-6)
    np.testing.assert_allclose(
        jax.grad(lambda r: kappa_bar_loss(r, q_tilde, base, m_bar, d_bar, discount)[0])(rho_bar),
        jax.grad(literal)(rho_bar),
        rtol=1e-5,
    )


def test_kappa_gradient_is_the_closed_form_and_finite_at_zero_disagreement():
    m = jnp.array([1.0, 2.0, 0.0, 3.0])
    d = jnp.array([0.5, 0.0, 2.0, 1.0])  # sample 1: δ = 0
    y = jnp.array([2.0, 1.0, -1.0, 3.5])
    rho = jnp.array(0.3)
    loss, _ = kappa_loss(rho, m, d, y)
    grad = jax.grad(lambda r: kappa_loss(r, m, d, y)[0])(rho)
    residual = m + jnp.tanh(rho) * d - y
    assert np.isfinite(float(loss)) and np.isfinite(float(grad))
    np.testing.assert_allclose(grad, jnp.mean(jnp.sign(residual)) * (1 - jnp.tanh(rho) ** 2), rtol=1e-6)
    # By hand: residuals ≈ [-0.85, 1.0, 1.58, -0.21] -> signs [-1, 1, 1, -1] -> mean 0.
    np.testing.assert_allclose(grad, 0.0, atol=1e-7)


def test_zero_disagreement_update_is_finite():
    """Identical members (all δ = 0) must still give a finite DEA update."""
    spec = Config(ensemble_size=3, hidden_sizes=(16, 16))
    learner = make_learner(spec, 5, 2)
    state = learner.init(jax.random.PRNGKey(0))
    same = jax.tree.map(lambda x: jnp.broadcast_to(x[:1], x.shape), state.critic_params)
    state = state.replace(critic_params=same, target_params=same)
    new_state, metrics = jax.jit(learner.update)(state, random_batch(jax.random.PRNGKey(1)), jax.random.PRNGKey(2))
    assert float(metrics["ensemble/target_disagreement"]) == 0.0
    for leaf in jax.tree.leaves((new_state, metrics)):
        assert np.all(np.isfinite(np.asarray(leaf)))


def _update(rule, batch, key, **kw):
    spec = Config(algo=rule, ensemble_size=2, hidden_sizes=(32, 32), **kw)
    learner = make_learner(spec, 5, 2)
    state = learner.init(jax.random.PRNGKey(0))
    return learner.update(state, batch, key)


def test_dea_with_frozen_minus_half_is_sac(batch):
    key = jax.random.PRNGKey(11)
    sac_state, sac_m = _update("sac", batch, key)
    dea_state, dea_m = _update(
        "dea", batch, key, learn_kappa=False, kappa_bar_init=-0.5, kappa_init=-0.5
    )
    np.testing.assert_allclose(dea_m["critic/target_mean"], sac_m["critic/target_mean"], rtol=1e-5)
    np.testing.assert_allclose(dea_m["critic/loss"], sac_m["critic/loss"], rtol=1e-5)
    np.testing.assert_allclose(dea_m["actor/loss"], sac_m["actor/loss"], rtol=1e-5, atol=1e-6)
    for a, b in zip(jax.tree.leaves(dea_state.critic_params), jax.tree.leaves(sac_state.critic_params)):
        np.testing.assert_allclose(a, b, atol=1e-6)
    for a, b in zip(jax.tree.leaves(dea_state.actor_params), jax.tree.leaves(sac_state.actor_params)):
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_dea_with_frozen_zero_actor_kappa_is_redq_actor(batch):
    # Their critic targets differ (subset min vs mean + κ̄δ̄), so freeze the critics to
    # compare the actor reference alone: mean_i Q_i = mean + 0·δ.
    key = jax.random.PRNGKey(5)
    _, redq_m = _update("redq", batch, key, critic_lr=0.0)
    _, dea_m = _update("dea", batch, key, learn_kappa=False, kappa_init=0.0, critic_lr=0.0)
    np.testing.assert_allclose(dea_m["actor/loss"], redq_m["actor/loss"], rtol=1e-5, atol=1e-6)


def test_frozen_kappa_stays_put(batch):
    state, metrics = _update("dea", batch, jax.random.PRNGKey(0), learn_kappa=False)
    np.testing.assert_allclose(metrics["kappa/bar"], -0.8, atol=1e-6)
    np.testing.assert_allclose(metrics["kappa/actor"], 0.0, atol=1e-7)


def test_redq_target_subset_changes_between_updates(batch):
    spec = Config(algo="redq", ensemble_size=10, hidden_sizes=(16, 16))
    learner = make_learner(spec, 5, 2)
    state = learner.init(jax.random.PRNGKey(0))
    targets = {float(learner.update(state, batch, jax.random.PRNGKey(i))[1]["critic/target_mean"]) for i in range(8)}
    assert len(targets) > 1  # a different S (and a') per update key


@pytest.mark.parametrize("n", [2, 10])
def test_update_traces_once_and_members_differ(n, batch):
    spec = Config(ensemble_size=n, hidden_sizes=(32, 32))
    learner = make_learner(spec, 5, 2)
    state = learner.init(jax.random.PRNGKey(0))
    kernel = state.critic_params["params"]["members"]["MLP_0"]["Dense_0"]["kernel"]
    assert kernel.shape[0] == n
    assert not np.allclose(kernel[0], kernel[1])
    traces = []

    def counted(state, batch, key):
        traces.append(1)
        return learner.update(state, batch, key)

    update = jax.jit(counted)
    for i in range(3):
        state, metrics = update(state, batch, jax.random.PRNGKey(i))
    assert len(traces) == 1
    assert int(state.step) == 3
    for name in ("critic/loss", "critic/q_mean", "kappa/bar", "kappa/actor", "alpha/value",
                 "actor/entropy", "ensemble/disagreement"):
        assert np.isfinite(float(metrics[name])), name


@pytest.mark.parametrize("form", ["loop", "batched"])
@pytest.mark.parametrize("layer_norm", [False, True])
def test_each_critic_form_computes_what_the_vmapped_one_does(form, layer_norm, batch):
    # critic_members changes how the members run, not what they compute: the same init (one
    # parameter tree), and one DEA update equal up to float rounding.
    key, runs = jax.random.PRNGKey(3), {}
    for members in ("vmap", form):
        spec = Config(ensemble_size=3, hidden_sizes=(32, 32), critic_layer_norm=layer_norm,
                      critic_members=members)
        learner = make_learner(spec, 5, 2)
        assert learner.critic.form == members
        init = learner.init(jax.random.PRNGKey(0))
        runs[members] = (init, *learner.update(init, batch, key))
    (init_v, state_v, m_v), (init_f, state_f, m_f) = runs["vmap"], runs[form]
    assert jax.tree.structure(init_v) == jax.tree.structure(init_f)
    for a, b in zip(jax.tree.leaves(init_v), jax.tree.leaves(init_f)):
        np.testing.assert_array_equal(a, b)
    for name in ("critic/loss", "critic/target_mean", "actor/loss", "kappa/bar", "kappa/actor"):
        np.testing.assert_allclose(m_f[name], m_v[name], rtol=1e-5, atol=1e-6, err_msg=name)
    for a, b in zip(jax.tree.leaves(state_f.critic_params), jax.tree.leaves(state_v.critic_params)):
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_adam_leaf_by_leaf_steps_as_on_the_raveled_vector(batch):
    """``adam_layout`` changes where Adam's moments live (one vector per network, or one per
    leaf), not the arithmetic: element by element the same steps, so three updates end at the
    same parameters (to float32 rounding: XLA may fuse the two programs' arithmetic differently)."""
    runs = {}
    for layout in ("flat", "leaves"):
        learner = make_learner(Config(ensemble_size=3, hidden_sizes=(32, 32), adam_layout=layout), 5, 2)
        state = learner.init(jax.random.PRNGKey(0))
        update = jax.jit(learner.update)
        for i in range(3):
            state, metrics = update(state, batch, jax.random.PRNGKey(i))
        runs[layout] = state, metrics
    (flat, m_flat), (leaves, m_leaves) = runs["flat"], runs["leaves"]
    assert jax.tree.structure(flat.critic_params) == jax.tree.structure(leaves.critic_params)
    (moment,) = {leaf.ndim for leaf in jax.tree.leaves(flat.critic_opt) if leaf.ndim}  # raveled: vectors only
    assert moment == 1 and max(leaf.ndim for leaf in jax.tree.leaves(leaves.critic_opt)) == 3  # [N, in, out]
    for group in ("actor_params", "critic_params", "target_params"):
        for a, b in zip(jax.tree.leaves(getattr(flat, group)), jax.tree.leaves(getattr(leaves, group))):
            np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7, err_msg=group)
    for name in ("critic/loss", "actor/loss", "kappa/bar", "alpha/value"):
        np.testing.assert_allclose(m_flat[name], m_leaves[name], rtol=1e-6, err_msg=name)


def test_adam_layout_auto_steps_leaf_by_leaf_only_for_vmapped_seeds_on_an_accelerator(monkeypatch):
    for backend, one_seed, ten_seeds in (("cpu", "flat", "flat"), ("gpu", "flat", "leaves")):
        monkeypatch.setattr(jax, "default_backend", lambda: backend)
        assert adam_form(Config(seeds=1)) == one_seed, backend
        assert adam_form(Config(seeds=10)) == ten_seeds, backend
        for layout in ("flat", "leaves"):
            assert adam_form(Config(seeds=10, adam_layout=layout)) == layout


def test_critic_members_auto_loops_only_for_layer_norm_on_a_cpu_and_batches_on_an_accelerator(monkeypatch):
    for backend, with_norm, without in (("cpu", "loop", "vmap"), ("gpu", "batched", "batched")):
        monkeypatch.setattr(jax, "default_backend", lambda: backend)
        assert critic_form(Config(critic_layer_norm=True)) == with_norm, backend
        assert critic_form(Config(critic_layer_norm=False)) == without, backend
        assert critic_form(Config(critic_members="loop")) == "loop"
        assert critic_form(Config(critic_members="batched", critic_layer_norm=True)) == "batched"
        assert critic_form(Config(critic_members="vmap", critic_layer_norm=True)) == "vmap"


def test_policy_delay_updates_actor_every_kth_step(batch):
    spec = Config(ensemble_size=2, hidden_sizes=(16,), policy_delay=3)
    learner = make_learner(spec, 5, 2)
    state = learner.init(jax.random.PRNGKey(0))
    update = jax.jit(learner.update)
    changed = []
    for i in range(6):
        new_state, _ = update(state, batch, jax.random.PRNGKey(i))
        before = jax.tree.leaves(state.actor_params)[0]
        changed.append(not np.allclose(before, jax.tree.leaves(new_state.actor_params)[0]))
        state = new_state
    assert changed == [True, False, False, True, False, False]


def test_learning_sanity_on_fixed_dataset():
    """A few hundred updates: the critic loss falls and κ̄ (κ) move down (up) as sign(Q̃ − y) < 0 dictates."""
    spec = Config(ensemble_size=5, hidden_sizes=(64, 64), kappa_lr=1e-2)
    learner = make_learner(spec, 5, 2)
    state = learner.init(jax.random.PRNGKey(0))
    data = random_batch(jax.random.PRNGKey(1), batch_size=256, terminal_rate=0.0)
    data = data._replace(reward=1.0 + 0.1 * data.reward)  # positive rewards: y above Q̃ early on

    @jax.jit
    def run(state, key):
        def body(state, key):
            return learner.update(state, data, key)
        return jax.lax.scan(body, state, jax.random.split(key, 300))

    state, metrics = run(state, jax.random.PRNGKey(2))
    loss = np.asarray(metrics["critic/loss"])
    assert loss[-20:].mean() < 0.5 * loss[:20].mean()
    # Early residuals are negative (y exceeds Q̃), so κ̄ is pushed down and κ up.
    assert float(metrics["kappa/bar_residual"][0]) < 0 and float(metrics["kappa/actor_residual"][0]) < 0
    assert float(agg.kappa_from_rho(state.rule.rho_bar)) < -0.8
    assert float(agg.kappa_from_rho(state.rule.rho)) > 0.0


def jaxpr_eqns(jaxpr):
    """Every equation of a jaxpr, inner jaxprs (custom rules, scans, conds) included."""
    for eqn in jaxpr.eqns:
        yield eqn
        for param in eqn.params.values():
            for inner in param if isinstance(param, (tuple, list)) else (param,):
                inner = getattr(inner, "jaxpr", inner)
                if hasattr(inner, "eqns"):
                    yield from jaxpr_eqns(inner)


def dot_generals(jaxpr):
    return (eqn for eqn in jaxpr_eqns(jaxpr) if eqn.primitive.name == "dot_general")


def test_bfloat16_matmuls_keep_float32_parameters_and_stay_close(batch):
    # matmul_dtype=bfloat16 changes only the matmuls' operands: the same parameter tree (float32,
    # so a checkpoint does not depend on it), every dot, backward ones included, on operands
    # rounded to bf16 with a float32 result, and one update close to the float32 one (bf16
    # keeps 8 bits of mantissa).
    key, runs, counts = jax.random.PRNGKey(3), {}, {}
    for dtype in ("float32", "bfloat16"):
        learner = make_learner(Config(ensemble_size=3, hidden_sizes=(32, 32), matmul_dtype=dtype), 5, 2)
        init = learner.init(jax.random.PRNGKey(0))
        runs[dtype] = (init, *learner.update(init, batch, key))
        jaxpr = jax.make_jaxpr(learner.update)(init, batch, key).jaxpr
        dots = list(dot_generals(jaxpr))
        counts[dtype] = len(dots)
        # Every matmul's operands come rounded to bf16 (a convert to bf16 and, on a CPU, back).
        rounded = {eqn.outvars[0] for eqn in jaxpr_eqns(jaxpr) if eqn.primitive.name == "convert_element_type"
                   and (eqn.params["new_dtype"] == jnp.bfloat16 or eqn.invars[0].aval.dtype == jnp.bfloat16)}
        assert dots and all(v.aval.dtype == jnp.float32 for eqn in dots for v in eqn.outvars), dtype
        assert all((v in rounded) == (dtype == "bfloat16") for eqn in dots for v in eqn.invars), dtype
    # The backward matmuls are there too (the custom rule writes both of a layer's, even where
    # autodiff would skip one, e.g. the input gradient of a first layer; XLA drops those unused).
    assert counts["bfloat16"] >= counts["float32"]
    (init_f, _, m_f), (init_b, state_b, m_b) = runs["float32"], runs["bfloat16"]
    for a, b in zip(jax.tree.leaves(init_f), jax.tree.leaves(init_b)):
        np.testing.assert_array_equal(a, b)
    assert all(leaf.dtype == jnp.float32 for leaf in jax.tree.leaves(state_b.critic_params))
    for name in ("critic/loss", "critic/target_mean", "actor/loss"):
        np.testing.assert_allclose(m_b[name], m_f[name], rtol=3e-2, atol=1e-2, err_msg=name)
    assert float(m_b["critic/loss"]) != float(m_f["critic/loss"])  # the option does change the numerics


# A value other than the default for each rule's own keys (``Rule.own_keys``).
OTHER_VALUE = {"kappa_critics": "pre_update", "learn_kappa": False, "kappa_lr": 1e-2,
               "kappa_bar_init": -0.3, "kappa_init": 0.5, "redq_subset_size": 1}


def test_every_rules_own_keys_are_config_keys_with_a_test_value():
    fields = set(Config.__dataclass_fields__)
    for rule in RULES.values():
        assert set(rule.own_keys) <= fields, (rule.name, set(rule.own_keys) - fields)
        assert set(rule.own_keys) <= set(OTHER_VALUE), rule.name


@pytest.mark.parametrize("rule", ["sac", "redq", "dea"])
def test_a_rule_computes_the_same_update_whatever_its_unread_keys_say(rule, batch):
    """``unread_keys`` is what the report's labels and the study's checks trust: a key listed
    there must not change one update of the rule by a single bit."""
    key = jax.random.PRNGKey(4)
    base_state, base_metrics = _update(rule, batch, key)
    assert unread_keys(rule), rule
    for name in sorted(unread_keys(rule)):
        state, metrics = _update(rule, batch, key, **{name: OTHER_VALUE[name]})
        for a, b in zip(jax.tree.leaves((base_state, base_metrics)), jax.tree.leaves((state, metrics))):
            np.testing.assert_array_equal(a, b, err_msg=f"{rule}: {name}={OTHER_VALUE[name]}")


def test_a_rule_reads_its_own_keys(batch):
    """The other way round: DEA's update moves with each of its own keys (REDQ's subset size
    moves REDQ's target), so ``own_keys`` lists no key a rule ignores."""
    key = jax.random.PRNGKey(4)
    for rule in ("redq", "dea"):
        _, base = _update(rule, batch, key)
        for name in RULES[rule].own_keys:
            _, metrics = _update(rule, batch, key, **{name: OTHER_VALUE[name]})
            moved = [k for k in base.keys() | metrics.keys()
                     if k not in base or k not in metrics or not np.array_equal(base[k], metrics[k])]
            assert moved, f"{rule}: {name}={OTHER_VALUE[name]} changed no metric of one update"
