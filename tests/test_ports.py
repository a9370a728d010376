"""The MJX ports of Gymnasium's v5 tasks against Gymnasium's own CPU envs.

Along random-action Gymnasium episodes (reset on termination) we record MuJoCo's state
before and after each step, then check, batched over the steps:

- the *terms*: our observation, reward and termination computed from MuJoCo's own data
  agree with Gymnasium's to float32 precision (this pins the v5 semantics down exactly);
- the *physics*: one ``port.step`` from MuJoCo's state before the step lands on Gymnasium's
  observation and reward, to float32 precision on every step without a contact and, with one,
  within the bounds of ``CONTACT_BOUND``. Humanoid's solver differs (MuJoCo's PGS, which MJX
  lacks, against Newton); Ant differs on steps with a foot near the floor: MJX's capsule-plane
  contact frame is not MuJoCo's, and the pyramidal friction cone turns with the frame (see the
  README). The test pins those differences down rather than loosening one tolerance for all.
"""

from __future__ import annotations

import copy
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
from mujoco import mjx  # noqa: E402

from envs import ports  # noqa: E402

STEPS = 96
# One-step agreement on steps with a contact (relative to max(1, |Gymnasium's value|)): measured
# at most 6.7e-5 for the planar tasks; Humanoid 4.2e-3 (PGS in MuJoCo, Newton in MJX: the two
# solvers stop at different points); Ant's contact frames differ (None: not bounded).
CONTACT_BOUND = {"Hopper-v5": 1e-3, "Walker2d-v5": 1e-3, "HalfCheetah-v5": 1e-3,
                 "Humanoid-v5": 1e-2, "Ant-v5": None}


@functools.cache
def record(name: str, steps: int = STEPS, seed: int = 0):
    """Gymnasium's transitions: (before, after) as batched mjx Data, actions, obs, rewards,
    terminations, and whether a contact was active at any substep of the step."""
    port = ports.load(name)
    env = gym.make(name, disable_env_checker=True)
    base, model = env.unwrapped, port.mj_model
    low, high = env.action_space.low, env.action_space.high
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    rows = []
    for _ in range(steps):
        action = rng.uniform(-1.0, 1.0, port.action_size)
        ctrl = low + 0.5 * (action + 1.0) * (high - low)
        before = mjx.put_data(model, base.data)
        contact = touches(base.model, base.data, ctrl, base.frame_skip)
        obs, reward, terminated, _, _ = env.step(ctrl)
        rows.append((before, mjx.put_data(model, base.data), action, obs, reward, terminated, contact))
        if terminated:
            env.reset()
    stack = lambda *xs: jax.tree.map(lambda *leaves: jnp.stack(leaves), *xs)
    before, after = stack(*[r[0] for r in rows]), stack(*[r[1] for r in rows])
    actions, obs, rewards, terminated, contact = (np.array([r[i] for r in rows]) for i in range(2, 7))
    return port, before, after, actions.astype(np.float32), obs, rewards, terminated, contact


def touches(model, data, ctrl, frame_skip: int, slack: float = 0.01) -> bool:
    """Whether a geom comes within ``slack`` of a contact during the coming env step: the
    substeps run on a copy, collisions are detected with every margin widened by ``slack``
    (RK4's intermediate stages reach states between the substeps)."""
    import mujoco

    near = copy.copy(model)
    near.geom_margin[:] += slack
    data, scratch = copy.copy(data), mujoco.MjData(near)
    data.ctrl[:] = ctrl
    touched = False
    for _ in range(frame_skip + 1):
        scratch.qpos[:] = data.qpos
        mujoco.mj_fwdPosition(near, scratch)
        touched |= scratch.ncon > 0
        mujoco.mj_step(model, data)
    return touched


def relative_error(ours, theirs):
    ours, theirs = np.asarray(ours, np.float64), np.asarray(theirs, np.float64)
    return np.abs(ours - theirs) / np.maximum(1.0, np.abs(theirs))


@pytest.mark.parametrize("name", list(ports.GYMNASIUM))
def test_reset_observation_matches_gymnasium(name):
    port = ports.load(name)
    env = gym.make(name, disable_env_checker=True)
    obs, _ = env.reset(seed=3)
    data = env.unwrapped.data
    ours = port.state_from(data.qpos.copy(), data.qvel.copy()).obs
    assert ours.shape == obs.shape == (port.observation_size,)
    assert relative_error(ours, obs).max() < 1e-5


@pytest.mark.parametrize("name", list(ports.GYMNASIUM))
def test_observation_reward_and_termination_terms_match_gymnasium(name):
    port, before, after, actions, obs, rewards, terminated, _ = record(name)

    @jax.vmap
    def terms(before, after, action):
        reward, healthy = port.reward(before, after, port.ctrl(action))
        return port.observation(after), reward, port.terms.terminates & ~healthy

    ours_obs, ours_reward, ours_term = jax.jit(terms)(before, after, actions)
    assert relative_error(ours_obs, obs).max() < 1e-5
    assert relative_error(ours_reward, rewards).max() < 1e-4  # velocities: a difference over dt
    np.testing.assert_array_equal(np.asarray(ours_term), terminated)
    if port.terms.terminates:
        assert terminated.any(), "the random episodes should reach a termination"


# Each task's step compiles for 15-60 s on a 2-core CPU: Hopper (contacts and termination)
# runs in the default set, the others with the slow set.
@pytest.mark.parametrize("name", [n if n == "Hopper-v5" else pytest.param(n, marks=pytest.mark.slow)
                                  for n in ports.GYMNASIUM])
