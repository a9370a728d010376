"""A study as cells: each cell is one task × algorithm × regime × S vmapped seeds × a step
budget, sized to finish (install, compile, train, evaluate) inside one bounded call.

    python -m dea_mjx.study STUDY --list                  # each cell's state
    python -m dea_mjx.study STUDY --next --budget 540     # the first unfinished cell that fits
    python -m dea_mjx.study STUDY --all --budget 540      # cells one after another while they fit

(``tools/study.py`` is the same command.)

``STUDY`` is ``configs/study/<STUDY>.yaml`` (or a path): a list of cells with ``task``,
``algo`` (``dea``, ``redq``, ``sac`` or ``brax-sac``, the peer), ``regime``, ``seeds``, ``steps``,
optional ``name`` (default: the algo), ``seed`` (the first seed's number, default 0), ``extra``
keys and ``cost_s`` (an estimate of the whole cell's seconds; the last attempt's wall time
replaces it). A cell runs into
``<out>/<task>/<name>.running`` under a deadline; when it finishes it becomes
``<out>/<task>/<name>/`` with a ``cell.json`` (command, card, wall time), when it is cut short
it becomes ``<name>.partial/`` (its metrics kept, marked partial, never read as a result)
and is redone by the next call, or, where the cell checkpoints (``checkpoint_every`` in its
``extra``) and the attempt left a checkpoint, continued from it. An attempt whose study was
killed outright (no cut, no record) is settled as the cell's partial by the next study
command, or as finished where its run went on to its end; one whose study still runs is left
alone (``recover``, ``busy``). The peer's seeds
run one after another and each is a whole run, so a cut peer cell keeps the seeds it finished
and the next call trains only the rest (its ``cell.json`` then lists every call). ``--tar
FILE`` packs the study's cells into FILE after every cell, so a call that is cut still hands
back what it finished. A SIGTERM (what ``timeout`` and most schedulers send first) cuts the
running cell as its deadline would: it is kept as partial and packed, and the study exits
with 143.

``--import SRC`` brings cells run elsewhere into the study's results: SRC is another results root
(``--out`` of a run on another machine) or a call's ``--tar``. A finished cell replaces a
partial one, a partial one is taken only where none is finished and it got further, a finished
cell here is never replaced, and each imported run's files are pointed at the folder it now
lies in.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tarfile
import tempfile
import threading
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
EVALS = 6  # evaluations per cell, the last at the end (the peer's num_evals adds one at step 0)
STOP = threading.Event()  # set by a SIGTERM: cut the running cell, keep it, run no more


def study_file(name: str) -> Path:
    path = Path(name) if name.endswith(".yaml") else ROOT / "configs" / "study" / f"{name}.yaml"
    if not path.exists():
        choices = sorted(p.stem for p in (ROOT / "configs" / "study").glob("*.yaml"))
        raise SystemExit(f"error: no study {name!r}; choose one of: {', '.join(choices)}")
    return path


def sized_for(name: str) -> str:
    """The device a study's cells and their ``cost_s`` are sized for: ``gpu`` or ``any``."""
    return str(yaml.safe_load(study_file(name).read_text()).get("device", "any"))


def load_study(name: str) -> tuple[str, list[dict]]:
    path = study_file(name)
    data = yaml.safe_load(path.read_text())
    cells = [dict(c, name=c.get("name", c["algo"])) for c in data["cells"]]
    for cell in cells:
        for field in ("task", "algo", "seeds", "steps"):
            if field not in cell:
                raise SystemExit(f"error: a cell of {path.name} has no {field!r}: {cell}")
    return data.get("name", path.stem), cells


def cell_dir(out: Path, cell: dict, suffix: str = "") -> Path:
    return out / cell["task"] / (cell["name"] + suffix)


def state(out: Path, cell: dict) -> str:
    if (cell_dir(out, cell) / "cell.json").exists():
        return "done"
    if cell_dir(out, cell, ".partial").exists():
        return "partial"
    return "todo"


