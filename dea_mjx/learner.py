"""One DEA / REDQ / SAC update on a minibatch, in Algorithm 1's order.

``make_learner(cfg, obs_size, action_size).update(state, batch, key) -> (state, metrics)`` is
pure and jittable (``update_td`` also returns ``td``, below); each line below is a pure loss function of its own here (or, for the
rule's own parameters, in ``dea_mjx/rules.py``), and every one is minimised by the same
``gradient_step``:

1. critics   θ_i ← θ_i − η ∇ Σ_i mean_B (Q_i(s, a) − y_κ̄)²        (Alg. 1, line 6)
2. targets   θ̄_i ← τ θ_i + (1 − τ) θ̄_i                          (line 7)
3. κ̄         minimise mean_B |Q̃_κ(s, a) − y_κ̄| / δ̄(s', a')       (line 8, Eq. 6; the rule's step)
4. κ         minimise mean_B |Q̃_κ(s, a) − y_κ̄| / δ(s, a)         (line 9, Eq. 7; the rule's step)
5. actor     maximise mean_B [Q̃_κ(s, a_φ) − α log π(a_φ|s)]        (line 10, Eq. 5)
6. α         minimise mean_B log α · (−log π(a_φ|s) − H_target)     (line 11)

with y_κ̄ = r + γ (1 − terminated) (Q̄(s', a') − α log π(a'|s')), a' ~ π(·|s') drawn once
per minibatch (line 5), Q̄ and Q̃ the rule's references (``dea_mjx/rules.py``). Time-limit
truncation is not termination: it bootstraps. ``td`` is each row's |mean_i Q_i(s, a) − y|
before the critic step, for a replay that learns priorities from it.

Readings of what Algorithm 1 leaves open (each a config option): ``kappa_critics`` (rules.py);
``policy_delay=k`` updates actor and α on every k-th call only (REDQ's reference uses k = UTD;
k = 1 is Algorithm 1).

The switches where SAC implementations differ (``profile=brax`` sets each to Brax SAC's
choice; our defaults are the paper's reading): ``target_entropy_scale`` (H_target = −|A| or
−|A|/2), ``alpha_loss`` (log α · gap, or α · gap whose gradient in log α is α · gap),
``alpha_sample`` (α's log π from the actor step's sample, or a sample of its own),
``actor_critics`` (the actor reads the critics after this update's critic step, or before),
``critic_loss`` (Σ_i mean_B, or ½ · mean over members and batch), ``truncation`` (a time-limit
row bootstraps, or is masked out of the critic loss), and in the networks ``layer_norm_at``,
``policy_std`` and ``kernel_init``. In the α-first order of Brax's update the critic and actor
steps read α from before its step; here α steps last, so they read the same α.
"""

from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple

import flax.struct
import jax
import jax.numpy as jnp
import optax

from dea_mjx import aggregation as agg
from dea_mjx.networks import Actor, EnsembleCritic, sample_action
from dea_mjx.optim import gradient_step
from dea_mjx.rules import RULES, Rule, RuleInputs, bootstrap

Params = Any


class Batch(NamedTuple):
    """A minibatch of transitions, leading axis B."""

    obs: jax.Array  # [B, obs]
    action: jax.Array  # [B, act]
    reward: jax.Array  # [B]
    next_obs: jax.Array  # [B, obs], the true next observation (before any auto-reset)
    terminated: jax.Array  # [B], 1.0 where the episode ended by termination (no bootstrap)
    truncated: jax.Array | None = None  # [B], 1.0 where the time limit cut the episode


@flax.struct.dataclass
class LearnerState:
    actor_params: Params
    critic_params: Params
    target_params: Params
    log_alpha: jax.Array
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    alpha_opt: optax.OptState
    rule: Any  # the rule's own learned parameters (DEA: rules.KappaState), () for none
    step: jax.Array  # number of updates applied so far


