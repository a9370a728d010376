"""The aggregation rules of the paper's Table 1, each one object in ``RULES``.

A rule says how the ensemble's values become the two references the update uses, and owns
whatever parameters it learns:

| rule | target reference Q̄(s', a')          | actor reference Q̃(s, a) | learns          |
|------|--------------------------------------|--------------------------|-----------------|
| sac  | min_i Q̄_i                            | min_i Q_i                | nothing         |
| redq | min over a random subset, |S| = M    | mean_i Q_i               | nothing         |
| dea  | m̄ + κ̄ · δ̄ (target critics)          | m + κ · δ                | κ̄, κ (Eqs. 6-7) |

``Rule`` is the interface with its defaults (a rule that learns nothing); a new rule is a
subclass and one ``register`` call (and, if it keeps a preset, ``configs/algo/<name>.yaml``).
A rule names the config keys that only it reads (``own_keys``): the other rules' own keys then
change nothing for it (``unread_keys``), which the report's labels and the study's checks use.
The learner (``dea_mjx/learner.py``) calls, per update: ``target_reference`` for line 5's
bootstrap, ``step`` after the critic and target steps (lines 8-9 for DEA), ``actor_reference``
for the actor's objective (line 10), and ``metrics`` for the log.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp
import optax

from dea_mjx import aggregation as agg
from dea_mjx.optim import gradient_step


def bootstrap(base: jax.Array, discount: jax.Array, q_bar: jax.Array) -> jax.Array:
    """y = r − γ (1 − d) α log π(a'|s') + γ (1 − d) Q̄(s', a') = base + discount · Q̄ (line 5)."""
    return base + discount * q_bar


class RuleInputs(NamedTuple):
    """What a rule's own step may read, after the critic and target steps of this update."""

    q_sa: jax.Array  # [N, B] Q_i(s, a): after the critic step if ``reads_updated_critics``, else before
    q_next: jax.Array  # [N, B] Q̄_i(s', a'): likewise for the target critics
    base: jax.Array  # [B] r − γ (1 − d) α log π(a'|s')
    discount: jax.Array  # [B] γ (1 − d)


class Rule:
    """An aggregation rule that learns nothing (the defaults of every method)."""

    name = ""
    own_keys: tuple[str, ...] = ()  # config keys only this rule reads

    def check(self, cfg) -> str | None:
        """A one-line complaint about ``cfg``'s settings for this rule, or None."""
        return None

    def init(self, cfg) -> Any:
        """The rule's learned parameters and their optimiser states (a pytree)."""
        return ()

    def target_reference(self, cfg, q_next: jax.Array, state: Any, key: jax.Array) -> jax.Array:
        raise NotImplementedError

    def actor_reference(self, cfg, q: jax.Array, state: Any) -> jax.Array:
        raise NotImplementedError

    def reads_updated_critics(self, cfg) -> bool:
        """Whether ``step`` reads the critics after this update's critic step (extra passes)."""
        return False

    def step(self, cfg, state: Any, inputs: RuleInputs, all_mean=lambda tree: tree) -> tuple[Any, dict]:
        """The rule's own gradient steps; ``all_mean`` averages over data-parallel devices. Each
        metric is a scalar or one value per row ``[B]``, whose batch mean the log shows."""
        return state, {}

    def metrics(self, state: Any) -> dict:
        """What the log shows of the rule's parameters."""
        return {}


class SAC(Rule):
    name = "sac"

    def target_reference(self, cfg, q_next, state, key):
        return agg.ensemble_min(q_next)

    def actor_reference(self, cfg, q, state):
        return agg.ensemble_min(q)


class REDQ(Rule):
    name = "redq"
    own_keys = ("redq_subset_size",)

    def check(self, cfg):
        if not 1 <= cfg.redq_subset_size <= cfg.ensemble_size:
            return (f"redq_subset_size must be in [1, ensemble_size={cfg.ensemble_size}], "
                    f"got {cfg.redq_subset_size}")
        return None

    def target_reference(self, cfg, q_next, state, key):
        mask = agg.random_subset_mask(key, cfg.ensemble_size, cfg.redq_subset_size)
        return agg.subset_min(q_next, mask)

    def actor_reference(self, cfg, q, state):
        return agg.ensemble_mean(q)


@flax.struct.dataclass
class KappaState:
    rho_bar: jax.Array  # κ̄ = tanh(ρ̄)
    rho: jax.Array  # κ = tanh(ρ)
    rho_bar_opt: optax.OptState
    rho_opt: optax.OptState


def safe_divide(num: jax.Array, den: jax.Array) -> jax.Array:
    """num / den where den > 0, else 0: a finite metric value when a disagreement vanishes."""
    positive = den > 0
    return jnp.where(positive, num / jnp.where(positive, den, 1.0), 0.0)


def directional_loss(value: jax.Array, surrogate_grad: jax.Array) -> jax.Array:
    """A scalar whose value is ``value`` and whose gradient is that of ``surrogate_grad``."""
    return jax.lax.stop_gradient(value - surrogate_grad) + surrogate_grad


