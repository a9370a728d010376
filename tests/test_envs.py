"""The task suite: sizes, bit-for-bit host adapters, termination vs truncation, mjx in a scan."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import TASKS, TaskError, get_task, make_host, make_mjx, resolve_backend, table
from envs.host import flatten_observation, rescale


def test_unknown_task_and_backend_errors_list_choices():
    with pytest.raises(TaskError, match="unknown env 'hoper-v5'; did you mean Hopper-v5"):
        get_task("hoper-v5")
    with pytest.raises(TaskError, match="has no 'mjx' backend; it supports: host"):
        resolve_backend(get_task("InvertedPendulum-v5"), "mjx")
    with pytest.raises(TaskError, match="unknown backend 'gpu'"):
        resolve_backend(get_task("ant"), "gpu")
    assert resolve_backend(get_task("cheetah-run"), "") == "mjx"


def test_table_lists_every_task():
    text = table()
    for name in TASKS:
        assert name in text
    assert len(TASKS) == 21


@pytest.mark.parametrize("name", ["Hopper-v5", "Humanoid-v5", "cheetah-run", "quadruped-run", "InvertedPendulum-v5"])
def test_host_sizes_match_table(name):
    env = make_host(name, seeds=[0, 1])
    obs = env.reset()
    task = get_task(name)
    assert obs.shape == (2, task.obs_size)
    step = env.step(np.zeros((2, task.action_size)))
    assert step.obs.shape == step.next_obs.shape == (2, task.obs_size)
    assert step.reward.shape == step.terminated.shape == step.truncated.shape == (2,)


def test_gymnasium_adapter_is_bit_for_bit_raw_gymnasium():
    import gymnasium as gym

    env = make_host("Hopper-v5", seeds=[3])
    raw = gym.make("Hopper-v5")
    obs, raw_obs = env.reset(), raw.reset(seed=3)[0]
    np.testing.assert_array_equal(obs[0], raw_obs.astype(np.float32))
    actions = np.random.default_rng(0).uniform(-1, 1, (50, 3))
    for a in actions:
        step = env.step(a[None])
        raw_obs, raw_r, raw_term, _, _ = raw.step(a)
        np.testing.assert_array_equal(step.next_obs[0], raw_obs.astype(np.float32))
        assert step.reward[0] == np.float32(raw_r)
        assert step.terminated[0] == raw_term
        if raw_term:
            break


def test_dm_control_adapter_is_bit_for_bit_raw_dm_control():
    from dm_control import suite

    env = make_host("cheetah-run", seeds=[5])
    raw = suite.load("cheetah", "run", task_kwargs={"random": 5})
    obs, ts = env.reset(), raw.reset()
    np.testing.assert_array_equal(obs[0], flatten_observation(ts.observation).astype(np.float32))
    for a in np.random.default_rng(1).uniform(-1, 1, (30, 6)):
        step = env.step(a[None])
        ts = raw.step(a)
        np.testing.assert_array_equal(step.next_obs[0], flatten_observation(ts.observation).astype(np.float32))
        assert step.reward[0] == np.float32(ts.reward)


def test_host_truncation_keeps_final_observation_and_is_not_termination():
    env = make_host("cheetah-run", seeds=[0], episode_length=10)
    env.reset()
    for t in range(10):
        step = env.step(np.full((1, 6), 0.5))
    assert step.truncated[0] and not step.terminated[0]
    # next_obs is the final observation of the episode, obs the first of the next one.
    assert not np.allclose(step.next_obs, step.obs)
    assert not env.step(np.zeros((1, 6))).truncated[0]


def test_gymnasium_hopper_falling_terminates():
    env = make_host("Hopper-v5", seeds=[0])
    env.reset()
    for t in range(1000):
        step = env.step(np.array([[1.0, -1.0, 1.0]]))
        if step.terminated[0]:
            break
    assert step.terminated[0] and not step.truncated[0]


@pytest.mark.parametrize("name", ["Hopper-v5", "cheetah-run"])
def test_worker_envs_are_the_in_process_envs_step_for_step(name):
    """Five envs over three workers (shards of 2, 1, 2): every field of every step, resets
    included, equals the in-process loop's; a state moves either way between the two."""
    task, seeds = get_task(name), [3, 4, 5, 6, 7]
    here, there = make_host(name, seeds, episode_length=12), make_host(name, seeds, episode_length=12, workers=3)
    try:
        np.testing.assert_array_equal(here.reset(), there.reset())
        actions = np.random.default_rng(0).uniform(-1, 1, (40, 5, task.action_size))
        for t, a in enumerate(actions):
            if t == 20:  # swap states: each continues from the other's
                mine, theirs = here.get_state(), there.get_state()
                here.set_state(theirs)
                there.set_state(mine)
            for x, y in zip(here.step(a), there.step(a)):
                np.testing.assert_array_equal(x, y)
    finally:
        there.close()


