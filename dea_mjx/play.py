"""Watch what a run trained: ``python -m dea_mjx.play RUN_DIR [--episodes K] [--seed-index I]
[--checkpoint STEP] [--out FILE] [--no-video]``.

Rolls the run's deterministic policy out on its own task and backend, on the very episodes of
its last evaluation (the same reset keys or seeds; ``--episodes`` other than the run's
``eval_episodes`` plays that many others), prints each episode's return beside what the run
logged, and writes a video of the first episode rendered by MuJoCo's own renderer, headless:
a GIF (``RUN_DIR/play.gif`` unless ``--out``), or an MP4 where ``--out`` ends in ``.mp4`` and
``imageio-ffmpeg`` is installed. The renderer is MuJoCo's EGL context (a GPU's, or Mesa's on a
CPU), else OSMesa; where neither opens, the returns are still printed and one line says what
is missing.

The policy itself, as a function, is ``dea_mjx.load_policy`` (``dea_mjx/runs.py``):

    from dea_mjx import load_policy
    policy = load_policy("runs/my-run")                  # the final policy, seed 0
    action = policy.act(obs)                              # deterministic: tanh(mean)
    action = policy.act(obs, jax.random.PRNGKey(0))       # a sample of the stochastic policy

``act`` normalises observations with the run's own running statistics (where it trained with
``normalize_obs``) and is jittable (``jax.jit(policy.act)``). The final policy comes from the
run's ``policy.msgpack`` (every seed's actor and observation statistics, written at its end);
``checkpoint=STEP`` restores a kept checkpoint instead. A run of an older version without
``policy.msgpack`` still loads where it did not normalise observations (its ``params.msgpack``
holds the actor); anything else that cannot load is one line (``RunError``).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

from dea_mjx.runs import RunError, load_policy

GL_BACKENDS = ("egl", "osmesa")
PROBE = "import mujoco; mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8).close()"


def pick_renderer() -> str | None:
    """A MuJoCo GL backend that opens a context here (``MUJOCO_GL`` if set, else the first of
    ``GL_BACKENDS`` that does), set in ``MUJOCO_GL`` for this process; None when none opens.
    Each is tried in a child process: MuJoCo binds its backend at import, once."""
    wanted = os.environ.get("MUJOCO_GL", "")
    for gl in ([wanted] if wanted and wanted != "disable" else GL_BACKENDS):
        env = {**os.environ, "MUJOCO_GL": gl, **({"PYOPENGL_PLATFORM": gl} if gl in GL_BACKENDS else {})}
        try:
            ok = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, timeout=60).returncode == 0
        except subprocess.TimeoutExpired:
            ok = False
        if ok:
            os.environ["MUJOCO_GL"] = gl
            if gl in GL_BACKENDS:
                os.environ["PYOPENGL_PLATFORM"] = gl
            return gl
    return None


def last_eval(run_dir: Path) -> tuple[int, list | float | None]:
    """(the env step of the run's last evaluation, what it logged there), from its metrics; the
    run's end where it logged none."""
    from dea_mjx.io import read_jsonl

    path = run_dir / "metrics.jsonl"
    rows = read_jsonl(path) if path.exists() else []
    evaluated = [r for r in rows if r.get("eval/return") is not None]
    if evaluated:
        return int(evaluated[-1]["env_steps"]), evaluated[-1]["eval/return"]
    return (int(rows[-1]["env_steps"]) if rows else 0), None


def play_mjx(policy, index: int, episodes: int):
    """(returns [episodes], qpos of episode 0 per step while it runs) on the mjx backend."""
    import jax

    from dea_mjx.drivers.common import eval_key
    from dea_mjx.drivers.mjx import episode_returns
    from envs import MjxVecEnv

    env = MjxVecEnv(policy.task, episodes, episode_length=policy.cfg.episode_length or None,
                    action_repeat=policy.cfg.action_repeat or None)
    key = eval_key(policy.cfg, index)[policy.seed_index]
    first = lambda env_state, alive: (positions(env_state.inner)[0], alive[0])  # noqa: E731  (episode 0)
    rollout = jax.jit(lambda k: episode_returns(env, lambda obs, t: policy.act(obs), k, observe=first))
    total, (qpos, running) = jax.device_get(rollout(key))
    model = upstream_model(env.env)
    return total, qpos[running], model, float(getattr(env.env, "dt", model.opt.timestep)) * env.action_repeat


def positions(inner):
    """The generalised positions of an upstream env state: Brax's pipeline state, or the
    MJX data of a Playground env or of our ports."""
    return inner.pipeline_state.qpos if hasattr(inner, "pipeline_state") else inner.data.qpos


def upstream_model(env):
    """The MuJoCo model (``MjModel``) an upstream mjx env steps."""
    return env.mj_model if hasattr(env, "mj_model") else env.sys.mj_model


def play_host(policy, index: int, episodes: int):
    """(returns [episodes], qpos of episode 0 per step while it runs) on the host backend."""
    import numpy as np

    from dea_mjx.drivers.host import episode_returns, episode_seeds, eval_seeds
    from envs import host_vec_env

    cfg, i = policy.cfg, policy.seed_index
    per_seed = cfg.eval_episodes
    seeds = eval_seeds(cfg)[i * per_seed:(i + 1) * per_seed]
    starts = episode_seeds(cfg, index)[i * per_seed:(i + 1) * per_seed]
    if episodes != per_seed:  # other episodes than the evaluation's: seeds of their own
        seeds = starts = [10**9 + 1000 * i + j for j in range(episodes)]
    env = host_vec_env(policy.task, seeds, episode_length=cfg.episode_length or None,
                       action_repeat=cfg.action_repeat or None)
    first = env.envs[0]
    model = first.env.unwrapped.model if hasattr(first.env, "unwrapped") else first.env.physics.model.ptr
    qpos = []

    def record(env, alive):
        if alive[0]:
            data = first.env.unwrapped.data if hasattr(first.env, "unwrapped") else first.env.physics.data
            qpos.append(np.array(data.qpos))

    greedy = lambda _, obs: np.asarray(policy.act(obs))  # noqa: E731
    total = episode_returns(env, greedy, None, 1, starts, on_step=record)
    if hasattr(first.env, "unwrapped"):  # Gymnasium: frame_skip physics steps per env step
        dt = float(model.opt.timestep) * first.env.unwrapped.frame_skip
    else:  # dm_control
        dt = float(first.env.control_timestep())
    return total, np.asarray(qpos), model, dt * env.action_repeat


def render(model, qpos, height: int = 240, width: int = 320, fps: float = 30.0, dt: float | None = None):
    """Frames of ``qpos`` [T, nq] through MuJoCo's renderer: the model's first camera, or one
    tracking its first body where it has none; about ``fps`` frames per simulated second."""
    import mujoco
    import numpy as np

    every = max(1, round(1.0 / (fps * dt))) if dt else 1
    data = mujoco.MjData(model)
    camera = 0
    if model.ncam == 0:
        camera = mujoco.MjvCamera()
        camera.type, camera.trackbodyid = mujoco.mjtCamera.mjCAMERA_TRACKING, 1
        camera.distance, camera.elevation, camera.azimuth = 3.0 * model.stat.extent, -20.0, 90.0
    frames = []
    with mujoco.Renderer(model, height, width) as renderer:
        for q in qpos[::every]:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera)
            frames.append(np.array(renderer.render()))
    return frames, (dt or 1.0 / fps) * every