def kappa_bar_loss(rho_bar, q_tilde, base, target_mean, target_disagreement, discount):
    """Eq. 6 as a function of ρ̄: mean_B |Q̃_κ − y_κ̄| / δ̄(s', a'), y_κ̄ = base + discount ·
    (m̄ + κ̄ δ̄). Gradient: −γ (1 − d) sign(Q̃ − y) per sample, times the tanh factor dκ̄/dρ̄
    (the closed form of Sec. 5: the exact derivative wherever δ̄ > 0, its limit where δ̄ = 0,
    where the literal quotient would be 0/0)."""
    kappa_bar = agg.kappa_from_rho(rho_bar)
    residual = q_tilde - bootstrap(base, discount, agg.dea_from(target_mean, target_disagreement, kappa_bar))
    per_row = safe_divide(jnp.abs(residual), target_disagreement)
    direction = jax.lax.stop_gradient(jnp.sign(residual) * discount)
    surrogate = -jnp.mean(direction) * kappa_bar
    return directional_loss(jnp.mean(per_row), surrogate), {"kappa/bar_loss": per_row, "kappa/bar_residual": residual}


def kappa_loss(rho, q_mean, q_disagreement, y):
    """Eq. 7 as a function of ρ: mean_B |Q̃_κ − y_κ̄| / δ(s, a), Q̃_κ = m + κ δ.
    Gradient: sign(Q̃_κ − y_κ̄) per sample, times dκ/dρ (Sec. 5)."""
    residual = agg.dea_from(q_mean, q_disagreement, agg.kappa_from_rho(rho)) - y
    per_row = safe_divide(jnp.abs(residual), q_disagreement)
    direction = jax.lax.stop_gradient(jnp.sign(residual))
    surrogate = jnp.mean(direction) * agg.kappa_from_rho(rho)
    return directional_loss(jnp.mean(per_row), surrogate), {"kappa/actor_loss": per_row,
                                                            "kappa/actor_residual": residual}


class DEA(Rule):
    """Directional Ensemble Aggregation: κ̄ and κ learned from the sign of the Bellman error.

    ``step`` is Algorithm 1's lines 8-9: κ̄ by Eq. 6, then κ by Eq. 7 against the y that the new
    κ̄ gives. ``kappa_critics="updated"`` (default, the literal reading) evaluates them with the
    critics and targets of after lines 6-7; ``"pre_update"`` with the values from before
    (no extra passes). Lines 8-9 print Q̃_κ̄ and y_κ; we read them as Q̃_κ and y_κ̄, as Eqs. 6-7
    write them. ``learn_kappa=false`` freezes both (the paper's fixed-aggregation ablation)."""

    name = "dea"
    own_keys = ("kappa_critics", "learn_kappa", "kappa_lr", "kappa_bar_init", "kappa_init")

    def _tx(self, cfg):
        return optax.adam(cfg.kappa_lr)

    def init(self, cfg):
        rho_bar, rho = agg.rho_from_kappa(cfg.kappa_bar_init), agg.rho_from_kappa(cfg.kappa_init)
        tx = self._tx(cfg)
        return KappaState(rho_bar=rho_bar, rho=rho, rho_bar_opt=tx.init(rho_bar), rho_opt=tx.init(rho))

    def target_reference(self, cfg, q_next, state, key):
        return agg.dea(q_next, agg.kappa_from_rho(state.rho_bar))

    def actor_reference(self, cfg, q, state):
        return agg.dea(q, agg.kappa_from_rho(state.rho))

    def reads_updated_critics(self, cfg):
        return cfg.learn_kappa and cfg.kappa_critics == "updated"

    def step(self, cfg, state: KappaState, inputs: RuleInputs, all_mean=lambda tree: tree):
        if not cfg.learn_kappa:
            return state, {}
        q_sa, q_next = jax.lax.stop_gradient(inputs.q_sa), jax.lax.stop_gradient(inputs.q_next)
        m_bar, d_bar = jnp.mean(q_next, axis=0), agg.disagreement(q_next)
        m, d = jnp.mean(q_sa, axis=0), agg.disagreement(q_sa)
        q_tilde = agg.dea_from(m, d, agg.kappa_from_rho(state.rho))
        tx = self._tx(cfg)
        rho_bar, rho_bar_opt, _, kb_info = gradient_step(
            tx, lambda r: kappa_bar_loss(r, q_tilde, inputs.base, m_bar, d_bar, inputs.discount),
            state.rho_bar, state.rho_bar_opt, all_mean)
        y_new = bootstrap(inputs.base, inputs.discount, agg.dea_from(m_bar, d_bar, agg.kappa_from_rho(rho_bar)))
        rho, rho_opt, _, k_info = gradient_step(
            tx, lambda r: kappa_loss(r, m, d, y_new), state.rho, state.rho_opt, all_mean)
        new = KappaState(rho_bar=rho_bar, rho=rho, rho_bar_opt=rho_bar_opt, rho_opt=rho_opt)
        return new, kb_info | k_info  # each loss and residual per row: the batch means are the losses

    def metrics(self, state: KappaState):
        return {"kappa/bar": agg.kappa_from_rho(state.rho_bar), "kappa/actor": agg.kappa_from_rho(state.rho)}


RULES: dict[str, Rule] = {}


def register(rule: Rule) -> Rule:
    """Adds (or replaces) a rule under its ``name``: ``algo=<name>`` then trains it."""
    if not rule.name:
        raise ValueError("a rule needs a name")
    RULES[rule.name] = rule
    return rule


def unread_keys(algo: str) -> frozenset[str]:
    """The config keys that rule ``algo`` does not read: the other registered rules' own keys
    (a run of it is the same run whatever they are set to)."""
    others = {k for rule in RULES.values() if rule.name != algo for k in rule.own_keys}
    return frozenset(others - set(RULES[algo].own_keys))


for _rule in (DEA(), REDQ(), SAC()):
    register(_rule)