def test_a_failing_or_dead_worker_is_one_clear_error():
    from envs.workers import EnvWorkerError

    env = make_host("cheetah-run", [0, 1], workers=2)
    processes = [w.process for w in env._workers]
    try:
        with pytest.raises(EnvWorkerError, match="env worker 0 failed: .*Error"):
            env.set_state({"envs": [None, None], "obs": np.zeros((2, 17)), "t": np.zeros(2)})
        env._workers[1].process.kill()
        env._workers[1].process.wait()
        with pytest.raises(EnvWorkerError, match="env worker 1 exited"):
            env.step(np.zeros((2, 6)))
    finally:
        env.close()
    assert all(p.poll() is not None for p in processes)  # close() leaves no worker behind


def test_worker_processes_drop_mujocos_settotalmass_notice(capfd):
    """dm_control's cheetah sets MuJoCo 4's deprecated ``settotalmass``: each compile of it logs
    a warning, once per env. The CLI drops it in its own process; worker processes must too,
    or an evaluation over workers prints a hundred of them."""
    from envs import quiet_compiler_notices

    quiet_compiler_notices()  # as the CLI does in its process: what is left comes from workers
    env = make_host("cheetah-run", [0, 1, 2], workers=2)
    try:
        env.reset()
    finally:
        env.close()
    assert "settotalmass" not in capfd.readouterr().err


def test_rescale_maps_unit_box_to_bounds():
    low, high = np.array([-0.4, 0.0]), np.array([0.4, 2.0])
    np.testing.assert_allclose(rescale(np.array([-1.0, 1.0]), low, high), [-0.4, 2.0])
    np.testing.assert_allclose(rescale(np.array([0.0, 5.0]), low, high), [0.0, 2.0])


@pytest.mark.parametrize("name", ["cartpole-balance", pytest.param("ant", marks=pytest.mark.slow)])
def test_mjx_step_traces_once_in_scan_with_two_envs(name):
    env = make_mjx(name, num_envs=2, episode_length=7)
    task = get_task(name)
    traces = []

    @jax.jit
    def rollout(key):
        state, obs = env.reset(key)

        def body(state, k):
            traces.append(1)
            action = jax.random.uniform(k, (2, task.action_size), minval=-1, maxval=1)
            state, step = env.step(state, action)
            return state, step

        return obs, jax.lax.scan(body, state, jax.random.split(key, 15))

    obs, (state, steps) = rollout(jax.random.PRNGKey(0))
    assert len(traces) == 1
    assert obs.shape == (2, task.obs_size)
    assert steps.next_obs.shape == (15, 2, task.obs_size)
    finished = np.asarray(steps.terminated | steps.truncated)
    if name == "cartpole-balance":  # never terminates: truncated exactly at t = 7 and 14
        assert not steps.terminated.any()
        np.testing.assert_array_equal(np.where(finished[:, 0])[0], [6, 13])
    # Where an episode ended, the next obs to act on is a fresh reset, not s'.
    t, i = np.argwhere(finished)[0]
    assert not np.allclose(steps.next_obs[t, i], steps.obs[t, i])
    # Where it did not, s' is the obs we act on next.
    t, i = np.argwhere(~finished)[0]
    np.testing.assert_array_equal(steps.next_obs[t, i], steps.obs[t, i])