def critic_loss(critic: EnsembleCritic, params, batch: Batch, y: jax.Array, reduction: str = "sum",
                mask_truncated: bool = False, critic_q: Callable | None = None):
    """Line 6: Σ_i mean_B (Q_i(s, a) − y)² (``reduction="sum"``) or ½ · mean over members and
    batch (``"half_mean"``), every member on the shared target; with ``mask_truncated`` a
    time-limit row's errors are zero (Brax). ``critic_q(params, obs, action)`` runs the
    ensemble (default: ``critic.apply``). Aux: Q [N, B] and each row's loss [B] (their batch
    mean is the loss)."""
    q = (critic_q or critic.apply)(params, batch.obs, batch.action)
    assert q.shape == (critic.ensemble_size, batch.obs.shape[0]), q.shape
    error = q - y[None]
    if mask_truncated and batch.truncated is not None:
        error = error * (1.0 - batch.truncated)[None]
    squared = error ** 2
    if reduction == "half_mean":
        return 0.5 * jnp.mean(squared), (q, 0.5 * jnp.mean(squared, axis=0))
    return jnp.sum(jnp.mean(squared, axis=1)), (q, jnp.sum(squared, axis=0))


def actor_loss(actor: Actor, critic_q: Callable, reference: Callable, actor_params, critic_params,
               obs: jax.Array, alpha: jax.Array, key: jax.Array):
    """Line 10, Eq. 5: −mean_B [Q̃(s, a_φ) − α log π(a_φ|s)], ``critic_q(params, obs, action)``
    the ensemble's Q ``[N, B]``; aux: log π(a_φ|s) [B] and each row's loss [B]."""
    action, log_prob = sample_action(actor, actor_params, obs, key)
    q_tilde = reference(critic_q(critic_params, obs, action))
    return jnp.mean(alpha * log_prob - q_tilde), (log_prob, alpha * log_prob - q_tilde)


def alpha_loss(log_alpha: jax.Array, log_prob: jax.Array, entropy_target: float, form: str = "log_alpha"):
    """Line 11: mean_B log α · (−log π(a_φ|s) − H_target) (automatic entropy tuning); with
    ``form="alpha"``, mean_B α · (…) as Brax writes it (the same fixed point; its gradient in
    log α is α times ours, so Adam gives another α schedule)."""
    gap = jax.lax.stop_gradient(-log_prob - entropy_target)
    weight = jnp.exp(log_alpha) if form == "alpha" else log_alpha
    return jnp.mean(weight * gap), None


class Learner(NamedTuple):
    init: Any  # key -> LearnerState
    update: Any  # (LearnerState, Batch, key) -> (LearnerState, metrics)
    update_td: Any  # (LearnerState, Batch, key) -> (LearnerState, metrics, td [B])
    update_rows: Any  # the same, its batch-mean metrics per row [B] and per device (``batch_means``)
    actor: Actor
    critic: EnsembleCritic
    parts: "Parts"  # what the steps close over (for tools that read one step's values)


class Parts(NamedTuple):
    """What every step of one learner closes over: the settings, networks, rule and optimisers."""

    cfg: Any  # a validated dea_mjx.config.Config
    actor: Actor
    critic: EnsembleCritic
    rule: Rule
    tx: dict  # optimiser per parameter group: actor, critic, alpha
    critic_q: Callable  # (params, obs, action) -> Q [N, B] for a pass that needs no gradient of params
    critic_step_q: Callable  # the same for the critic step's own pass (line 6)
    entropy_target: float
    all_mean: Callable  # mean over data-parallel devices (identity on one device)


def critic_form(cfg) -> str:
    """How the critics run (``EnsembleCritic.form``). ``auto`` picks the loop on a CPU when the
    critics have LayerNorm: XLA:CPU reduces the vmapped ``[N, B, F]`` activations over their
    middle axis (LayerNorm's scale and bias gradients) far slower than N ``[B, F]`` arrays over
    their first. Elsewhere on a CPU it picks ``vmap`` (XLA:CPU emits no kernel transposes for
    ``batched`` to save), and on an accelerator ``batched``: it spares the kernels that copy the
    critics' first-layer kernels into one matmul's layout each update (docs/benchmarks.md)."""
    if cfg.critic_members == "auto":
        if jax.default_backend() == "cpu":
            return "loop" if cfg.critic_layer_norm else "vmap"
        return "batched"
    return cfg.critic_members