def test_one_mjx_step_from_mujocos_state_lands_on_gymnasiums_step(name):
    port, before, _, actions, obs, rewards, terminated, contact = record(name)
    state = ports.PortState(before, jnp.zeros((STEPS, port.observation_size)),
                            jnp.zeros(STEPS), jnp.zeros(STEPS))
    nxt = jax.jit(jax.vmap(port.step))(state, actions)
    obs_error = relative_error(nxt.obs, obs).max(axis=1)
    free = ~contact
    # float32 physics against float64 over 4-5 substeps (measured at most 3e-5 without contact)
    assert free.sum() >= 5 and obs_error[free].max() < 1e-4, obs_error[free].max()
    bound = CONTACT_BOUND[name]
    if bound is None:  # Ant: a differing friction pyramid; pin the difference down
        assert obs_error[contact].max() > 1e-2, "MJX now matches MuJoCo's contacts: tighten this test"
        return
    assert obs_error[contact].max() < bound, obs_error[contact].max()
    assert relative_error(nxt.reward, rewards).max() < bound
    np.testing.assert_array_equal(np.asarray(nxt.done) > 0, terminated)


def test_reset_noise_has_gymnasiums_law():
    keys = jax.random.split(jax.random.PRNGKey(0), 2048)
    for name, uniform_qvel in (("Hopper-v5", True), ("HalfCheetah-v5", False)):
        port = ports.load(name)
        qpos, qvel = (np.asarray(x) for x in jax.jit(jax.vmap(port.reset_qpos_qvel))(keys))
        s = port.terms.reset_noise
        qpos = qpos - np.asarray(port.init_qpos)
        assert np.abs(qpos).max() <= s * (1 + 1e-5) and abs(qpos.std() - s / np.sqrt(3)) < 0.05 * s
        if uniform_qvel:
            assert np.abs(qvel).max() <= s * (1 + 1e-5)
        else:  # s·N(0, 1): unbounded, standard deviation s
            assert np.abs(qvel).max() > 2.5 * s and abs(qvel.std() - s) < 0.05 * s


@functools.cache
def record_quadruped(steps: int = 48, seed: int = 0):
    """dm_control quadruped-run transitions: MuJoCo's state before each step (batched mjx
    Data), actions, observations and rewards; plus the first reset's state and observation."""
    from dm_control import suite

    from envs.host import flatten_observation

    port = ports.load("quadruped-run")
    env = suite.load("quadruped", "run", task_kwargs={"random": seed})
    physics, rng = env.physics, np.random.default_rng(seed)
    spec = env.action_spec()
    first = flatten_observation(env.reset().observation)
    reset = (physics.data.qpos.copy(), physics.data.qvel.copy(), first)
    rows = []
    for _ in range(steps):
        action = rng.uniform(-1.0, 1.0, port.action_size)
        before = mjx.put_data(port.mj_model, physics.data)
        step = env.step(spec.minimum + 0.5 * (action + 1.0) * (spec.maximum - spec.minimum))
        rows.append((before, action, flatten_observation(step.observation), step.reward))
    before = jax.tree.map(lambda *leaves: jnp.stack(leaves), *[r[0] for r in rows])
    actions, obs, rewards = (np.array([r[i] for r in rows]) for i in range(1, 4))
    return port, reset, before, actions.astype(np.float32), obs, rewards


@pytest.mark.slow  # compiles the collision pass: ~40 s on a 2-core CPU
def test_quadruped_reset_height_and_observation_match_dm_control():
    port, (qpos, qvel, obs), *_ = record_quadruped()
    ours = port.state_from(qpos, qvel)
    assert ours.obs.shape == obs.shape == (78,) and relative_error(ours.obs, obs).max() < 1e-5
    # dm_control raises the randomly oriented body in 1 cm steps until nothing touches
    height = jax.jit(port._lowest_free_height)(jnp.asarray(qpos[3:7], jnp.float32))
    assert abs(float(height) - qpos[2]) < 1e-6 and qpos[2] > 0.0


@pytest.mark.slow  # about a minute on a 2-core CPU
def test_quadruped_one_mjx_step_lands_on_dm_controls_step():
    port, _, before, actions, obs, rewards = record_quadruped()
    n = len(actions)
    state = ports.PortState(before, jnp.zeros((n, port.observation_size)), jnp.zeros(n), jnp.zeros(n))
    nxt = jax.jit(jax.vmap(port.step))(state, actions)
    error = relative_error(nxt.obs, obs)
    # measured: median 5e-5; at most 3e-3, on the arcsinh'd toe force/torque readings (the
    # contact forces: float32 against float64 in the constraint solve)
    assert np.median(error.max(axis=1)) < 1e-4 and error.max() < 1e-2, error.max()
    assert error[:, :-24].max() < 1e-3  # everything but the toe force/torque readings
    assert relative_error(nxt.reward, rewards).max() < 1e-4


def test_linear_tolerance_is_dm_controls():
    from dm_control.utils import rewards

    x = np.linspace(-12.0, 12.0, 97)
    for lower, margin, at_margin in ((5.0, 5.0, 0.5), (0.5, 0.5, 0.5), (1.0, 2.0, 0.0)):
        theirs = rewards.tolerance(x, bounds=(lower, float("inf")), margin=margin,
                                   sigmoid="linear", value_at_margin=at_margin)
        np.testing.assert_allclose(ports.linear_tolerance(jnp.asarray(x), lower, margin, at_margin),
                                   theirs, atol=1e-6)
