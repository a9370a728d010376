"""Brax SAC's own parts, as this project uses them beside its own learner.

``brax_update`` rebuilds Brax SAC's gradient update (``brax/training/agents/sac/train.py``'s
``sgd_step``) from Brax's own loss functions and update helpers, so that a test can hold our
update against it (``tests/test_peer.py``) and the benchmark can count its kernels;
``shim_brax_replication`` lets Brax SAC's ``train()`` run on a current JAX.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax


def shim_brax_replication() -> None:
    """brax 0.14.2's SAC calls ``jax.device_put_replicated``, which current jax removed: stand in
    a stack-and-``device_put`` (one copy per device, leading device axis, as before)."""
    if getattr(jax, "_dea_mjx_shim", False):
        return

    def device_put_replicated(tree, devices):
        stacked = jax.tree.map(lambda x: jnp.stack([jnp.asarray(x)] * len(devices)), tree)
        return jax.device_put(stacked, devices[0]) if len(devices) == 1 else jax.device_put(stacked)

    jax.device_put_replicated = device_put_replicated
    jax._dea_mjx_shim = True


class BraxState(NamedTuple):
    """The parts of Brax SAC's ``TrainingState`` one gradient update reads and writes."""

    policy_params: Any
    q_params: Any
    target_q_params: Any
    alpha_params: jax.Array  # log α
    policy_optimizer_state: Any
    q_optimizer_state: Any
    alpha_optimizer_state: Any
    normalizer_params: Any


def brax_update(sac_network, action_size: int, learning_rate: float, discounting: float, tau: float,
                reward_scaling: float = 1.0):
    """``(init(policy_params, q_params, normalizer_params) -> BraxState, step(state, transitions,
    keys) -> (state, losses))``: one update of Brax SAC, in ``sgd_step``'s order — the α step,
    then the critic step with the α of before, the actor step on the critics of before, then
    the targets — from ``brax.training.agents.sac.losses.make_losses`` and
    ``brax.training.gradients.gradient_update_fn`` with the optimisers ``train()`` makes (Adam
    at ``learning_rate``; α's at 3e-4, fixed there). ``keys``: (key_alpha, key_critic,
    key_actor), the three keys ``sgd_step`` splits off."""
    from brax.training import gradients
    from brax.training.agents.sac import losses

    alpha_loss, critic_loss, actor_loss = losses.make_losses(
        sac_network=sac_network, reward_scaling=reward_scaling, discounting=discounting, action_size=action_size)
    alpha_opt, policy_opt, q_opt = optax.adam(3e-4), optax.adam(learning_rate), optax.adam(learning_rate)
    alpha_update = gradients.gradient_update_fn(alpha_loss, alpha_opt, pmap_axis_name=None)
    critic_update = gradients.gradient_update_fn(critic_loss, q_opt, pmap_axis_name=None)
    actor_update = gradients.gradient_update_fn(actor_loss, policy_opt, pmap_axis_name=None)

    def init(policy_params, q_params, normalizer_params) -> BraxState:
        log_alpha = jnp.asarray(0.0, jnp.float32)
        return BraxState(policy_params, q_params, q_params, log_alpha, policy_opt.init(policy_params),
                         q_opt.init(q_params), alpha_opt.init(log_alpha), normalizer_params)

    def step(ts: BraxState, transitions, keys):
        key_alpha, key_critic, key_actor = keys
        a_loss, alpha_params, alpha_state = alpha_update(
            ts.alpha_params, ts.policy_params, ts.normalizer_params, transitions, key_alpha,
            optimizer_state=ts.alpha_optimizer_state)
        alpha = jnp.exp(ts.alpha_params)
        c_loss, q_params, q_state = critic_update(
            ts.q_params, ts.policy_params, ts.normalizer_params, ts.target_q_params, alpha, transitions,
            key_critic, optimizer_state=ts.q_optimizer_state)
        p_loss, policy_params, policy_state = actor_update(
            ts.policy_params, ts.normalizer_params, ts.q_params, alpha, transitions, key_actor,
            optimizer_state=ts.policy_optimizer_state)
        target = jax.tree.map(lambda x, y: x * (1 - tau) + y * tau, ts.target_q_params, q_params)
        new = BraxState(policy_params, q_params, target, alpha_params, policy_state, q_state, alpha_state,
                        ts.normalizer_params)
        return new, {"critic_loss": c_loss, "actor_loss": p_loss, "alpha_loss": a_loss}

    return init, step


def brax_transitions(batch):
    """Our ``Batch`` as Brax's ``Transition``: ``discount`` is 1 − done, where a time-limit row
    is done too (Brax's episode wrapper ends the episode there) and carries ``truncation``."""
    from brax.training.types import Transition

    truncation = jnp.zeros_like(batch.reward) if batch.truncated is None else batch.truncated
    done = jnp.maximum(batch.terminated, truncation)
    return Transition(observation=batch.obs, action=batch.action, reward=batch.reward,
                      discount=1.0 - done, next_observation=batch.next_obs,
                      extras={"state_extras": {"truncation": truncation}, "policy_extras": {}})
