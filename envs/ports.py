"""Pure-JAX MJX ports of the paper's host-only tasks: Gymnasium MuJoCo v5's Hopper, Walker2d,
HalfCheetah, Ant and Humanoid, built from Gymnasium's own model files with its default
arguments (observation, reward terms, termination, reset noise), and dm_control's
quadruped-walk and quadruped-run from the suite's own model and reward.

Each port is a single env with ``reset(key) -> PortState`` and ``step(state, action) ->
PortState``, the shape ``envs.mjx.MjxVecEnv`` batches. Actions arrive in [−1, 1] and map to the
actuators' ``ctrlrange`` affinely, as the host backend maps them to Gymnasium's action space,
so a policy means the same thing on both backends.

What Gymnasium does that a port must copy exactly (``tests/test_ports.py`` checks each against
the CPU env step by step):

- ``step`` runs ``frame_skip`` MuJoCo steps, then ``mj_rnePostConstraint`` so that
  ``cfrc_ext`` (Ant's and Humanoid's contact forces) is filled in.
- Body positions read after a step (Ant's torso ``xpos``, Humanoid's centre of mass from
  ``xipos``) are the ones ``mj_step`` computed *before* its last integration: one substep stale.
  ``mjx.step`` has the same order, so reading ``data.xpos`` after it matches.
- Reset is ``init_qpos + U(−s, s)`` and ``init_qvel + U(−s, s)`` (Hopper, Walker2d, Humanoid) or
  ``+ s·N(0, 1)`` (HalfCheetah, Ant), then ``mj_forward``; ``cfrc_ext`` is zero in the first
  observation (``mj_resetData`` cleared it and ``mj_forward`` does not compute it).

One physics difference we cannot copy: Gymnasium's ``humanoid.xml`` asks for the PGS solver,
which MJX does not have; the port solves Humanoid with Newton (MJX's default), see the README.

What dm_control does that the quadruped port copies: an agent step sets the control and runs
4 physics steps of 5 ms, then (dm_control's "legacy step") recomputes positions and
velocities at the new state, so position and velocity sensors (gyro, velocimeter) and ``xmat``
read the new state while acceleration sensors (accelerometer, toe force and torque) keep the
values of the last substep's acceleration stage. Reset draws a uniformly random torso
orientation and raises the body from the floor in 1 cm steps until nothing touches.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

# dm_control imports a renderer at import (the quadruped port imports it); we never render,
# so none: an accelerator machine may lack the EGL library.
os.environ.setdefault("MUJOCO_GL", "disable")


@flax.struct.dataclass
class PortState:
    data: Any  # mjx.Data
    obs: jax.Array
    reward: jax.Array
    done: jax.Array  # float 1.0 when the task terminated (Gymnasium's ``terminated``)


@dataclasses.dataclass(frozen=True)
class GymnasiumTerms:
    """Gymnasium v5's default arguments for one task (its ``__init__`` keyword defaults)."""

    xml: str
    frame_skip: int
    forward_weight: float
    ctrl_weight: float
    reset_noise: float
    normal_qvel_noise: bool = False  # qvel noise s·N(0,1) rather than U(−s, s)
    healthy_reward: float = 0.0
    terminates: bool = False
    skip_qpos: int = 1  # leading qpos entries left out of the observation (x, or x and y)
    body_obs: bool = False  # Humanoid also observes cinert, cvel and qfrc_actuator
    contact_obs: bool = False  # Ant and Humanoid observe cfrc_ext of every body but the world
    clip_qvel: float | None = None  # Hopper and Walker2d clip velocities to ±10 in the obs
    healthy_z: tuple[float, float] = (-np.inf, np.inf)
    healthy_angle: tuple[float, float] = (-np.inf, np.inf)  # qpos[2] for the planar walkers
    healthy_state: tuple[float, float] | None = None  # Hopper: state_vector()[2:] bounds
    z_inclusive: bool = False  # Ant's z check is closed (``<=``), the others open
    position: str = "qpos0"  # what x velocity is measured on: qpos[0], torso xpos, or the CoM
    contact_weight: float = 0.0
    contact_force_range: tuple[float, float] | None = None  # Ant clips cfrc_ext before costs
    contact_cost_max: float = np.inf  # Humanoid clips the contact cost itself
    solver_override: str | None = None


