"""Outside the update: with ``autoreset=first_state`` our vector env is the env Brax SAC trains on.

Brax SAC steps a Brax task through ``brax.envs.training.wrap`` and a Playground task through
``mujoco_playground.wrapper.wrap_for_brax_training`` (a time limit, then a restart from each
env's cached first state). From the same first states and under the same actions, our
``MjxVecEnv`` gives the same observations, ends and time-limit flags, step for step, through
episodes that end by the time limit and (hopper) by falling, and the same rewards to the last
bit or two: each side's step is its own XLA program, and on some CPUs the two sum a reward's
terms in different orders. So the peer and our SAC rule with ``profile=brax`` learn from the
same env stream; what differs between them lies elsewhere.
"""

import jax
import numpy as np
import pytest

from envs import make_mjx

N, LENGTH, STEPS = 4, 12, 40


def brax_wrapped(env):
    from brax.envs import training

    return training.wrap(env, episode_length=LENGTH, action_repeat=1)


def playground_wrapped(env):
    from mujoco_playground import wrapper

    return wrapper.wrap_for_brax_training(env, episode_length=LENGTH, action_repeat=1)


def align_playground_resets(ours):
    """Playground's wrapper resets env i from a key it derives from key i (the second words of
    a split of it: ``rng_key[..., 1]``), where ours resets from key i itself: ours derives the
    same key, so both start from one state."""
    reset_one = jax.vmap(ours.env.reset)
    ours._reset_batch = lambda keys: reset_one(jax.vmap(jax.random.split)(keys)[..., 1])


@pytest.mark.parametrize("name, wrap, aligned", [
    ("cartpole-balance", playground_wrapped, align_playground_resets),
    # The tasks of the massive cells against the peer; each a compile of a minute or so.
    pytest.param("hopper", brax_wrapped, None, marks=pytest.mark.slow),
    pytest.param("ant", brax_wrapped, None, marks=pytest.mark.slow),
    pytest.param("cheetah-run", playground_wrapped, align_playground_resets, marks=pytest.mark.slow),
    pytest.param("walker-run", playground_wrapped, align_playground_resets, marks=pytest.mark.slow),
])
def test_our_env_with_first_state_resets_steps_as_brax_sacs_training_env(name, wrap, aligned):
    ours = make_mjx(name, N, episode_length=LENGTH, autoreset="first_state")
    if aligned:
        aligned(ours)
    theirs = wrap(ours.env)
    key = jax.random.PRNGKey(3)
    state, obs = jax.jit(ours.reset)(key)
    their_state = jax.jit(theirs.reset)(jax.random.split(jax.random.split(key)[0], N))  # ours' env keys
    np.testing.assert_array_equal(obs, their_state.obs)
    step, their_step = jax.jit(ours.step), jax.jit(theirs.step)
    actions = jax.random.uniform(jax.random.PRNGKey(4), (STEPS, N, ours.action_size), minval=-1, maxval=1)
    ends = np.zeros(2, int)
    for action in actions:
        state, out = step(state, action)
        their_state = their_step(their_state, action)
        np.testing.assert_array_equal(out.obs, their_state.obs)  # after a restart: the first state's
        np.testing.assert_allclose(out.reward, their_state.reward, rtol=1e-6, atol=1e-6)
        np.testing.assert_array_equal(out.terminated | out.truncated, their_state.done.astype(bool))
        np.testing.assert_array_equal(out.truncated, their_state.info["truncation"].astype(bool))
        ends += int(out.terminated.sum()), int(out.truncated.sum())
    assert ends[1] >= N  # every env met the time limit and restarted at least once
    if name == "hopper":
        assert ends[0] > 0  # and some fell
