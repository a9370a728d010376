"""dea_mjx.study: cells run in order under one budget; a finished cell is kept with its record,
a cell cut short is kept apart as partial (never read as a result) and redone next time, or
continued from its checkpoint where the cell writes them."""

import json
import os
import shutil
import signal
import tarfile
import threading
import time

import pytest

from dea_mjx import study

SMALL = ["parallel_envs=2", "warmup_steps=32", "batch_size=16", "hidden_sizes=[16]",
         "episode_length=20", "eval_episodes=1", "progress=false"]


@pytest.mark.slow
def test_cells_finish_or_are_kept_partial_and_redone(tmp_path):
    spec = tmp_path / "tiny.yaml"
    spec.write_text(json.dumps({"name": "tiny", "cells": [  # JSON is YAML
        {"task": "cartpole-balance", "algo": "dea", "seeds": 1, "steps": 96, "cost_s": 1, "extra": SMALL},
        {"task": "cartpole-balance", "algo": "sac", "seeds": 1, "steps": 10**8, "cost_s": 1, "extra": SMALL},
        {"task": "cartpole-balance", "algo": "redq", "seeds": 1, "steps": 96, "cost_s": 10**6, "extra": SMALL},
    ]}))
    out, tar = tmp_path / "results", tmp_path / "cells.tgz"
    assert study.main([str(spec), "--all", "--budget", "150", "--out", str(out), "--tar", str(tar)]) == 0
    cells = study.load_study(str(spec))[1]
    assert [study.state(out, c) for c in cells] == ["done", "partial", "todo"]  # redq: over budget
    done = json.loads((out / "cartpole-balance/dea/cell.json").read_text())
    assert done["state"] == "done" and done["fraction"] == 1.0 and done["card"] and done["wall_s"] > 0
    assert "<cell>" in done["command"] and (out / "cartpole-balance/dea/summary.json").exists()
    assert not (out / "cartpole-balance/dea/checkpoints").exists()  # heavy outputs dropped
    for name in ("summary.json", "config.yaml"):  # they name where the run lies now
        text = (out / "cartpole-balance/dea" / name).read_text()
        assert ".running" not in text and str(out / "cartpole-balance/dea") in text
    cut = json.loads((out / "cartpole-balance/sac.partial/cell.json").read_text())
    assert cut["state"] == "partial" and cut["fraction"] < 1.0
    assert study.estimate(out, cells[1]) > 150  # the next call knows it does not fit
    names = tarfile.open(tar).getnames()
    assert "results/cartpole-balance/dea/metrics.jsonl" in names
    assert "results/cartpole-balance/sac.partial/cell.json" in names


