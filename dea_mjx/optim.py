"""One optimiser step on a loss, shared by every parameter group of the learner."""

from __future__ import annotations

import jax
import optax


def gradient_step(tx: optax.GradientTransformation, loss_fn, params, opt_state, reduce=lambda g: g):
    """One optimiser step on ``loss_fn(params) -> (loss, aux)``; ``reduce`` averages the gradient
    over data-parallel devices. Returns (params, opt_state, loss, aux)."""
    (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(params)
    updates, opt_state = tx.update(reduce(grads), opt_state, params)
    return optax.apply_updates(params, updates), opt_state, loss, aux