def write_video(path: Path, frames, seconds_per_frame: float) -> None:
    """An MP4 (through imageio's ffmpeg plugin) or a looping GIF (through Pillow)."""
    if path.suffix.lower() == ".mp4":
        if importlib.util.find_spec("imageio_ffmpeg") is None:
            raise SystemExit("error: writing an MP4 needs imageio-ffmpeg (pip install imageio-ffmpeg); "
                             "or write a GIF (--out play.gif)")
        import imageio.v2 as imageio

        imageio.mimsave(path, frames, fps=1.0 / seconds_per_frame)
        return
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 * seconds_per_frame), loop=0)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--episodes", type=int, default=0, help="episodes to play (0 = the run's eval_episodes)")
    parser.add_argument("--seed-index", type=int, default=0, help="which of the run's seeds (0-based)")
    parser.add_argument("--checkpoint", type=int, help="a kept checkpoint's env steps (default: the final policy)")
    parser.add_argument("--out", type=Path, help="the video (default RUN_DIR/play.gif; .mp4 needs imageio-ffmpeg)")
    parser.add_argument("--no-video", action="store_true", help="print the returns only")
    args = parser.parse_args(argv)
    if args.episodes < 0:
        parser.error(f"--episodes must be 0 (the run's) or more, got {args.episodes}")
    gl = None if args.no_video else pick_renderer()  # before MuJoCo is imported (it binds its GL then)
    from envs import quiet_upstream

    quiet_upstream()
    try:
        policy = load_policy(args.run_dir, args.checkpoint, args.seed_index)
    except RunError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    episodes = args.episodes or policy.cfg.eval_episodes
    index, logged = last_eval(args.run_dir)
    play = play_mjx if policy.backend == "mjx" else play_host
    returns, qpos, model, dt = play(policy, index, episodes)
    print(f"{policy.task.name} ({policy.backend}), seed {policy.seed_index} of {policy.seeds}, {policy.source} "
          f"policy, {episodes} episodes of the evaluation at {index:,} env steps:")
    print("returns: " + ", ".join(f"{r:.1f}" for r in returns) + f"; mean {float(returns.mean()):.2f}")
    if logged is not None and policy.source == "final" and episodes == policy.cfg.eval_episodes:
        run_value = logged[policy.seed_index] if isinstance(logged, list) else logged
        print(f"the run's last evaluation of this seed logged {run_value:.2f}")
    summary = {"returns": [float(r) for r in returns], "mean": float(returns.mean()), "env_steps": index,
               "seed_index": policy.seed_index, "source": policy.source}
    if args.no_video:
        print(json.dumps(summary))
        return 0
    if gl is None:
        print(f"no video: MuJoCo opened no headless GL context here (tried {', '.join(GL_BACKENDS)}); "
              f"install an EGL or OSMesa library (Debian: libegl1 or libosmesa6) to render")
        print(json.dumps(summary))
        return 0
    out = args.out or args.run_dir / "play.gif"
    frames, seconds = render(model, qpos, dt=dt)
    write_video(out, frames, seconds)
    print(f"video: {out} ({len(frames)} frames, {gl} renderer)")
    print(json.dumps(summary | {"video": str(out)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