@pytest.mark.slow
def test_a_cut_cell_that_checkpoints_resumes_to_the_uncut_result(tmp_path, monkeypatch):
    """A cell with ``checkpoint_every`` cut mid-run goes on from its checkpoint next time, and
    ends with the metrics of the same cell run uncut (a resume is exact)."""
    spec = tmp_path / "ckpt.yaml"
    spec.write_text(json.dumps({"name": "ckpt", "cells": [
        {"task": "cartpole-balance", "algo": "dea", "seeds": 1, "steps": 1920, "cost_s": 1,
         "extra": [*SMALL, "checkpoint_every=160"]}]}))
    cell = study.load_study(str(spec))[1][0]
    straight, out = tmp_path / "straight", tmp_path / "results"
    assert study.main([str(spec), "--next", "--budget", "600", "--out", str(straight)]) == 0
    running = study.cell_dir(out, cell, ".running")
    wait_until = study.wait_until

    def cut_after_a_checkpoint(proc, deadline):  # the deadline, as soon as one is on disk
        while proc.poll() is None and not study.checkpointed(running):
            time.sleep(0.01)
        return None if proc.poll() is None else proc.returncode

    monkeypatch.setattr(study, "wait_until", cut_after_a_checkpoint)
    assert study.main([str(spec), "--next", "--budget", "600", "--out", str(out)]) == 0
    partial = study.cell_dir(out, cell, ".partial")
    assert study.state(out, cell) == "partial" and study.resumable(out, cell)
    assert study.needs(out, cell) < study.estimate(out, cell)  # only the share after the checkpoint
    monkeypatch.setattr(study, "wait_until", wait_until)
    assert study.main([str(spec), "--next", "--budget", "600", "--out", str(out)]) == 0
    assert study.state(out, cell) == "done" and not partial.exists()
    done = study.cell_dir(out, cell)
    rows = lambda run: [{k: v for k, v in json.loads(line).items() if not k.startswith("time/")}
                        for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert rows(done) == rows(study.cell_dir(straight, cell))
    record = json.loads((done / "cell.json").read_text())
    first, second = record["calls"]
    assert first["checkpoint_env_steps"] >= 160 and first["exit_code"] == -signal.SIGKILL
    assert second["exit_code"] == 0 and "resume=true" not in record["command"]
    assert record["wall_s"] == pytest.approx(first["wall_s"] + second["wall_s"], abs=0.2)
    assert not (done / "checkpoints").exists() and ".running" not in (done / "config.yaml").read_text()


def left_by_a_killed_study(tmp_path, env_steps: int, started: float, run_pid=None, earlier=()):
    """A 100-step cell's ``<name>.running`` as a study killed outright leaves it: metrics and a
    checkpoint at ``env_steps``, the attempt's record and no ``cell.json``. Returns the study
    module, the spec, the cell, the results root and the attempt's folder."""
    import socket
    spec = tmp_path / "s.yaml"
    spec.write_text(json.dumps({"name": "s", "cells": [
        {"task": "cartpole-balance", "algo": "dea", "seeds": 1, "steps": 100, "cost_s": 1}]}))
    cell, out = study.load_study(str(spec))[1][0], tmp_path / "results"
    running = study.cell_dir(out, cell, ".running")
    (running / "checkpoints" / str(env_steps)).mkdir(parents=True)
    (running / "metrics.jsonl").write_text(json.dumps({"env_steps": env_steps}) + "\n")
    attempt = {"started": started, "card": "cpu", "date": "2026-12-17", "host": socket.gethostname(),
               "earlier": list(earlier), "run_pid": run_pid}
    (running / "attempt.json").write_text(json.dumps(attempt))
    return study, spec, cell, out, running


def test_an_attempt_a_killed_study_left_is_settled_as_partial_unless_its_study_lives(tmp_path, capsys):
    """A study killed outright (its session or machine gone) leaves ``<name>.running`` with no
    record: the next study keeps it as the cell's partial (metrics, checkpoint: resumable),
    but never touches an attempt whose study still runs."""
    import subprocess
    import sys
    # The run a killed study left going (it looks like one to ``is_run``: the name in its argv).
    orphan = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", "dea_mjx.run"],
                              start_new_session=True)
    study, spec, cell, out, running = left_by_a_killed_study(tmp_path, 50, time.time() - 30, orphan.pid)
    # Its study beats (the record was just touched): left alone, listed as running, not restarted.
    assert study.main([str(spec), "--list", "--out", str(out)]) == 0
    assert capsys.readouterr().out.startswith("running ")
    assert study.main([str(spec), "--next", "--budget", "60", "--out", str(out)]) == 0
    assert "another study runs it now" in capsys.readouterr().out
    assert running.exists() and study.state(out, cell) == "todo" and orphan.poll() is None
    # Its study fell silent: the orphan run is cut and the attempt settled as the partial,
    # from which the next call resumes.
    os.utime(running / "attempt.json", (time.time() - 7 * study.BEAT_S,) * 2)
    assert study.main([str(spec), "--list", "--out", str(out)]) == 0
    assert orphan.wait(timeout=10) == -signal.SIGKILL
    assert not running.exists() and study.state(out, cell) == "partial" and study.resumable(out, cell)
    record = json.loads((study.cell_dir(out, cell, ".partial") / "cell.json").read_text())
    assert record["exit_code"] is None and record["fraction"] == 0.5 and record["state"] == "partial"
    assert 25 < record["wall_s"] < 60 and record["card"] == "cpu" and "<cell>" in record["command"]