def networks(cfg, action_size: int) -> tuple[Actor, EnsembleCritic]:
    """The actor and the ensemble critic a config describes."""
    actor = Actor(action_size, tuple(cfg.hidden_sizes), cfg.matmul_dtype, cfg.policy_std, cfg.kernel_init)
    critic = EnsembleCritic(cfg.ensemble_size, tuple(cfg.hidden_sizes), cfg.critic_layer_norm,
                            form=critic_form(cfg), matmul_dtype=cfg.matmul_dtype,
                            layer_norm_at=cfg.layer_norm_at, kernel_init=cfg.kernel_init)
    return actor, critic


def critic_passes(cfg, critic: EnsembleCritic) -> tuple[Callable, Callable]:
    """How the critic passes run: those that read the critics but differentiate none of their
    parameters (the target, the rule's inputs, the actor's loss), then the critic step's own.
    ``critic_kernel=fused`` runs the first through Pallas kernels (``dea_mjx/fused.py``),
    ``fused_all`` both, ``xla`` both as XLA's matmuls."""
    if cfg.critic_kernel == "xla":
        return critic.apply, critic.apply
    from dea_mjx.fused import critic_q

    kernels = functools.partial(critic_q, matmul_dtype=cfg.matmul_dtype)
    return kernels, kernels if cfg.critic_kernel == "fused_all" else critic.apply


def adam_form(cfg, platform: str | None = None) -> str:
    """Where Adam's moments live (``adam_layout``) on ``platform`` (default: JAX's backend).
    ``auto`` picks ``leaves`` for vmapped seeds on an accelerator: there the concatenation of
    every seed's gradients that ``flat`` makes each step costs more than the kernels per leaf it
    saves (docs/benchmarks.md, the faithful update); for one seed, and on a CPU, ``flat``."""
    if cfg.adam_layout == "auto":
        platform = platform or jax.default_backend()
        return "leaves" if cfg.seeds > 1 and platform != "cpu" else "flat"
    return cfg.adam_layout


def adam(cfg, step_size: float) -> optax.GradientTransformation:
    """Adam for one network's parameters, on their raveled vector (``flat``: a few fused passes
    instead of several per leaf, at the cost of concatenating the gradients each step) or leaf
    by leaf (``leaves``), as ``adam_form`` says. The arithmetic is elementwise either way: the
    same steps."""
    return optax.flatten(optax.adam(step_size)) if adam_form(cfg) == "flat" else optax.adam(step_size)


def entropy_target(cfg, action_size: int) -> float:
    """H_target: ``target_entropy``, or −``target_entropy_scale`` · |A| when it is null."""
    return -cfg.target_entropy_scale * float(action_size) if cfg.target_entropy is None else cfg.target_entropy


def make_learner(cfg, obs_size: int, action_size: int, axis_name: str | None = None) -> Learner:
    """``init`` and ``update`` for one learner of a validated Config (``algo``, N, widths,
    step sizes, the rule's settings); ``update`` works under jit and vmap. ``axis_name``: the
    data-parallel mesh axis whose devices each hold a slice of the minibatch — every gradient
    and metric is averaged over it (every loss is a batch mean, so the mean of the per-device
    gradients is the gradient on the whole minibatch), and replicated parameters stay identical."""
    actor, critic = networks(cfg, action_size)
    critic_q, critic_step_q = critic_passes(cfg, critic)
    parts = Parts(
        cfg=cfg, actor=actor, critic=critic, rule=RULES[cfg.algo],
        tx={"actor": adam(cfg, cfg.actor_lr), "critic": adam(cfg, cfg.critic_lr), "alpha": optax.adam(cfg.alpha_lr)},
        critic_q=critic_q, critic_step_q=critic_step_q,
        entropy_target=entropy_target(cfg, action_size),
        all_mean=(lambda tree: tree) if axis_name is None else (lambda tree: jax.lax.pmean(tree, axis_name)))

    def init(key: jax.Array) -> LearnerState:
        return init_state(parts, obs_size, action_size, key)

    def update_rows(state: LearnerState, batch: Batch, key: jax.Array):
        return update_step(parts, state, batch, key)

    def update_td(state: LearnerState, batch: Batch, key: jax.Array):
        state, metrics, td = update_step(parts, state, batch, key)
        return state, batch_means(parts, metrics), td

    def update(state: LearnerState, batch: Batch, key: jax.Array):
        return update_td(state, batch, key)[:2]

    return Learner(init=init, update=update, update_td=update_td, update_rows=update_rows, actor=parts.actor,
                   critic=parts.critic, parts=parts)