def estimate(out: Path, cell: dict) -> float:
    """Seconds the whole cell needs: the last attempt's (a cut one scaled up by the share it
    did), else the study's own estimate. An attempt of the cell as it was before its keys
    changed (a setting that makes it faster, say) says nothing of it now: the estimate then."""
    for suffix in ("", ".partial"):
        path = cell_dir(out, cell, suffix) / "cell.json"
        if path.exists():
            last = json.loads(path.read_text())
            if same_cell(last.get("cell", cell), cell):
                return last["wall_s"] / max(last.get("fraction", 1.0), 0.05)
    return float(cell.get("cost_s", 0))


def same_cell(a: dict, b: dict) -> bool:
    """Whether two cell entries run the same command (their cost estimates aside)."""
    return {k: v for k, v in a.items() if k != "cost_s"} == {k: v for k, v in b.items() if k != "cost_s"}


def needs(out: Path, cell: dict) -> float:
    """Seconds a call must have for the cell to be worth starting: all of it, except for the
    peer, whose seeds run one after another and each finished one is kept (``carry_seeds``):
    one seed's share then makes progress; and a cut attempt continued from its checkpoint here
    (``resumable``), for which one checkpoint interval's share makes progress. A first attempt
    needs all of it: where it runs (a device call) its checkpoints may not outlive the call."""
    if cell["algo"] == "brax-sac":
        return estimate(out, cell) / int(cell["seeds"])
    if not resumable(out, cell):
        return estimate(out, cell)
    steps = int(cell["steps"])
    left = steps - checkpointed(cell_dir(out, cell, ".partial"))
    return estimate(out, cell) * min(checkpoint_every(cell) or left, left) / steps


def extra_keys(cell: dict) -> dict[str, str]:
    """The cell's own ``key=value`` settings of our runs (the peer's ``extra`` is a mapping)."""
    return dict(item.partition("=")[::2] for item in cell.get("extra") or [])


def checkpoint_every(cell: dict) -> int:
    """The cell's ``checkpoint_every`` (env steps per seed; 0 when it does not checkpoint)."""
    return int(extra_keys(cell).get("checkpoint_every", 0))


def metrics_files(run_dir: Path) -> list[Path]:
    """A run's metrics: ours in one file, the peer's one per seed."""
    return [*run_dir.glob("metrics.jsonl"), *run_dir.glob("seed_*/metrics.jsonl")]


def checkpointed(run_dir: Path) -> int:
    """Env steps per seed of a run's latest checkpoint (0 without one)."""
    return max((int(p.name) for p in (run_dir / "checkpoints").glob("*") if p.name.isdigit()), default=0)


def resumable(out: Path, cell: dict) -> bool:
    """Whether the cell's cut attempt left a checkpoint of the same cell (a cell with
    ``checkpoint_every`` among its keys writes one at its log points): the next attempt then
    continues from it, which computes what an uncut run does (a resume is exact), instead of
    starting over. The checkpoints stay in the attempt's own results root: ``--tar`` and
    ``--import`` carry light files only, so a cell resumes where it ran."""
    partial = cell_dir(out, cell, ".partial")
    if cell["algo"] == "brax-sac" or not (partial / "cell.json").exists() or not checkpointed(partial):
        return False
    return same_cell(json.loads((partial / "cell.json").read_text()).get("cell", cell), cell)


def calls(record: dict) -> list[dict]:
    """The calls an attempt's record took: its ``calls`` list, or the one call it was."""
    return record.get("calls", [{k: record.get(k) for k in ("card", "wall_s", "exit_code", "date")}])


def carry_seeds(out: Path, cell: dict, running: Path) -> list[dict]:
    """The peer's seeds that a cut attempt finished, copied into the new attempt (the peer
    skips a seed with a summary): each is a whole run of its own, so nothing partial is mixed
    in. Returns the earlier attempts' records."""
    partial = cell_dir(out, cell, ".partial")
    if cell["algo"] != "brax-sac" or not (partial / "cell.json").exists():
        return []
    for seed in sorted(partial.glob("seed_*")):
        if (seed / "summary.json").exists():
            shutil.copytree(seed, running / seed.name)
    return calls(json.loads((partial / "cell.json").read_text()))