def test_an_attempt_whose_run_went_on_to_its_end_after_its_study_was_killed_is_finished(tmp_path):
    """A study killed outright while its run goes on: the run ends cleanly on its own (its
    summary, written last, is the sign), so the next study settles the attempt as finished,
    not as a partial to redo, with its exit code null and its wall time to that summary."""
    started = time.time() - 40
    cut = {"card": "cpu", "wall_s": 100.0, "exit_code": -9, "date": "2026-12-16"}
    study, spec, cell, out, running = left_by_a_killed_study(tmp_path, 100, started, earlier=[cut])
    (running / "summary.json").write_text(json.dumps({"out_dir": str(running)}) + "\n")
    os.utime(running / "attempt.json", (time.time() - 7 * study.BEAT_S,) * 2)
    os.utime(running / "metrics.jsonl", (started + 29,) * 2)
    os.utime(running / "summary.json", (started + 30,) * 2)
    assert study.main([str(spec), "--list", "--out", str(out)]) == 0
    done = study.cell_dir(out, cell, "")
    assert not running.exists() and study.state(out, cell) == "done"
    record = json.loads((done / "cell.json").read_text())
    assert record["state"] == "done" and record["fraction"] == 1.0 and record["exit_code"] is None
    assert [c["exit_code"] for c in record["calls"]] == [-9, None]
    assert record["wall_s"] == pytest.approx(130.0, abs=1.0) and not (done / "checkpoints").exists()
    assert ".running" not in (done / "summary.json").read_text()


FAKE_PEER = """
import json, os, sys, time
from pathlib import Path
out, seeds, steps = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
for i in range(seeds):  # as dea_mjx.peer: seeds in turn, a finished one skipped
    seed = out / f"seed_{i}"
    if (seed / "summary.json").exists():
        continue
    time.sleep(3)
    seed.mkdir(parents=True)
    (seed / "metrics.jsonl").write_text(json.dumps({"env_steps": steps, "eval/return": 1.0}) + "\\n")
    (seed / "summary.json").write_text(json.dumps({"seed": i, "pid": os.getpid()}) + "\\n")
"""


def test_a_cut_peer_cell_keeps_its_finished_seeds_and_trains_only_the_rest(tmp_path, monkeypatch):
    monkeypatch.setattr(study, "command", lambda cell, run_dir: [
        study.sys.executable, "-c", FAKE_PEER, str(run_dir), str(cell["seeds"]), str(cell["steps"])])
    spec = tmp_path / "peer.yaml"
    spec.write_text(json.dumps({"name": "peer", "cells": [
        {"task": "cartpole-balance", "algo": "brax-sac", "seeds": 2, "steps": 100, "cost_s": 2}]}))
    out = tmp_path / "results"
    cell = study.load_study(str(spec))[1][0]
    assert study.main([str(spec), "--next", "--budget", "4.5", "--out", str(out)]) == 0
    assert study.state(out, cell) == "partial"  # seed 0 finished, seed 1 cut
    partial = out / "cartpole-balance/brax-sac.partial"
    first = (partial / "seed_0/summary.json").read_text()
    assert not (partial / "seed_1/summary.json").exists()
    assert study.needs(out, cell) < study.estimate(out, cell)  # one seed's share is enough
    assert study.main([str(spec), "--next", "--budget", "30", "--out", str(out)]) == 0
    assert study.state(out, cell) == "done" and not partial.exists()
    done = out / "cartpole-balance/brax-sac"
    assert (done / "seed_0/summary.json").read_text() == first  # carried, not retrained
    record = json.loads((done / "cell.json").read_text())
    assert len(record["calls"]) == 2 and record["fraction"] == 1.0
    assert record["wall_s"] == pytest.approx(sum(c["wall_s"] for c in record["calls"]), abs=0.2)


def test_a_sigterm_cuts_the_running_cell_keeps_it_and_packs_it(tmp_path, monkeypatch):
    """``timeout`` and schedulers send SIGTERM before they kill: the study cuts the cell as its
    deadline would, so the peer's finished seed reaches the tar instead of being lost."""
    monkeypatch.setattr(study, "command", lambda cell, run_dir: [
        study.sys.executable, "-c", FAKE_PEER, str(run_dir), str(cell["seeds"]), str(cell["steps"])])
    spec = tmp_path / "peer.yaml"
    spec.write_text(json.dumps({"name": "peer", "cells": [
        {"task": "cartpole-balance", "algo": "brax-sac", "seeds": 3, "steps": 100, "cost_s": 2},
        {"task": "cartpole-balance", "algo": "brax-sac", "name": "later", "seeds": 1, "steps": 100,
         "cost_s": 2}]}))
    out, tar = tmp_path / "results", tmp_path / "cells.tgz"

    def ignore(signum, frame):  # stands in for the runner's own handling, and keeps it alive
        pass

    before = signal.signal(signal.SIGTERM, ignore)
    try:
        threading.Timer(4.5, os.kill, (os.getpid(), signal.SIGTERM)).start()
        began = time.time()
        code = study.main([str(spec), "--all", "--budget", "20", "--out", str(out), "--tar", str(tar)])
        assert time.time() - began < 8  # cut at the signal, not at the budget
        assert code == 143 and signal.getsignal(signal.SIGTERM) is ignore  # and the handler given back
    finally:
        signal.signal(signal.SIGTERM, before)
    first, later = study.load_study(str(spec))[1]
    assert study.state(out, first) == "partial" and study.state(out, later) == "todo"
    names = tarfile.open(tar).getnames()
    assert "results/cartpole-balance/brax-sac.partial/seed_0/summary.json" in names
    assert "results/cartpole-balance/brax-sac.partial/seed_2/summary.json" not in names