def batch_means(p: Parts, metrics: dict) -> dict:
    """The metrics as the log shows them: a per-row metric (``[B]``) by its batch mean, a
    scalar as it is, each averaged over the data-parallel devices.

    ``update_step`` leaves a metric that is a batch mean (a loss, a mean Q, a disagreement) per
    row, so that a caller summing many updates (the chunk, ``dea_mjx/train.py``) adds rows and
    takes one mean at the end: on a GPU each per-update mean would be a reduction kernel of its
    own, most of them of one scalar. The mean over updates of each batch mean is the same number
    (every batch has B rows), up to the order of the sum."""
    return p.all_mean({key: jnp.mean(value) if value.ndim else value for key, value in metrics.items()})


def init_state(p: Parts, obs_size: int, action_size: int, key: jax.Array) -> LearnerState:
    k_actor, k_critic = jax.random.split(key)
    obs, act = jnp.zeros((1, obs_size)), jnp.zeros((1, action_size))
    actor_params, critic_params = p.actor.init(k_actor, obs), p.critic.init(k_critic, obs, act)
    log_alpha = jnp.log(jnp.asarray(p.cfg.alpha_init, jnp.float32))
    return LearnerState(
        actor_params=actor_params, critic_params=critic_params,
        target_params=critic_params,  # θ̄_i ← θ_i (Alg. 1, line 1)
        log_alpha=log_alpha,
        actor_opt=p.tx["actor"].init(actor_params), critic_opt=p.tx["critic"].init(critic_params),
        alpha_opt=p.tx["alpha"].init(log_alpha), rule=p.rule.init(p.cfg), step=jnp.zeros((), jnp.int32))


class UpdateKeys(NamedTuple):
    """The randomness of one update, split in one place."""

    next: jax.Array  # a' ~ π(·|s') of line 5
    subset: jax.Array  # the rule's own draws for the target (REDQ's subset)
    actor: jax.Array  # a_φ ~ π(·|s) of line 10
    alpha: jax.Array  # the α step's own sample (``alpha_sample=own``)


def update_keys(key: jax.Array) -> UpdateKeys:
    k_next, k_subset, k_actor = jax.random.split(key, 3)
    return UpdateKeys(k_next, k_subset, k_actor, jax.random.fold_in(key, 1))


def update_step(p: Parts, state: LearnerState, batch: Batch, key: jax.Array):
    """One update in Algorithm 1's order: lines 5-7, the rule's own step (8-9 for DEA), 10-11.
    Its metrics are per row where they are batch means (``batch_means`` says why), and not yet
    averaged over data-parallel devices."""
    keys = update_keys(key)
    target = bootstrap_target(p, state, batch, keys)
    critics_before = state.critic_params
    state, q_sa, metrics = critic_step(p, state, batch, target)
    td = jnp.abs(jnp.mean(q_sa, axis=0) - target.y)
    if p.rule.reads_updated_critics(p.cfg):
        inputs = RuleInputs(p.critic_q(state.critic_params, batch.obs, batch.action),
                            p.critic_q(state.target_params, batch.next_obs, target.next_action),
                            target.base, target.discount)
    else:
        inputs = RuleInputs(q_sa, target.q_next, target.base, target.discount)
    rule_state, rule_metrics = p.rule.step(p.cfg, state.rule, inputs, p.all_mean)
    state = state.replace(rule=rule_state)
    critics = critics_before if p.cfg.actor_critics == "pre_update" else state.critic_params
    if p.cfg.policy_delay == 1:
        state, policy_metrics = policy_step(p, state, batch.obs, critics, keys)
    else:  # actor and α every k-th update (REDQ's reference uses k = UTD)
        state, policy_metrics = jax.lax.cond(state.step % p.cfg.policy_delay == 0,
                                             lambda *a: policy_step(p, *a), skip_policy,
                                             state, batch.obs, critics, keys)
    state = state.replace(step=state.step + 1)
    metrics |= rule_metrics | policy_metrics | {"alpha/value": jnp.exp(state.log_alpha)} | p.rule.metrics(state.rule)
    return state, metrics, td