def resume_from(out: Path, cell: dict, running: Path) -> list[dict]:
    """A resumable cell's cut attempt copied into the new attempt's folder, which goes on from
    its checkpoint. The partial stays until the new attempt ends, so a study killed outright
    loses nothing. Returns the earlier attempts' records, each with the env steps it left."""
    partial = cell_dir(out, cell, ".partial")
    shutil.copytree(partial, running)
    (running / "cell.json").unlink()
    record = json.loads((partial / "cell.json").read_text())
    earlier = calls(record)
    earlier[-1].setdefault("checkpoint_env_steps", checkpointed(partial))
    return earlier


def command(cell: dict, run_dir: Path) -> list[str]:
    steps, seeds = int(cell["steps"]), int(cell["seeds"])
    # ``eval_episodes``: episodes per evaluation on either side (10 unless a cell says; the
    # peer's own evaluation and its final one on our episodes alike).
    episodes = int(cell.get("eval_episodes", 10))
    if cell["algo"] == "brax-sac":
        sets = [f"{k}={json.dumps(v)}" for k, v in (cell.get("extra") or {}).items()]
        return [sys.executable, "-m", "dea_mjx.peer", "--env", cell["task"],  # run from ROOT
                "--seeds", str(seeds), "--steps", str(steps), "--num-evals", str(EVALS + 1),
                "--eval-episodes", str(episodes),
                *(["--seed", str(cell["seed"])] if "seed" in cell else []),
                "--out", str(run_dir), *(["--set", *sets] if sets else [])]
    keys = {"env": cell["task"], "algo": cell["algo"], "regime": cell.get("regime", ""),
            # Rounded up: rounded down, the sixth fell a few steps before the end and the end
            # was evaluated again (100k steps: at 99,996 and at 100,000), a seventh evaluation.
            "total_steps": steps, "seeds": seeds, "eval_every": -(-steps // EVALS),
            "log_every": -(-steps // (2 * EVALS)), "eval_episodes": episodes, "keep": 1,
            **({"seed": cell["seed"]} if "seed" in cell else {})}
    keys |= extra_keys(cell)  # the cell's own keys replace the study's defaults
    return [sys.executable, "-m", "dea_mjx.run", *(f"{k}={v}" for k, v in keys.items()),
            f"out_dir={run_dir}"]


def reached(run_dir: Path, cell: dict) -> float:
    """The share of the cell's steps its metrics reached (0 when none were written)."""
    files = metrics_files(run_dir)
    steps = []
    for path in files:
        lines = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
        steps.append(lines[-1]["env_steps"] if lines else 0)
    if not steps:
        return 0.0
    per_seed = sum(steps) / int(cell["seeds"]) if cell["algo"] == "brax-sac" else min(steps)
    return min(per_seed / int(cell["steps"]), 1.0)


def card() -> str:
    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"],
                             capture_output=True, text=True, timeout=20)
        return out.stdout.strip().splitlines()[0] if out.returncode == 0 and out.stdout.strip() else "cpu"
    except (OSError, subprocess.TimeoutExpired):
        return "cpu"


def run_cell(out: Path, cell: dict, deadline: float) -> str:
    """Runs one cell until it finishes or the deadline; returns its new state."""
    running = cell_dir(out, cell, ".running")
    shutil.rmtree(running, ignore_errors=True)
    resume = resumable(out, cell)
    if resume:
        earlier = resume_from(out, cell, running)
    else:
        running.mkdir(parents=True)
        earlier = carry_seeds(out, cell, running)
    launch = command(cell, running) + (["resume=true"] if resume else [])
    print(f"study: {cell['task']}/{cell['name']} ({deadline - time.time():.0f} s left): {' '.join(launch[1:])}",
          flush=True)
    # Who runs the attempt, written first: a study killed outright (its machine or session
    # gone) leaves this behind, and the next study settles the attempt from it (``recover``).
    attempt = {"started": time.time(), "card": card(), "date": time.strftime("%Y-%m-%d"),
               "host": socket.gethostname(), "earlier": earlier}
    (running / "attempt.json").write_text(json.dumps(attempt) + "\n")
    proc = subprocess.Popen(launch, cwd=ROOT, start_new_session=True)
    (running / "attempt.json").write_text(json.dumps(attempt | {"run_pid": proc.pid}) + "\n")
    done = threading.Event()
    threading.Thread(target=heartbeat, args=(running / "attempt.json", done), daemon=True).start()
    try:
        code = wait_until(proc, max(deadline, attempt["started"] + 1))
    finally:
        done.set()
    if code is None:  # cut: the metrics on disk are kept, marked partial
        os.killpg(proc.pid, signal.SIGKILL)
        code = proc.wait()
    return settle(out, cell, code, time.time())


BEAT_S = 10.0  # a running study touches its attempt's record this often; silent for 6x: gone


def heartbeat(path: Path, done: threading.Event) -> None:
    """Touches the attempt's record while its study waits on it: the sign that it still runs."""
    while not done.wait(BEAT_S):
        try:
            os.utime(path)
        except OSError:
            return


def settle(out: Path, cell: dict, code: int | None, ended: float) -> str:
    """The attempt in ``<name>.running`` recorded (``cell.json``) and moved: to the cell's own
    folder when it finished, else to ``<name>.partial``. Returns its state."""
    running = cell_dir(out, cell, ".running")
    attempt = json.loads((running / "attempt.json").read_text())
    (running / "attempt.json").unlink()
    wall, earlier = ended - attempt["started"], attempt["earlier"]
    cmd = command(cell, running)  # the cell's command (a resume's ``resume=true`` aside)
    # Our run writes its summary last, on a clean end only; so an attempt ``recover`` settles
    # (exit code unknown) whose run went on to its end after the study went away is finished.
    finished = code in (0, None) and (running / "summary.json").exists() or (
        cell["algo"] == "brax-sac" and code == 0)
    this = {"card": attempt["card"], "wall_s": round(wall, 1), "exit_code": code, "date": attempt["date"]}
    record = {"cell": cell, "command": " ".join(cmd[1:]).replace(str(running), "<cell>"), **this,
              "fraction": 1.0 if finished else reached(running, cell),
              "state": "done" if finished else "partial"}
    if earlier:  # a cell over several calls (the peer's, a resumed one): its wall time is theirs together
        record |= {"calls": [*earlier, this], "wall_s": round(sum(c["wall_s"] for c in [*earlier, this]), 1)}
    (running / "cell.json").write_text(json.dumps(record, indent=1) + "\n")
    if finished:  # the record is config, metrics, summary: heavy outputs go
        for heavy in ("checkpoints", "tb"):
            shutil.rmtree(running / heavy, ignore_errors=True)
        for heavy in ("params.msgpack", "policy.msgpack"):
            (running / heavy).unlink(missing_ok=True)
    target = cell_dir(out, cell, "" if finished else ".partial")
    shutil.rmtree(target, ignore_errors=True)
    running.rename(target)
    repoint(target, running)
    if finished:
        shutil.rmtree(cell_dir(out, cell, ".partial"), ignore_errors=True)
    print(f"study: {cell['task']}/{cell['name']} {record['state']} in {wall:.0f} s "
          f"({record['fraction']:.0%} of its steps)", flush=True)
    return record["state"]


def recover(out: Path, cell: dict) -> bool:
    """An attempt whose study was killed outright (no cut, no record: the process, its machine
    or its session went away) settled as a cut one, so its metrics and checkpoint are kept as
    the cell's partial; its wall time runs to its last metrics row and its exit code is null.
    A run the killed study left going on this host is cut first, as its deadline would have;
    one that went on to its end (its summary written) is settled as finished. An attempt
    whose study still runs is left alone. Returns whether it settled one."""
    running = cell_dir(out, cell, ".running")
    path = running / "attempt.json"
    if not path.exists() or busy(out, cell):
        return False
    attempt = json.loads(path.read_text())
    if attempt.get("host") == socket.gethostname() and is_run(attempt.get("run_pid")):
        os.killpg(attempt["run_pid"], signal.SIGKILL)
    last = [*metrics_files(running), *running.glob("summary.json")]
    ended = max((p.stat().st_mtime for p in last), default=attempt["started"])
    print(f"study: {cell['task']}/{cell['name']}: settling the attempt a killed study left", flush=True)
    settle(out, cell, None, ended)
    return True


def busy(out: Path, cell: dict) -> bool:
    """Whether another study runs the cell's attempt now: it touched the attempt's record
    within the last six heartbeats (on any host that shares the folder)."""
    path = cell_dir(out, cell, ".running") / "attempt.json"
    return path.exists() and time.time() - path.stat().st_mtime < 6 * BEAT_S


def is_run(pid: int | None) -> bool:
    """Whether ``pid`` is a live training run (ours or the peer's), not a process that took its
    number since."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0") if pid else []
    except OSError:
        return False
    return any(a in (b"dea_mjx.run", b"dea_mjx.peer") for a in argv)


def wait_until(proc: subprocess.Popen, deadline: float) -> int | None:
    """The child's exit code, or None once the deadline passes or a stop is asked for first."""
    while not STOP.is_set() and time.time() < deadline:
        try:
            return proc.wait(timeout=min(1.0, max(deadline - time.time(), 0.01)))
        except subprocess.TimeoutExpired:
            pass
    return None


def repoint(run_dir: Path, ran_in: Path) -> None:
    """A run's own config and summary name the folder it ran in (``<cell>.running``): point
    them at the folder it now lies in, relative to the repository when inside it (as the
    committed results are read)."""
    here = run_dir.resolve()
    new = str(here.relative_to(ROOT)) if here.is_relative_to(ROOT) else str(run_dir)
    for path in [*run_dir.glob("*.json"), *run_dir.glob("*.yaml"),
                 *run_dir.glob("seed_*/*.json"), *run_dir.glob("seed_*/*.yaml")]:
        text = path.read_text()
        if str(ran_in) in text:
            path.write_text(text.replace(str(ran_in), new))


def pack(out: Path, tar_path: Path) -> None:
    """Every cell folder (finished and partial, light files only) into one tar, atomically."""
    tmp = tar_path.with_suffix(".tmp")
    with tarfile.open(tmp, "w:gz") as tar:
        for path in sorted(out.rglob("*")):
            if path.is_file() and ".running" not in str(path) and "checkpoints" not in path.parts:
                tar.add(path, arcname=str(path.relative_to(out.parent)))
    tmp.replace(tar_path)


def unpacked(src: Path, scratch: Path) -> Path:
    """The results root in SRC: the folder itself, or the one top folder of a ``--tar``."""
    if src.is_dir():
        return src
    if not (src.is_file() and tarfile.is_tarfile(src)):
        raise SystemExit(f"error: --import {src}: neither a results folder nor a tar of one")
    with tarfile.open(src) as tar:
        tar.extractall(scratch, filter="data")
    tops = [p for p in scratch.iterdir() if p.is_dir()]
    return tops[0] if len(tops) == 1 else scratch


def ran_in(run: Path) -> str | None:
    """The folder a run was written in, as its config names it (the peer's name none)."""
    config = run / "config.yaml"
    if config.exists():
        return (yaml.safe_load(config.read_text()) or {}).get("out_dir")
    return None


def fraction(cell_folder: Path) -> float:
    """The share of its steps a cell's attempt reached, as its record says (0 without one)."""
    path = cell_folder / "cell.json"
    return json.loads(path.read_text()).get("fraction", 0.0) if path.exists() else 0.0


def import_cells(out: Path, cells: list[dict], src: Path) -> int:
    """The study's cells found in SRC, copied into OUT where they add to what is there."""
    taken = kept = 0
    with tempfile.TemporaryDirectory() as scratch:
        root = unpacked(src, Path(scratch))
        for cell in cells:
            label = f"{cell['task']}/{cell['name']}"
            found = next((cell_dir(root, cell, s) for s in ("", ".partial")
                          if (cell_dir(root, cell, s) / "cell.json").exists()), None)
            if found is None:
                continue
            record = json.loads((found / "cell.json").read_text())
            here = state(out, cell)
            if here == "done":  # a tar brings back every cell its tree held
                kept += 1
                continue
            if not same_cell(record.get("cell", cell), cell):
                print(f"study: skip {label} from {src}: it ran as {record.get('cell')}, the study "
                      f"now says {cell}", flush=True)
                continue
            partial = found.name.endswith(".partial")
            further = fraction(found) > fraction(cell_dir(out, cell, ".partial"))
            if partial and here == "partial" and not further:
                print(f"study: skip {label} from {src}: the one here is as far or further, kept", flush=True)
                continue
            target = cell_dir(out, cell, ".partial" if partial else "")
            shutil.rmtree(target, ignore_errors=True)
            shutil.copytree(found, target, ignore=shutil.ignore_patterns("checkpoints", "tb", "*.msgpack"))
            old = ran_in(target)
            if old:
                repoint(target, Path(old))
            if not partial:
                shutil.rmtree(cell_dir(out, cell, ".partial"), ignore_errors=True)
            print(f"study: imported {label} ({record.get('state')}, {record.get('card')}, "
                  f"{record.get('wall_s')} s) from {src}", flush=True)
            taken += 1
    if kept:
        print(f"study: {kept} cell(s) in {src} already done here, kept as they are", flush=True)
    return taken


def pick(cells: list[dict], labels: list[str]) -> list[dict]:
    """The cells ``--only`` names, in the order it names them: a call's budget goes to the
    first-named first (the study file's order puts a peer's long cell before ours)."""
    by_label = {f"{c['task']}/{c['name']}": c for c in cells}
    unknown = [label for label in labels if label not in by_label]
    if unknown:
        raise SystemExit(f"study: --only names {', '.join(unknown)}, not cells of this study "
                         f"(its cells: {', '.join(by_label)})")
    return [by_label[label] for label in dict.fromkeys(labels)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("study")
    parser.add_argument("--list", action="store_true")
    parser.add_argument("--next", action="store_true", help="run the first unfinished cell that fits")
    parser.add_argument("--all", action="store_true", help="run cells while the budget lasts")
    parser.add_argument("--budget", type=float, default=540.0, help="seconds this call may take")
    parser.add_argument("--out", type=Path, help="results root (default docs/results/<study>)")
    parser.add_argument("--only", default="", help="comma list of task/name cells to consider, run in this order")
    parser.add_argument("--tar", type=Path, help="pack the cells into this file after every cell")
    parser.add_argument("--import", dest="src", type=Path,
                        help="take the cells of another results root or a --tar into this study's")
    parser.add_argument("--on-cpu", action="store_true",
                        help="run the cells of a study sized for a GPU on a machine without one")
    args = parser.parse_args(argv)
    name, cells = load_study(args.study)
    out = args.out or ROOT / "docs" / "results" / name
    if args.only:
        cells = pick(cells, args.only.split(","))
    for cell in cells:  # an attempt a killed study left is settled before anything reads the cells
        recover(out, cell)
    if args.src:
        print(f"study: {import_cells(out, cells, args.src)} cell(s) imported into {out}", flush=True)
    if args.list or args.src or not (args.next or args.all):
        for cell in cells:
            now = "running" if busy(out, cell) else state(out, cell)
            label = f"{cell['task']}/{cell['name']}"
            print(f"{now:8} {label:<34} seeds={cell['seeds']} "
                  f"steps={cell['steps']:,} ~{estimate(out, cell):.0f} s")
        return 0
    # A GPU study's cells on a CPU run for hours where their estimates say minutes.
    if sized_for(args.study) == "gpu" and card() == "cpu" and not args.on_cpu:
        raise SystemExit(f"error: study {name!r} is sized for a GPU (its cost_s are a GPU's) and "
                         "this machine has none; run it where one is, or pass --on-cpu")
    deadline = time.time() + args.budget
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: STOP.set())
    try:
        return run_cells(out, cells, deadline, args)
    finally:
        signal.signal(signal.SIGTERM, previous)
        STOP.clear()


def run_cells(out: Path, cells: list[dict], deadline: float, args) -> int:
    """The unfinished cells that fit, in order, until the budget or a stop; the exit code."""
    ran = 0
    for cell in cells:
        if STOP.is_set():
            break
        if state(out, cell) == "done":
            continue
        if busy(out, cell):
            print(f"study: skip {cell['task']}/{cell['name']}: another study runs it now", flush=True)
            continue
        left = deadline - time.time()
        if needs(out, cell) > left:
            print(f"study: skip {cell['task']}/{cell['name']}: needs ~{needs(out, cell):.0f} s, "
                  f"{left:.0f} s left", flush=True)
            continue
        run_cell(out, cell, deadline)
        ran += 1
        if args.tar:
            pack(out, args.tar)
        if args.next:
            break
    if STOP.is_set():
        if args.tar:
            pack(out, args.tar)
        print("study: stopped by SIGTERM; a cell it cut is kept as partial", flush=True)
        return 143
    if not ran:
        print("study: no unfinished cell fits the budget", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