@pytest.mark.parametrize("steps", [100_000, 2_000_000, 3_000_000, 25_000])
def test_a_cell_evaluates_evals_times_the_last_at_its_end(steps):
    """Six evaluations, evenly spaced, the last at the end: never a sixth a few steps before
    the end and the end evaluated again."""
    from dea_mjx.config import load_config
    from dea_mjx.reliability import due
    from dea_mjx.runner import log_points

    cell = {"task": "cheetah-run", "algo": "dea", "regime": "interactive", "seeds": 10, "steps": steps,
            "name": "dea"}
    keys = [a for a in study.command(cell, "RUN")[3:] if not a.startswith("out_dir=")]
    cfg = load_config(keys)
    points = [p for p in log_points(cfg, 0) if p >= cfg.warmup_vector_steps]
    evals = [p for i, p in enumerate(points)  # the runner's rule: due since the last log point, or the end
             if p == points[-1] or due(cfg.eval_every, ([0] + points)[i], p)]
    assert len(evals) == study.EVALS and evals[-1] == steps


def test_a_cells_first_seed_reaches_ours_and_the_peer_alike():
    """``seed``: more seeds of a finished cell, in a cell of their own, for either learner."""
    from dea_mjx.config import load_config

    ours = {"task": "ant", "algo": "sac", "regime": "massive", "seeds": 2, "steps": 3000, "name": "s", "seed": 3}
    keys = [a for a in study.command(ours, "RUN")[3:] if not a.startswith("out_dir=")]
    assert load_config(keys).seed == 3
    peer = study.command(ours | {"algo": "brax-sac"}, "RUN")
    assert peer[peer.index("--seed") + 1] == "3" and peer[peer.index("--seeds") + 1] == "2"
    without = {k: v for k, v in ours.items() if k != "seed"}
    assert "--seed" not in study.command(without | {"algo": "brax-sac"}, "RUN")
    assert not any(a.startswith("seed=") for a in study.command(without, "RUN"))


def test_an_attempt_of_the_cell_before_its_keys_changed_is_no_estimate(tmp_path):
    cell = {"task": "cheetah-run", "algo": "dea", "seeds": 10, "steps": 100, "cost_s": 500, "name": "dea"}
    partial = tmp_path / "cheetah-run" / "dea.partial"
    partial.mkdir(parents=True)
    record = {"cell": cell | {"cost_s": 400}, "wall_s": 569.0, "fraction": 0.5}
    (partial / "cell.json").write_text(json.dumps(record))
    assert study.estimate(tmp_path, cell) == 1138.0  # the same cell: its cut attempt, scaled up
    faster = cell | {"extra": ["eval_workers=8"]}
    assert study.estimate(tmp_path, faster) == 500.0  # another command: the study's estimate


def fake_cell(root, cell, state, fraction=1.0, ran_in=None):
    """A cell folder as ``run_cell`` leaves one, written by hand."""
    folder = study.cell_dir(root, cell, "" if state == "done" else ".partial")
    (folder / "checkpoints").mkdir(parents=True)
    where = ran_in or str(folder)
    (folder / "config.yaml").write_text(f"algo: {cell['algo']}\nout_dir: {where}\n")
    (folder / "summary.json").write_text(json.dumps({"out_dir": where}) + "\n")
    (folder / "metrics.jsonl").write_text(json.dumps({"env_steps": 1}) + "\n")
    (folder / "cell.json").write_text(json.dumps({"cell": cell, "state": state, "fraction": fraction,
                                                  "card": "cpu", "wall_s": 1.0}) + "\n")
    return folder