def _derived(data, name: str):
    """A quantity MJX keeps on its implementation's Data (reading it off ``Data`` is deprecated)."""
    impl = getattr(data, "_impl", None)
    return getattr(impl, name) if impl is not None and hasattr(impl, name) else getattr(data, name)


GYMNASIUM: dict[str, GymnasiumTerms] = {
    "Hopper-v5": GymnasiumTerms(
        "hopper.xml", 4, 1.0, 1e-3, 5e-3, healthy_reward=1.0, terminates=True, clip_qvel=10.0,
        healthy_z=(0.7, np.inf), healthy_angle=(-0.2, 0.2), healthy_state=(-100.0, 100.0)),
    "Walker2d-v5": GymnasiumTerms(
        "walker2d_v5.xml", 4, 1.0, 1e-3, 5e-3, healthy_reward=1.0, terminates=True,
        clip_qvel=10.0, healthy_z=(0.8, 2.0), healthy_angle=(-1.0, 1.0)),
    "HalfCheetah-v5": GymnasiumTerms("half_cheetah.xml", 5, 1.0, 0.1, 0.1, normal_qvel_noise=True),
    "Ant-v5": GymnasiumTerms(
        "ant.xml", 5, 1.0, 0.5, 0.1, normal_qvel_noise=True, healthy_reward=1.0, terminates=True,
        skip_qpos=2, contact_obs=True, healthy_z=(0.2, 1.0), z_inclusive=True, position="torso",
        contact_weight=5e-4, contact_force_range=(-1.0, 1.0)),
    "Humanoid-v5": GymnasiumTerms(
        "humanoid.xml", 5, 1.25, 0.1, 1e-2, healthy_reward=5.0, terminates=True, skip_qpos=2,
        body_obs=True, contact_obs=True,
        healthy_z=(1.0, 2.0), position="com", contact_weight=5e-7, contact_cost_max=10.0,
        solver_override="newton"),
}


def gymnasium_model(name: str):
    """The CPU ``MjModel`` of a Gymnasium v5 task, from Gymnasium's own asset file."""
    import gymnasium
    import mujoco

    path = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets",
                        GYMNASIUM[name].xml)
    return mujoco.MjModel.from_xml_path(path)


class _Port:
    """What both kinds of port share: the model on MJX, actions mapped to ``ctrlrange``, and
    the state a CPU env's reset leaves at given ``qpos``/``qvel`` (``state_from``, jitted)."""

    def _set_model(self, model) -> None:
        from mujoco import mjx

        self.mj_model, self.model = model, mjx.put_model(model)
        self.init_qpos = jnp.asarray(model.qpos0)
        self.nq, self.nv, self.na, self.action_size = model.nq, model.nv, model.na, model.nu
        low, high = model.actuator_ctrlrange.T
        self.ctrl_low, self.ctrl_high = jnp.asarray(low), jnp.asarray(high)
        self.state_from = jax.jit(self._state_from)

    def ctrl(self, action):
        """[−1, 1] → the actuators' ``ctrlrange``, as the host backend maps actions."""
        return self.ctrl_low + 0.5 * (jnp.clip(action, -1.0, 1.0) + 1.0) * (self.ctrl_high - self.ctrl_low)

    def _forward(self, qpos, qvel, act=None):
        """``mj_forward`` at the given state (``act`` zero unless given)."""
        from mujoco import mjx

        qpos = jnp.asarray(qpos, jnp.float32)
        act = jnp.zeros(self.na) if act is None else jnp.asarray(act, jnp.float32)
        data = mjx.make_data(self.model).replace(qpos=qpos, qvel=jnp.asarray(qvel, jnp.float32), act=act)
        # MJX's kinematics writes normalised quaternions back into qpos; MuJoCo's does not, and
        # Gymnasium's first observation shows the noisy, unnormalised free-joint quaternion.
        return mjx.forward(self.model, data).replace(qpos=qpos)

    def _state_from(self, qpos, qvel, act=None) -> PortState:
        """The state the CPU env's reset leaves at ``qpos``/``qvel`` (Gymnasium's ``set_state``,
        dm_control's ``reset_context``): one ``mj_forward``, no reward, not done."""
        data = self._forward(qpos, qvel, act)
        zero = jnp.zeros(())
        return PortState(data, self.observation(data), zero, zero)