def critic_step(p: Parts, state: LearnerState, batch: Batch, target: "Target"):
    """Lines 6-7: the critics regress onto y_κ̄, then the targets follow by Polyak averaging."""
    critic_params, critic_opt, _, (q_sa, row_loss) = gradient_step(
        p.tx["critic"], lambda params: critic_loss(p.critic, params, batch, target.y, p.cfg.critic_loss,
                                                   p.cfg.truncation == "mask", p.critic_step_q),
        state.critic_params, state.critic_opt, p.all_mean)
    target_params = optax.incremental_update(critic_params, state.target_params, p.cfg.tau)
    metrics = {"critic/loss": row_loss, "critic/q_mean": jnp.mean(q_sa, axis=0), "critic/target_mean": target.y,
               "ensemble/disagreement": agg.disagreement(q_sa),
               "ensemble/target_disagreement": agg.disagreement(target.q_next)}  # per row
    state = state.replace(critic_params=critic_params, critic_opt=critic_opt, target_params=target_params)
    return state, q_sa, metrics


def policy_step(p: Parts, state: LearnerState, obs: jax.Array, critic_params, keys: UpdateKeys):
    """Lines 10-11: the actor ascends Q̃_κ − α log π on ``critic_params``, then α tracks the
    entropy target on the log π of the actor's sample or (``alpha_sample=own``) of one of its
    own, both from the policy before the actor step."""
    actor_params, actor_opt, _, (log_prob, row_loss) = gradient_step(
        p.tx["actor"], lambda params: actor_loss(
            p.actor, p.critic_q, lambda q: p.rule.actor_reference(p.cfg, q, state.rule), params,
            critic_params, obs, jnp.exp(state.log_alpha), keys.actor),
        state.actor_params, state.actor_opt, p.all_mean)
    if p.cfg.alpha_sample == "own":
        log_prob = sample_action(p.actor, state.actor_params, obs, keys.alpha)[1]
    log_alpha, alpha_opt, al_loss, _ = gradient_step(
        p.tx["alpha"], lambda la: alpha_loss(la, jax.lax.stop_gradient(log_prob), p.entropy_target,
                                             p.cfg.alpha_loss),
        state.log_alpha, state.alpha_opt, p.all_mean)
    state = state.replace(actor_params=actor_params, actor_opt=actor_opt,
                          log_alpha=log_alpha, alpha_opt=alpha_opt)
    return state, {"actor/loss": row_loss, "actor/entropy": -log_prob, "alpha/loss": al_loss}


def skip_policy(state: LearnerState, obs, critic_params, keys):
    rows = jnp.zeros(obs.shape[:1])
    return state, {"actor/loss": rows, "actor/entropy": rows, "alpha/loss": jnp.zeros(())}


class Target(NamedTuple):
    """Line 5's shared bootstrap: y = base + discount · Q̄(s', a'), a' ~ π(·|s') drawn once."""

    y: jax.Array  # [B] the critic target y_κ̄
    base: jax.Array  # [B] r − γ (1 − d) α log π(a'|s')
    discount: jax.Array  # [B] γ (1 − d)
    next_action: jax.Array  # [B, act] a'
    q_next: jax.Array  # [N, B] Q̄_i(s', a')


def bootstrap_target(p: Parts, state: LearnerState, batch: Batch, keys: UpdateKeys) -> Target:
    """The target of line 6 with the rule's reference Q̄ (min, subset min or m̄ + κ̄ δ̄)."""
    discount = p.cfg.gamma * (1.0 - batch.terminated)
    next_action, next_log_prob = sample_action(p.actor, state.actor_params, batch.next_obs, keys.next)
    base = batch.reward - discount * jnp.exp(state.log_alpha) * next_log_prob
    q_next = p.critic_q(state.target_params, batch.next_obs, next_action)
    q_bar = p.rule.target_reference(p.cfg, q_next, state.rule, keys.subset)
    y = jax.lax.stop_gradient(bootstrap(base, discount, q_bar))
    return Target(y, jax.lax.stop_gradient(base), discount, next_action, jax.lax.stop_gradient(q_next))