def test_cells_run_elsewhere_are_imported_where_they_add_and_pointed_at_their_new_folder(tmp_path, capsys):
    spec = tmp_path / "tiny.yaml"
    spec.write_text(json.dumps({"name": "tiny", "cells": [
        {"task": "cartpole-balance", "algo": algo, "seeds": 1, "steps": 96} for algo in ("dea", "sac", "redq")]}))
    dea, sac, redq = study.load_study(str(spec))[1]
    src, out = tmp_path / "away", tmp_path / "results"
    fake_cell(src, dea, "done", ran_in="runs/away/cartpole-balance/dea")
    fake_cell(src, sac, "partial", fraction=0.3)
    fake_cell(out, sac, "partial", fraction=0.6)  # got further: kept
    fake_cell(src, redq, "done")
    kept = fake_cell(out, redq, "done")  # a finished cell here is never replaced
    (kept / "metrics.jsonl").write_text("mine\n")
    tar = tmp_path / "cells.tgz"
    study.pack(src, tar)
    assert study.main([str(spec), "--out", str(out), "--import", str(tar)]) == 0
    assert [study.state(out, c) for c in (dea, sac, redq)] == ["done", "partial", "done"]
    assert (kept / "metrics.jsonl").read_text() == "mine\n"
    assert f"1 cell(s) in {tar} already done here, kept as they are" in capsys.readouterr().out
    assert json.loads((out / "cartpole-balance/sac.partial/cell.json").read_text())["fraction"] == 0.6
    moved = out / "cartpole-balance/dea"
    assert not (moved / "checkpoints").exists()
    for name in ("config.yaml", "summary.json"):
        text = (moved / name).read_text()
        assert "runs/away" not in text and str(moved) in text
    # A finished cell replaces a partial one; a cell that ran with other keys is not taken.
    fake_cell(src, sac, "done")
    changed = dict(dea, steps=192)
    fake_cell(tmp_path / "other", changed, "done")
    (out / "cartpole-balance/dea" / "cell.json").unlink()
    study.main([str(spec), "--out", str(out), "--import", str(src)])
    assert study.state(out, sac) == "done" and not (out / "cartpole-balance/sac.partial").exists()
    study.main([str(spec), "--out", str(out), "--only", "cartpole-balance/dea", "--import", str(src)])
    assert study.state(out, dea) == "done"
    shutil.rmtree(out / "cartpole-balance/dea")
    study.main([str(spec), "--out", str(out), "--import", str(tmp_path / "other")])
    assert study.state(out, dea) == "todo"
    with pytest.raises(SystemExit, match="neither a results folder nor a tar"):
        study.main([str(spec), "--out", str(out), "--import", str(tmp_path / "nothing.tgz")])


def test_only_runs_the_cells_it_names_in_its_order_and_refuses_a_name_the_study_lacks(tmp_path, capsys):
    spec = tmp_path / "tiny.yaml"
    spec.write_text(json.dumps({"name": "tiny", "cells": [
        {"task": "cartpole-balance", "algo": algo, "seeds": 1, "steps": 96} for algo in ("dea", "sac", "redq")]}))
    cells = study.load_study(str(spec))[1]
    picked = study.pick(cells, ["cartpole-balance/redq", "cartpole-balance/dea", "cartpole-balance/redq"])
    assert [c["name"] for c in picked] == ["redq", "dea"]
    study.main([str(spec), "--out", str(tmp_path / "r"), "--list", "--only", "cartpole-balance/sac,cartpole-balance/dea"])
    listed = [line.split()[1] for line in capsys.readouterr().out.splitlines()]
    assert listed == ["cartpole-balance/sac", "cartpole-balance/dea"]
    with pytest.raises(SystemExit, match="--only names cartpole-balance/td3, not cells of this study"):
        study.main([str(spec), "--out", str(tmp_path / "r"), "--list", "--only", "cartpole-balance/td3"])