@pytest.mark.parametrize("name, backends, obs, act, length", [
    ("InvertedDoublePendulum-v5", ("host",), 9, 1, 1000),
    ("Reacher-v5", ("host",), 10, 2, 50),
    ("finger-spin", ("mjx", "host"), 9, 2, 1000),
    ("ball_in_cup-catch", ("mjx", "host"), 8, 2, 1000),
    ("reacher-hard", ("mjx", "host"), 6, 2, 1000),
    ("acrobot-swingup", ("mjx", "host"), 6, 1, 1000),
    ("fish-upright", ("host",), 21, 5, 1000),
    pytest.param("reacher", ("mjx",), 11, 2, 1000, marks=pytest.mark.slow),  # ~25 s: one Brax task is enough
    ("inverted_double_pendulum", ("mjx",), 8, 1, 1000),
])
def test_any_task_by_name_reads_its_sizes_from_the_env(name, backends, obs, act, length):
    task = get_task(name)
    assert (task.backends, task.obs_size, task.action_size, task.episode_length) == (backends, obs, act, length)
    if "host" in backends:
        env = make_host(name, seeds=[0])
        assert env.reset().shape == (1, obs)
        assert env.step(np.zeros((1, act))).obs.shape == (1, obs)


def test_a_catalogue_task_trains_on_mjx():
    env = make_mjx("walker-walk", num_envs=2)
    state, obs = jax.jit(env.reset)(jax.random.PRNGKey(0))
    assert obs.shape == (2, get_task("walker-walk").obs_size)


def vmapped_steps(env, n_steps, axis_name=None):
    """``n_steps`` steps of two seeds' env batches under ``vmap`` (zero actions)."""
    keys = jax.random.split(jax.random.PRNGKey(1), 2)
    state, _ = jax.vmap(env.reset)(keys)
    step = jax.jit(jax.vmap(env.step, axis_name=axis_name))
    out = []
    for _ in range(n_steps):
        state, env_step = step(state, np.zeros((2, env.num_envs, env.action_size), np.float32))
        out.append(env_step)
    return out


def test_under_a_seeds_vmap_the_reset_runs_only_when_an_env_finished():
    # A batched predicate turns lax.cond into a select that computes both branches: without
    # the seeds axis every step under vmap pays a full reset; with it, only steps where an env
    # of some seed finished do, and the steps are the same.
    counts = {}

    def counting(env, name):
        reset_all = env._reset_all

        def counted(keys):
            jax.debug.callback(lambda: counts.__setitem__(name, counts.get(name, 0) + 1))
            return reset_all(keys)

        env._reset_all = counted
        return env

    named = counting(make_mjx("cartpole-balance", 2, episode_length=4, seeds_axis="seeds"), "named")
    plain = counting(make_mjx("cartpole-balance", 2, episode_length=4), "plain")
    counts.clear()  # the resets of the initial states
    steps_named = vmapped_steps(named, 6, axis_name="seeds")
    steps_plain = vmapped_steps(plain, 6)
    # (A callback under vmap may fire once per seed: counts are calls, not steps.)
    assert 1 <= counts.get("named", 0) <= 2  # step 4 alone truncates episodes: one reset
    assert counts["plain"] >= 6  # computed on every one of the six steps
    for a, b in zip(steps_named, steps_plain):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_autoreset_first_state_restarts_each_env_where_it_first_began():
    """``autoreset=first_state`` (Brax's and Playground's training wrappers): a finished env
    starts its next episode from its own first state again; ``fresh`` draws a new one."""
    firsts = {}
    for mode in ("first_state", "fresh"):
        env = make_mjx("cartpole-balance", 2, episode_length=3, autoreset=mode)
        state, obs = jax.jit(env.reset)(jax.random.PRNGKey(0))
        step = jax.jit(env.step)
        for _ in range(3):  # the third step ends the episode (time limit) and resets
            state, out = step(state, jnp.zeros((2, env.action_size)))
        assert bool(out.truncated.all())
        firsts[mode] = (obs, out.obs)
    first, again = firsts["first_state"]
    np.testing.assert_array_equal(again, first)
    assert not np.allclose(firsts["fresh"][1], firsts["fresh"][0])