class GymnasiumPort(_Port):
    """One Gymnasium MuJoCo v5 task on MJX."""

    def __init__(self, name: str):
        import mujoco

        self.name, self.terms = name, GYMNASIUM[name]
        model = gymnasium_model(name)
        if self.terms.solver_override == "newton":
            model.opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
        self._set_model(model)
        self.dt = float(model.opt.timestep) * self.terms.frame_skip
        self.body_mass = jnp.asarray(model.body_mass)
        probe = jax.eval_shape(lambda: self.observation(self._forward(self.init_qpos, jnp.zeros(self.nv))))
        self.observation_size = int(probe.shape[0])

    # -- physics ---------------------------------------------------------------------------

    def _simulate(self, data, ctrl):
        from mujoco import mjx

        data = data.replace(ctrl=ctrl)
        data = jax.lax.fori_loop(0, self.terms.frame_skip, lambda _, d: mjx.step(self.model, d), data)
        if self.terms.contact_weight:  # Ant and Humanoid
            data = mjx.rne_postconstraint(self.model, data)  # cfrc_ext, as Gymnasium does
        return data

    # -- Gymnasium's terms -----------------------------------------------------------------
    def _xy(self, data):
        if self.terms.position == "torso":
            return data.xpos[1, :2]
        if self.terms.position == "com":
            return (self.body_mass @ data.xipos / jnp.sum(self.body_mass))[:2]
        return data.qpos[:1]

    def _contact_forces(self, data):
        lo_hi = self.terms.contact_force_range
        cfrc_ext = _derived(data, "cfrc_ext")
        return cfrc_ext if lo_hi is None else jnp.clip(cfrc_ext, *lo_hi)

    def observation(self, data):
        t = self.terms
        qvel = data.qvel if t.clip_qvel is None else jnp.clip(data.qvel, -t.clip_qvel, t.clip_qvel)
        parts = [data.qpos[t.skip_qpos:], qvel]
        if t.body_obs:
            cinert, cvel = _derived(data, "cinert"), _derived(data, "cvel")
            parts += [cinert[1:].ravel(), cvel[1:].ravel(), data.qfrc_actuator[6:]]
        if t.contact_obs:
            parts.append(self._contact_forces(data)[1:].ravel())
        return jnp.concatenate(parts)

    def healthy(self, data):
        t = self.terms
        if not t.terminates:
            return jnp.array(True)
        # A free-joint body (x and y left out of the obs) has its height at qpos[2]; the planar
        # walkers (rootx, rootz, rooty) at qpos[1], with the torso's pitch at qpos[2].
        z = data.qpos[2] if t.skip_qpos == 2 else data.qpos[1]
        if t.z_inclusive:  # Ant: a closed interval and a finite state
            ok = (t.healthy_z[0] <= z) & (z <= t.healthy_z[1])
            state = jnp.concatenate([data.qpos, data.qvel])
            return ok & jnp.all(jnp.isfinite(state))
        ok = (t.healthy_z[0] < z) & (z < t.healthy_z[1])
        if t.skip_qpos == 1:  # the planar walkers' pitch
            angle = data.qpos[2]
            ok &= (t.healthy_angle[0] < angle) & (angle < t.healthy_angle[1])
        if t.healthy_state is not None:
            state = jnp.concatenate([data.qpos, data.qvel])[2:]
            ok &= jnp.all((t.healthy_state[0] < state) & (state < t.healthy_state[1]))
        return ok

    def reward(self, before, after, ctrl):
        t = self.terms
        velocity = (self._xy(after)[0] - self._xy(before)[0]) / self.dt
        healthy = self.healthy(after)
        cost = t.ctrl_weight * jnp.sum(jnp.square(ctrl))
        if t.contact_weight:
            contact = t.contact_weight * jnp.sum(jnp.square(self._contact_forces(after)))
            cost += jnp.minimum(contact, t.contact_cost_max)
        return t.forward_weight * velocity + t.healthy_reward * healthy - cost, healthy

    # -- the env ---------------------------------------------------------------------------
    def reset(self, key) -> PortState:
        return self._state_from(*self.reset_qpos_qvel(key))

    def reset_qpos_qvel(self, key):
        """Gymnasium's reset noise around the initial pose (apart from ``reset`` so that its
        law can be checked without compiling MuJoCo's forward pass)."""
        k_pos, k_vel = jax.random.split(key)
        s = self.terms.reset_noise
        qpos = self.init_qpos + jax.random.uniform(k_pos, (self.nq,), minval=-s, maxval=s)
        if self.terms.normal_qvel_noise:
            qvel = s * jax.random.normal(k_vel, (self.nv,))
        else:
            qvel = jax.random.uniform(k_vel, (self.nv,), minval=-s, maxval=s)
        return qpos, qvel

    def step(self, state: PortState, action) -> PortState:
        ctrl = self.ctrl(action)
        data = self._simulate(state.data, ctrl)
        reward, healthy = self.reward(state.data, data, ctrl)
        done = jnp.where(self.terms.terminates & ~healthy, 1.0, 0.0)
        return PortState(data, self.observation(data), reward, done)


