"""One DEA / REDQ / SAC update on a minibatch, in Algorithm 1's order.

``update(state, batch, key) -> (state, metrics)`` is pure and jittable:

1. critics   θ_i ← θ_i − η ∇ Σ_i mean_B (Q_i(s, a) − y_κ̄)²        (Alg. 1, line 6)
2. targets   θ̄_i ← τ θ_i + (1 − τ) θ̄_i                          (line 7)
3. κ̄         minimise mean_B |Q̃_κ(s, a) − y_κ̄| / δ̄(s', a')       (line 8, Eq. 6)
4. κ         minimise mean_B |Q̃_κ(s, a) − y_κ̄| / δ(s, a)         (line 9, Eq. 7)
5. actor     maximise mean_B [Q̃_κ(s, a_φ) − α log π(a_φ|s)]        (line 10, Eq. 5)
6. α         minimise mean_B log α · (−log π(a_φ|s) − H_target)     (line 11)

with y_κ̄ = r + γ (1 − terminated) (Q̄(s', a') − α log π(a'|s')), a' ~ π(·|s') drawn once
per minibatch (line 5). Time-limit truncation is not termination: it bootstraps.

Readings of what Algorithm 1 leaves open (each a config option):

* ``kappa_critics="updated"`` (default, the literal reading): lines 8-9 run after lines 6-7,
  so Q̃_κ and y_κ̄ in the κ losses are evaluated with the *updated* critics and targets
  (and line 9 sees the κ̄ that line 8 just produced). ``"pre_update"`` reuses the values
  computed before line 6 (cheaper: no extra forward passes).
* Lines 8-9 print Q̃_κ̄ and y_κ; we read them as Q̃_κ and y_κ̄, as Eqs. 6-7 write them.
* κ̄ and κ are learned through ρ̄, ρ with κ = tanh(ρ) (Sec. 6), by Adam at ``kappa_lr``.
* ``policy_delay=k`` updates actor and α on every k-th call only (REDQ's reference uses k=UTD);
  the default k = 1 is Algorithm 1.

The κ gradients are computed from the closed forms the paper derives (Sec. 5): for Eq. 6
∂/∂κ̄ = −γ (1 − d) sign(Q̃_κ − y_κ̄) per sample, for Eq. 7 ∂/∂κ = sign(Q̃_κ − y_κ̄). The loss
*values* are the literal ones; the *gradients* use the closed forms, which are the exact
derivatives wherever δ̄, δ > 0 and their limits where a disagreement is 0 — where the literal
quotient would give 0/0 = NaN.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp
import optax

from dea_mjx import aggregation as agg
from dea_mjx.networks import Actor, EnsembleCritic, sample_action

Params = Any


class Batch(NamedTuple):
    """A minibatch of transitions, leading axis B."""

    obs: jax.Array  # [B, obs]
    action: jax.Array  # [B, act]
    reward: jax.Array  # [B]
    next_obs: jax.Array  # [B, obs], the true next observation (before any auto-reset)
    terminated: jax.Array  # [B], 1.0 where the episode ended by termination (no bootstrap)


@flax.struct.dataclass
class LearnerState:
    actor_params: Params
    critic_params: Params
    target_params: Params
    rho_bar: jax.Array  # κ̄ = tanh(ρ̄)
    rho: jax.Array  # κ = tanh(ρ)
    log_alpha: jax.Array
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    rho_bar_opt: optax.OptState
    rho_opt: optax.OptState
    alpha_opt: optax.OptState
    step: jax.Array  # number of updates applied so far


@flax.struct.dataclass
class LearnerSpec:
    """Static description of one learner: sizes, rule and hyper-parameters (closed over)."""

    obs_size: int = flax.struct.field(pytree_node=False)
    action_size: int = flax.struct.field(pytree_node=False)
    rule: str = flax.struct.field(pytree_node=False, default="dea")
    ensemble_size: int = flax.struct.field(pytree_node=False, default=2)
    hidden: tuple = flax.struct.field(pytree_node=False, default=(256, 256))
    critic_layer_norm: bool = flax.struct.field(pytree_node=False, default=False)
    gamma: float = flax.struct.field(pytree_node=False, default=0.99)
    tau: float = flax.struct.field(pytree_node=False, default=0.005)
    actor_lr: float = flax.struct.field(pytree_node=False, default=3e-4)
    critic_lr: float = flax.struct.field(pytree_node=False, default=3e-4)
    alpha_lr: float = flax.struct.field(pytree_node=False, default=3e-4)
    kappa_lr: float = flax.struct.field(pytree_node=False, default=3e-4)
    alpha_init: float = flax.struct.field(pytree_node=False, default=1.0)
    target_entropy: float | None = flax.struct.field(pytree_node=False, default=None)
    kappa_bar_init: float = flax.struct.field(pytree_node=False, default=-0.8)
    kappa_init: float = flax.struct.field(pytree_node=False, default=0.0)
    learn_kappa: bool = flax.struct.field(pytree_node=False, default=True)
    kappa_critics: str = flax.struct.field(pytree_node=False, default="updated")
    policy_delay: int = flax.struct.field(pytree_node=False, default=1)
    redq_subset_size: int = flax.struct.field(pytree_node=False, default=2)
    # Data parallel (dea_mjx/parallel.py): the mesh axis whose devices each hold a slice of
    # the minibatch; every gradient and metric is averaged over it, so replicated parameters
    # stay identical on every device. None: one device.
    axis_name: str | None = flax.struct.field(pytree_node=False, default=None)

    @property
    def entropy_target(self) -> float:
        """H_target, by default −|A| (SAC's heuristic)."""
        return -float(self.action_size) if self.target_entropy is None else self.target_entropy


class Learner(NamedTuple):
    init: Any  # key -> LearnerState
    update: Any  # (LearnerState, Batch, key) -> (LearnerState, metrics)
    actor: Actor
    critic: EnsembleCritic


def _check_spec(spec: LearnerSpec) -> None:
    if spec.rule not in agg.RULES:
        raise ValueError(f"rule must be one of {', '.join(agg.RULES)}, got {spec.rule!r}")
    if spec.ensemble_size < 2:
        raise ValueError(f"ensemble_size must be >= 2, got {spec.ensemble_size}")
    if spec.rule == "redq" and not 1 <= spec.redq_subset_size <= spec.ensemble_size:
        raise ValueError(
            f"redq_subset_size must be in [1, ensemble_size={spec.ensemble_size}], "
            f"got {spec.redq_subset_size}"
        )
    if spec.kappa_critics not in ("updated", "pre_update"):
        raise ValueError(
            f"kappa_critics must be 'updated' or 'pre_update', got {spec.kappa_critics!r}"
        )
    if spec.policy_delay < 1:
        raise ValueError(f"policy_delay must be >= 1, got {spec.policy_delay}")


def safe_divide(num: jax.Array, den: jax.Array) -> jax.Array:
    """num / den where den > 0, else 0: a finite metric value when a disagreement vanishes."""
    positive = den > 0
    return jnp.where(positive, num / jnp.where(positive, den, 1.0), 0.0)


def directional_loss(value: jax.Array, surrogate_grad: jax.Array) -> jax.Array:
    """A scalar whose value is ``value`` and whose gradient is that of ``surrogate_grad``."""
    return jax.lax.stop_gradient(value - surrogate_grad) + surrogate_grad


def kappa_bar_loss(
    rho_bar: jax.Array,
    q_tilde: jax.Array,
    bootstrap_base: jax.Array,
    target_mean: jax.Array,
    target_disagreement: jax.Array,
    discount: jax.Array,
) -> tuple[jax.Array, dict]:
    """Eq. 6 as a function of ρ̄: mean_B |Q̃_κ − y_κ̄| / δ̄(s', a').

    ``y_κ̄ = bootstrap_base + discount · (target_mean + κ̄ δ̄)``, where ``discount = γ (1 − d)``
    and ``bootstrap_base = r − discount · α log π(a'|s')``. Gradient: −γ (1 − d) sign(Q̃ − y)
    per sample, times the tanh factor dκ̄/dρ̄ (the closed form of Sec. 5).
    """
    kappa_bar = agg.kappa_from_rho(rho_bar)
    y = bootstrap_base + discount * (target_mean + kappa_bar * target_disagreement)
    residual = q_tilde - y
    value = jnp.mean(safe_divide(jnp.abs(residual), target_disagreement))
    direction = jax.lax.stop_gradient(jnp.sign(residual) * discount)
    surrogate = -jnp.mean(direction) * kappa_bar
    return directional_loss(value, surrogate), {"kappa/bar_residual": jnp.mean(residual)}


def kappa_loss(
    rho: jax.Array, q_mean: jax.Array, q_disagreement: jax.Array, y: jax.Array
) -> tuple[jax.Array, dict]:
    """Eq. 7 as a function of ρ: mean_B |Q̃_κ − y_κ̄| / δ(s, a), Q̃_κ = mean + κ δ.

    Gradient: sign(Q̃_κ − y_κ̄) per sample, times dκ/dρ (Sec. 5).
    """
    kappa = agg.kappa_from_rho(rho)
    residual = q_mean + kappa * q_disagreement - y
    value = jnp.mean(safe_divide(jnp.abs(residual), q_disagreement))
    direction = jax.lax.stop_gradient(jnp.sign(residual))
    surrogate = jnp.mean(direction) * kappa
    return directional_loss(value, surrogate), {"kappa/actor_residual": jnp.mean(residual)}


def make_learner(spec: LearnerSpec) -> Learner:
    """Builds ``init`` and ``update`` for one learner; ``update`` works under jit and vmap."""
    _check_spec(spec)
    actor = Actor(spec.action_size, spec.hidden)
    critic = EnsembleCritic(spec.ensemble_size, spec.hidden, spec.critic_layer_norm)
    actor_tx = optax.adam(spec.actor_lr)
    critic_tx = optax.adam(spec.critic_lr)
    alpha_tx = optax.adam(spec.alpha_lr)
    kappa_tx = optax.adam(spec.kappa_lr)
    learns_kappa = spec.rule == "dea" and spec.learn_kappa
    n = spec.ensemble_size

    def all_mean(tree):
        """The mean over the data-parallel devices (every loss here is a batch mean, so the
        mean of the per-device gradients is the gradient on the whole minibatch)."""
        return tree if spec.axis_name is None else jax.lax.pmean(tree, spec.axis_name)

    def init(key: jax.Array) -> LearnerState:
        k_actor, k_critic = jax.random.split(key)
        obs = jnp.zeros((1, spec.obs_size))
        act = jnp.zeros((1, spec.action_size))
        actor_params = actor.init(k_actor, obs)
        critic_params = critic.init(k_critic, obs, act)
        rho_bar = agg.rho_from_kappa(spec.kappa_bar_init)
        rho = agg.rho_from_kappa(spec.kappa_init)
        log_alpha = jnp.log(jnp.asarray(spec.alpha_init, jnp.float32))
        return LearnerState(
            actor_params=actor_params,
            critic_params=critic_params,
            target_params=critic_params,  # θ̄_i ← θ_i (Alg. 1, line 1)
            rho_bar=rho_bar,
            rho=rho,
            log_alpha=log_alpha,
            actor_opt=actor_tx.init(actor_params),
            critic_opt=critic_tx.init(critic_params),
            rho_bar_opt=kappa_tx.init(rho_bar),
            rho_opt=kappa_tx.init(rho),
            alpha_opt=alpha_tx.init(log_alpha),
            step=jnp.zeros((), jnp.int32),
        )

    def critic_values(params, obs, action) -> jax.Array:
        q = critic.apply(params, obs, action)
        assert q.shape == (n, obs.shape[0]), q.shape
        return q

    def update(state: LearnerState, batch: Batch, key: jax.Array):
        k_next, k_subset, k_actor = jax.random.split(key, 3)
        alpha = jnp.exp(state.log_alpha)
        kappa_bar = agg.kappa_from_rho(state.rho_bar)
        discount = spec.gamma * (1.0 - batch.terminated)
        subset = agg.random_subset_mask(k_subset, n, min(spec.redq_subset_size, n))

        # Line 5: a' ~ π(·|s'), drawn once and shared by every use of y in this update.
        next_action, next_log_prob = sample_action(actor, state.actor_params, batch.next_obs, k_next)
        bootstrap_base = batch.reward - discount * alpha * next_log_prob

        def target_value(target_params, kappa_bar):
            q_next = critic_values(target_params, batch.next_obs, next_action)
            q_bar = agg.target_reference(spec.rule, q_next, kappa_bar, subset)
            return jax.lax.stop_gradient(bootstrap_base + discount * q_bar), q_next

        y, q_next = target_value(state.target_params, kappa_bar)

        # Line 6: every critic regresses onto the shared target y_κ̄.
        def critic_loss(params):
            q = critic_values(params, batch.obs, batch.action)
            loss = jnp.sum(jnp.mean((q - y[None]) ** 2, axis=1))
            return loss, q

        (c_loss, q_sa), c_grads = jax.value_and_grad(critic_loss, has_aux=True)(state.critic_params)
        c_grads = all_mean(c_grads)
        c_updates, critic_opt = critic_tx.update(c_grads, state.critic_opt, state.critic_params)
        critic_params = optax.apply_updates(state.critic_params, c_updates)

        # Line 7: Polyak averaging of the targets.
        target_params = optax.incremental_update(critic_params, state.target_params, spec.tau)

        metrics = {
            "critic/loss": c_loss,
            "critic/q_mean": jnp.mean(q_sa),
            "critic/target_mean": jnp.mean(y),
            "ensemble/disagreement": jnp.mean(agg.disagreement(q_sa)),
            "ensemble/target_disagreement": jnp.mean(agg.disagreement(q_next)),
        }

        # Lines 8-9: the directional parameters (DEA only).
        rho_bar, rho = state.rho_bar, state.rho
        rho_bar_opt, rho_opt = state.rho_bar_opt, state.rho_opt
        if learns_kappa:
            if spec.kappa_critics == "updated":
                q_sa_k = jax.lax.stop_gradient(critic_values(critic_params, batch.obs, batch.action))
                q_next_k = critic_values(target_params, batch.next_obs, next_action)
            else:
                q_sa_k, q_next_k = jax.lax.stop_gradient(q_sa), q_next
            q_next_k = jax.lax.stop_gradient(q_next_k)
            m_bar, d_bar = jnp.mean(q_next_k, axis=0), agg.disagreement(q_next_k)
            m, d = jnp.mean(q_sa_k, axis=0), agg.disagreement(q_sa_k)
            q_tilde = m + agg.kappa_from_rho(rho) * d

            (kb_loss, kb_info), kb_grad = jax.value_and_grad(kappa_bar_loss, has_aux=True)(
                rho_bar, q_tilde, bootstrap_base, m_bar, d_bar, discount
            )
            kb_update, rho_bar_opt = kappa_tx.update(all_mean(kb_grad), rho_bar_opt, rho_bar)
            rho_bar = optax.apply_updates(rho_bar, kb_update)

            # Line 9 sees the κ̄ line 8 just produced.
            y_new = bootstrap_base + discount * (m_bar + agg.kappa_from_rho(rho_bar) * d_bar)
            (k_loss, k_info), k_grad = jax.value_and_grad(kappa_loss, has_aux=True)(rho, m, d, y_new)
            k_update, rho_opt = kappa_tx.update(all_mean(k_grad), rho_opt, rho)
            rho = optax.apply_updates(rho, k_update)
            metrics |= {"kappa/bar_loss": kb_loss, "kappa/actor_loss": k_loss, **kb_info, **k_info}
        kappa = agg.kappa_from_rho(rho)

        # Lines 10-11: actor and temperature, every `policy_delay` updates.
        def actor_loss(actor_params):
            action, log_prob = sample_action(actor, actor_params, batch.obs, k_actor)
            q_pi = critic_values(critic_params, batch.obs, action)
            q_tilde = agg.actor_reference(spec.rule, q_pi, kappa)
            return jnp.mean(alpha * log_prob - q_tilde), log_prob

        def policy_step(_):
            (a_loss, log_prob), a_grads = jax.value_and_grad(actor_loss, has_aux=True)(
                state.actor_params
            )
            a_updates, actor_opt = actor_tx.update(all_mean(a_grads), state.actor_opt, state.actor_params)
            actor_params = optax.apply_updates(state.actor_params, a_updates)
            entropy_gap = jax.lax.stop_gradient(-log_prob - spec.entropy_target)

            def alpha_loss(log_alpha):
                return jnp.mean(log_alpha * entropy_gap)

            al_grad = all_mean(jax.grad(alpha_loss)(state.log_alpha))
            al_update, alpha_opt = alpha_tx.update(al_grad, state.alpha_opt, state.log_alpha)
            log_alpha = optax.apply_updates(state.log_alpha, al_update)
            return actor_params, actor_opt, log_alpha, alpha_opt, a_loss, -jnp.mean(log_prob)

        def skip_policy(_):
            return (state.actor_params, state.actor_opt, state.log_alpha, state.alpha_opt,
                    jnp.zeros(()), jnp.zeros(()))

        if spec.policy_delay == 1:
            policy_out = policy_step(None)
        else:
            policy_out = jax.lax.cond(state.step % spec.policy_delay == 0, policy_step, skip_policy, None)
        actor_params, actor_opt, log_alpha, alpha_opt, a_loss, entropy = policy_out

        new_state = LearnerState(
            actor_params=actor_params,
            critic_params=critic_params,
            target_params=target_params,
            rho_bar=rho_bar,
            rho=rho,
            log_alpha=log_alpha,
            actor_opt=actor_opt,
            critic_opt=critic_opt,
            rho_bar_opt=rho_bar_opt,
            rho_opt=rho_opt,
            alpha_opt=alpha_opt,
            step=state.step + 1,
        )
        metrics |= {
            "actor/loss": a_loss,
            "actor/entropy": entropy,
            "alpha/value": jnp.exp(log_alpha),
            "kappa/bar": agg.kappa_from_rho(rho_bar),
            "kappa/actor": kappa,
        }
        return new_state, all_mean(metrics)

    return Learner(init=init, update=update, actor=actor, critic=critic)