def test_a_study_sized_for_a_gpu_runs_on_a_cpu_only_when_asked_and_lists_anywhere(tmp_path, monkeypatch, capsys):
    """Its cells' estimates are a GPU's: on a CPU a budget of minutes would start hours of work."""
    spec = tmp_path / "big.yaml"
    spec.write_text(json.dumps({"name": "big", "device": "gpu", "cells": [
        {"task": "cartpole-balance", "algo": "dea", "seeds": 1, "steps": 96, "extra": SMALL}]}))
    monkeypatch.setattr(study, "card", lambda: "cpu")
    ran = []
    monkeypatch.setattr(study, "run_cells", lambda out, cells, deadline, args: ran.append(cells) or 0)
    with pytest.raises(SystemExit, match="study 'big' is sized for a GPU .* pass --on-cpu"):
        study.main([str(spec), "--out", str(tmp_path / "r"), "--all"])
    assert ran == []
    assert study.main([str(spec), "--out", str(tmp_path / "r"), "--list"]) == 0
    assert "todo" in capsys.readouterr().out
    assert study.main([str(spec), "--out", str(tmp_path / "r"), "--all", "--on-cpu"]) == 0 and len(ran) == 1
    monkeypatch.setattr(study, "card", lambda: "NVIDIA H100 80GB HBM3")
    assert study.main([str(spec), "--out", str(tmp_path / "r"), "--next"]) == 0 and len(ran) == 2
    assert study.sized_for("massive") == "gpu" and study.sized_for("parity_cpu") == "any"


def run_settings(command: list[str]) -> list[str]:
    """The ``key=value`` settings of a cell's ``dea_mjx.run`` command, its output folder aside."""
    return [a for a in command[command.index("dea_mjx.run") + 1:] if not a.startswith("out_dir=")]


def test_every_committed_study_cell_of_ours_is_a_valid_run(tmp_path):
    """A queued GPU call that dies on a misspelt key wastes the call: each cell of ours in
    ``configs/study/*.yaml`` makes a command whose settings load as a checked Config, and
    each peer cell names a task the peer knows."""
    from dea_mjx.config import load_config
    from envs import get_task

    specs = sorted((study.ROOT / "configs" / "study").glob("*.yaml"))
    assert specs
    for spec in specs:
        for cell in study.load_study(str(spec))[1]:
            args = study.command(cell, tmp_path)
            if cell["algo"] == "brax-sac":
                assert get_task(cell["task"]) is not None, (spec.name, cell)
                continue
            cfg = load_config(run_settings(args))
            assert cfg.env == cell["task"] and cfg.algo == cell["algo"], (spec.name, cell)


def test_a_cells_eval_episodes_reach_ours_and_the_peer_alike():
    """``eval_episodes``: both sides evaluate on that many episodes (10 unless the cell says)."""
    from dea_mjx.config import load_config

    ours = {"task": "ant", "algo": "sac", "regime": "massive", "seeds": 2, "steps": 3000, "name": "s"}
    for cell, episodes in ((ours, 10), (ours | {"eval_episodes": 100}, 100)):
        keys = [a for a in study.command(cell, "RUN")[3:] if not a.startswith("out_dir=")]
        assert load_config(keys).eval_episodes == episodes
        peer = study.command(cell | {"algo": "brax-sac"}, "RUN")
        assert peer[peer.index("--eval-episodes") + 1] == str(episodes)


def test_every_finished_cell_runs_again_with_the_settings_it_ran_with():
    """A preset whose defaults change (the massive search's winners) must not silently change
    what a committed cell means: each finished cell of ours, its command made again from its
    study file now, loads the settings its ``config.yaml`` recorded (the keys both know)."""
    import yaml

    from dea_mjx.config import HOST_ONLY, load_config
    from dea_mjx.learner import adam_form
    from dea_mjx.rules import unread_keys

    checked = 0
    for spec in sorted((study.ROOT / "configs" / "study").glob("*.yaml")):
        name, cells = study.load_study(str(spec))
        for cell in cells:
            run = study.cell_dir(study.ROOT / "docs" / "results" / name, cell)
            if cell["algo"] == "brax-sac" or not (run / "cell.json").exists():
                continue
            ran = yaml.safe_load((run / "config.yaml").read_text())
            cfg = load_config(run_settings(study.command(cell, run)))
            # config.yaml records Adam's layout as resolved on the platform the cell ran on
            now = cfg.to_dict() | {"adam_layout": adam_form(cfg, ran.get("derived", {}).get("platform"))}
            changed = {k: (ran[k], now[k]) for k in ran.keys() & now.keys()
                       if k not in HOST_ONLY and k not in unread_keys(cell["algo"])
                       and (tuple(ran[k]) if isinstance(ran[k], list) else ran[k]) != now[k]}
            assert not changed, (spec.name, cell.get("name", cell["algo"]), changed)
            checked += 1
    assert checked >= 20