def linear_tolerance(x, lower, margin, value_at_margin):
    """dm_control's ``rewards.tolerance(x, bounds=(lower, inf), margin, sigmoid='linear',
    value_at_margin)``: 1 at or above ``lower``, falling linearly below it, 0 beyond."""
    scaled = (lower - x) / margin * (1.0 - value_at_margin)
    return jnp.where(x >= lower, 1.0, jnp.where(jnp.abs(scaled) < 1.0, 1.0 - scaled, 0.0))


QUADRUPED_SPEED = {"quadruped-walk": 0.5, "quadruped-run": 5.0}


class QuadrupedPort(_Port):
    """dm_control's quadruped-walk / quadruped-run (the ``Move`` task) on MJX."""

    SUBSTEPS = 4  # control timestep 0.02 s over the model's 0.005 s
    TIME_LIMIT_S = 20.0

    def __init__(self, name: str):
        import mujoco
        from dm_control.suite import common, quadruped

        self.name, self.speed = name, QUADRUPED_SPEED[name]
        # The suite's own model for Move: floor sized to the distance a run can cover.
        xml = quadruped.make_model(floor_size=self.TIME_LIMIT_S * self.speed)
        model = mujoco.MjModel.from_xml_string(xml, common.ASSETS)
        self._set_model(model)
        hinge = np.nonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)[0]
        self.hinge_qpos, self.hinge_qvel = model.jnt_qposadr[hinge], model.jnt_dofadr[hinge]
        self.torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
        self.root_qpos = model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "root")]

        def rows(*types):  # sensordata rows of the sensors of these types, in model order
            ids = [i for i in range(model.nsensor) if int(model.sensor_type[i]) in {int(t) for t in types}]
            return np.concatenate([np.arange(model.sensor_adr[i], model.sensor_adr[i] + model.sensor_dim[i])
                                   for i in ids])

        S = mujoco.mjtSensor
        self.velocimeter = rows(S.mjSENS_VELOCIMETER)
        self.imu = rows(S.mjSENS_GYRO, S.mjSENS_ACCELEROMETER)
        self.force_torque = rows(S.mjSENS_FORCE, S.mjSENS_TORQUE)
        stage = model.sensor_needstage[np.repeat(np.arange(model.nsensor), model.sensor_dim)]
        self.acc_stage = jnp.asarray(stage == int(mujoco.mjtStage.mjSTAGE_ACC))
        self.floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.observation_size = len(self.hinge_qpos) * 2 + model.na + 3 + 1 + len(self.imu) + len(self.force_torque)

    def observation(self, data):
        """The suite's observation dict flattened in its order: egocentric state, torso
        velocity, torso upright, IMU, arcsinh of the toe force/torque sensors."""
        return jnp.concatenate([
            data.qpos[self.hinge_qpos], data.qvel[self.hinge_qvel], data.act,
            data.sensordata[self.velocimeter], data.xmat[self.torso, 2, 2][None],
            data.sensordata[self.imu], jnp.arcsinh(data.sensordata[self.force_torque]),
        ])

    def reward(self, data):
        upright = linear_tolerance(data.xmat[self.torso, 2, 2], 1.0, 2.0, 0.0)
        move = linear_tolerance(data.sensordata[self.velocimeter][0], self.speed, self.speed, 0.5)
        return upright * move

    def _position_velocity_stage(self, data):
        """dm_control's ``mj_step1`` after a step: positions, velocities and their sensors
        at the new state; acceleration-stage sensors keep the last substep's values."""
        from mujoco import mjx

        fresh = mjx.sensor_vel(self.model, mjx.fwd_velocity(self.model, mjx.sensor_pos(
            self.model, mjx.fwd_position(self.model, data))))
        return fresh.replace(sensordata=jnp.where(self.acc_stage, data.sensordata, fresh.sensordata))

    def _lowest_free_height(self, orientation):
        """dm_control's search: the first height, from 0 up in 1 cm steps, at which no geom
        touches another. Raising the body by z adds z to the distance of every geom to the
        (horizontal) floor and leaves the others alone (no pair touches at qpos0, or the
        search would never end), so one collision pass at z = 0 gives the answer: the
        smallest k with every floor distance at height 0.01·k at least its contact margin.
        A loop of collision passes would cost ~90 here, paid by every step on which some
        env of the batch resets."""
        from mujoco import mjx

        qpos = self.init_qpos.at[self.root_qpos + 2].set(0.0).at[self.root_qpos + 3:self.root_qpos + 7].set(orientation)
        contact = _derived(mjx.fwd_position(self.model, mjx.make_data(self.model).replace(qpos=qpos)), "contact")
        with_floor = jnp.any(contact.geom == self.floor, axis=1)
        gap = jnp.min(jnp.where(with_floor, contact.dist - contact.includemargin, jnp.inf))
        return 0.01 * jnp.maximum(jnp.ceil(-gap / 0.01 - 1e-4), 0.0)

    def reset(self, key) -> PortState:
        orientation = jax.random.normal(key, (4,))
        orientation = orientation / jnp.linalg.norm(orientation)
        qpos = self.init_qpos.at[self.root_qpos + 3:self.root_qpos + 7].set(orientation)
        qpos = qpos.at[self.root_qpos + 2].set(self._lowest_free_height(orientation))
        return self._state_from(qpos, jnp.zeros(self.nv))

    def step(self, state: PortState, action) -> PortState:
        from mujoco import mjx

        data = state.data.replace(ctrl=self.ctrl(action))
        data = jax.lax.fori_loop(0, self.SUBSTEPS, lambda _, d: mjx.step(self.model, d), data)
        data = self._position_velocity_stage(data)
        return PortState(data, self.observation(data), self.reward(data), jnp.zeros(()))


PORTS = {**{name: GymnasiumPort for name in GYMNASIUM}, **{name: QuadrupedPort for name in QUADRUPED_SPEED}}


@functools.cache
def load(name: str):
    """The MJX port of a host task by its name (one instance per process)."""
    if name not in PORTS:
        raise ValueError(f"env {name!r} has no MJX port; ported: {', '.join(PORTS)}")
    return PORTS[name](name)
