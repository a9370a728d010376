"""Host envs stepped in worker processes: the envs and results of ``HostVecEnv``, on more cores.

A host vector step is a Python loop over CPU MuJoCo envs. With one env per seed and ten seeds
that loop is short, but an evaluation steps seeds × episodes envs: 100 in the faithful
cheetah-run cell, where the evaluations were a large share of the cell's time.
``WorkerVecEnv`` splits the envs into contiguous shards, one ``HostVecEnv`` per worker
process, and steps the shards at once.

Each env keeps its own seed and its own worker for the whole run, so every observation, reward
and reset is the one the in-process loop gives: the number of workers changes the speed, never
a number a run records. A checkpoint holds the same env states either way, so a run may resume
with a different number of workers.

Workers are ``python -m envs.workers SOCKET_FD SHARED_FD`` processes, not ``multiprocessing`` ones: spawn would
import the parent's main module (the trainer and JAX) in every worker, and fork after JAX has
started its threads may deadlock. They ignore SIGINT and SIGTERM, so that a stopped run can
still read their envs into its last checkpoint, and they exit when their socket closes, so an
interrupted parent never leaves one behind.
"""

from __future__ import annotations

import mmap
import os
import pickle
import signal
import socket
import subprocess
import sys
import tempfile
import traceback
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np

from envs import quiet_compiler_notices
from envs.host import HostVecEnv
from envs.types import EnvStep

COMMANDS = ("reset", "get_state", "set_state")  # a step is the one-byte message STEP
STEP, DONE = b"s", b"k"


class EnvWorkerError(RuntimeError):
    """A worker's env raised, or the worker died: the message names the worker and the error."""


def _layout(num_envs: int, obs_size: int, action_size: int):
    """(name, shape, dtype, byte offset) of each shared array, and the bytes of them all."""
    fields = [("action", (num_envs, action_size), np.float64),
              ("obs", (num_envs, obs_size), np.float32), ("next_obs", (num_envs, obs_size), np.float32),
              ("reward", (num_envs,), np.float32), ("terminated", (num_envs,), np.bool_),
              ("truncated", (num_envs,), np.bool_)]
    layout, offset = [], 0
    for name, shape, dtype in fields:
        layout.append((name, shape, dtype, offset))
        offset += -(-int(np.prod(shape)) * np.dtype(dtype).itemsize // 8) * 8  # 8-byte aligned
    return layout, max(offset, 8)


def shared_nbytes(*sizes: int) -> int:
    return _layout(*sizes)[1]


def shared_arrays(buffer, *sizes: int) -> dict[str, np.ndarray]:
    """A vector step's arrays, every env's rows, laid out in ``buffer`` (parent and workers
    both call this on one shared mapping; ``sizes``: envs, obs size, action size). Pickling
    small arrays both ways cost more than stepping a few envs; a one-byte message per step
    over shared arrays does not."""
    return {name: np.ndarray(shape, dtype, buffer=buffer, offset=offset)
            for name, shape, dtype, offset in _layout(*sizes)[0]}


class _Worker:
    """One worker process and its end of the socket."""

    def __init__(self, index: int, task, seeds: list[int], lengths: dict, rows: slice, shared_fd: int,
                 num_envs: int):
        ours, theirs = socket.socketpair()
        root = str(Path(__file__).resolve().parent.parent)  # the worker imports envs from here
        env = os.environ | {"PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")])),
                            "JAX_PLATFORMS": "cpu"}  # a worker never runs JAX; it must not claim a GPU
        self.index = index
        self.process = subprocess.Popen(
            [sys.executable, "-m", "envs.workers", str(theirs.fileno()), str(shared_fd)],
            pass_fds=(theirs.fileno(), shared_fd), env=env)
        theirs.close()
        self.conn = Connection(ours.detach())
        self.conn.send_bytes(pickle.dumps((task, seeds, lengths, (rows.start, rows.stop), num_envs)))

    def _exited(self) -> EnvWorkerError:
        return EnvWorkerError(f"env worker {self.index} exited (code {self.process.poll()})")

    def send(self, command: str, *args) -> None:
        try:
            self.conn.send_bytes(STEP if command == "step" else pickle.dumps((command, args)))
        except OSError:
            raise self._exited() from None

    def receive(self):
        """The worker's answer; its error as an ``EnvWorkerError`` (returned, not raised, so
        that every worker's answer is read before one is raised)."""
        try:
            reply = self.conn.recv_bytes()
        except (EOFError, OSError):
            return self._exited()
        if reply == DONE:
            return None
        status, value = pickle.loads(reply)
        if status == "error":
            return EnvWorkerError(f"env worker {self.index} failed: {value.strip().splitlines()[-1]}\n{value}")
        return value

    def close(self) -> None:
        try:
            self.conn.send_bytes(pickle.dumps(("close", ())))
        except OSError:
            pass
        self.conn.close()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()


class WorkerVecEnv:
    """``HostVecEnv``'s interface over ``workers`` processes (at most one per env)."""

    def __init__(self, task, seeds: list[int], episode_length: int | None = None,
                 action_repeat: int | None = None, workers: int = 2):
        self.task, self.num_envs = task, len(seeds)
        self.episode_length = episode_length or task.episode_length
        self.action_repeat = action_repeat or task.action_repeat
        self.obs_size, self.action_size = task.obs_size, task.action_size
        bounds = np.linspace(0, self.num_envs, min(workers, self.num_envs) + 1).round().astype(int)
        self.slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]
        sizes = (self.num_envs, self.obs_size, self.action_size)
        # An unlinked file, mapped here and in every worker: nothing is left to clean up
        # (in memory where the system has a memory-backed folder for it).
        self._file = tempfile.TemporaryFile(dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
        nbytes = shared_nbytes(*sizes)
        self._file.truncate(nbytes)
        self._map = mmap.mmap(self._file.fileno(), nbytes)
        self._shared = shared_arrays(self._map, *sizes)
        lengths = {"episode_length": self.episode_length, "action_repeat": self.action_repeat}
        self._workers: list[_Worker] = []
        try:
            for i, rows in enumerate(self.slices):
                self._workers.append(_Worker(i, task, seeds[rows], lengths, rows, self._file.fileno(),
                                             self.num_envs))
            self._gather()  # each worker reports its envs built (or why not)
        except BaseException:
            self.close()
            raise

    def _gather(self, workers=None) -> list:
        """Every worker's answer, read in full (a worker's next answer is then its next
        command's) before the first error is raised."""
        answers = [w.receive() for w in (self._workers if workers is None else workers)]
        for answer in answers:
            if isinstance(answer, EnvWorkerError):
                raise answer
        return answers

    def _each(self, command: str, parts=None) -> list:
        """Sends ``command`` to every worker (with its part of ``parts``), then collects."""
        sent = []
        try:
            for i, w in enumerate(self._workers):
                w.send(command, *(() if parts is None else (parts[i],)))
                sent.append(w)
        except EnvWorkerError:
            self._gather(sent)  # those that got the command answer it first
            raise
        return self._gather()

    def reset(self, seeds=None) -> np.ndarray:
        parts = None if seeds is None else [np.asarray(seeds)[rows].tolist() for rows in self.slices]
        return np.concatenate(self._each("reset", parts))

    def step(self, action: np.ndarray) -> EnvStep:
        self._shared["action"][:] = action
        self._each("step")
        return EnvStep(*(self._shared[name].copy() for name in EnvStep._fields))

    def get_state(self) -> dict:
        """The same state as one ``HostVecEnv`` of every env holds (checkpoints do not depend
        on the number of workers)."""
        return HostVecEnv.merge_states(self._each("get_state"))

    def set_state(self, state: dict) -> None:
        self._each("set_state", HostVecEnv.split_state(state, self.slices))

    def close(self) -> None:
        for w in getattr(self, "_workers", []):
            w.close()
        self._workers = []

    def __del__(self):
        self.close()


def _answer(env, rows: dict, message: bytes) -> bytes | None:
    """A worker's reply to one message; None for close."""
    if message == STEP:
        step = env.step(rows["action"])
        for name in EnvStep._fields:
            rows[name][:] = getattr(step, name)
        return DONE
    command, args = pickle.loads(message)
    if command not in COMMANDS:  # close
        return None
    return pickle.dumps(("ok", getattr(env, command)(*args)))


def _serve(conn: Connection, shared_fd: int) -> None:
    """A worker's loop: build its shard's envs, then answer commands until told to close or
    until the parent is gone."""
    try:
        task, seeds, lengths, (first, last), num_envs = pickle.loads(conn.recv_bytes())
        sizes = (num_envs, task.obs_size, task.action_size)
        shared = shared_arrays(mmap.mmap(shared_fd, shared_nbytes(*sizes)), *sizes)
        rows = {name: array[first:last] for name, array in shared.items()}
        env, reply = HostVecEnv(task, seeds, **lengths), pickle.dumps(("ok", None))
    except Exception:  # noqa: BLE001 - the parent raises it, with this traceback
        env, reply = None, pickle.dumps(("error", traceback.format_exc()))
    while reply is not None:
        try:
            conn.send_bytes(reply)
            if env is None:
                return
            message = conn.recv_bytes()
        except (EOFError, OSError):  # the parent is gone
            return
        try:
            reply = _answer(env, rows, message)
        except Exception:  # noqa: BLE001 - the parent raises it, with this traceback
            reply = pickle.dumps(("error", traceback.format_exc()))


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when a worker stops
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    quiet_compiler_notices()
    _serve(Connection(int(sys.argv[1])), int(sys.argv[2]))
