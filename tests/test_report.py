"""dea_mjx.report on hand-made runs: IQM, AULC, variants kept apart, time to the peer's final."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from dea_mjx import kappa_signals as signals
from dea_mjx import report as report_module


@pytest.fixture(scope="module")
def report():
    return report_module


def write_run(path: Path, cfg: dict, rows: list[dict]) -> None:
    path.mkdir(parents=True)
    (path / "config.yaml").write_text(json.dumps(cfg))
    (path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_iqm_drops_the_outer_quartiles(report):
    assert report.iqm(np.array([0.0, 1.0, 2.0, 100.0])) == 1.5
    assert report.iqm(np.array([5.0])) == 5.0


def test_aulc_weighs_each_evaluation_by_the_steps_it_stands_for(report):
    even = report.aulc(np.array([100.0, 200.0, 300.0]), np.array([[1.0], [2.0], [6.0]]))
    assert even == pytest.approx([3.0])  # an even schedule: the plain mean
    # The end evaluated twice four steps apart (a cadence that does not divide the run) counts
    # once, not twice; a step-0 evaluation of the untrained policy counts nothing.
    twice = report.aulc(np.array([0.0, 100.0, 200.0, 296.0, 300.0]),
                        np.array([[-50.0], [1.0], [2.0], [6.0], [6.0]]))
    assert twice == pytest.approx([3.0])
    uneven = report.aulc(np.array([100.0, 400.0]), np.array([[1.0, np.nan], [5.0, 2.0]]))
    assert uneven == pytest.approx([4.0, 2.0])  # 1 for 100 steps, 5 for 300; a NaN weighs nothing


def test_table_variants_and_time_to_peer_final(report, tmp_path):
    base = {"env": "cheetah-run", "seeds": 2, "ensemble_size": 10}
    write_run(tmp_path / "dea", {**base, "algo": "dea"}, [
        {"env_steps": 100, "time/elapsed": 10.0, "eval/return": [100.0, 300.0]},
        {"env_steps": 200, "time/elapsed": 20.0, "eval/return": [500.0, 700.0]}])
    write_run(tmp_path / "sac_n2", {**base, "algo": "sac", "ensemble_size": 2}, [
        {"env_steps": 200, "time/elapsed": 5.0, "eval/return": [50.0, 50.0]}])
    write_run(tmp_path / "sac_n10", {**base, "algo": "sac"}, [
        {"env_steps": 200, "time/elapsed": 5.0, "eval/return": [60.0, 80.0]}])
    write_run(tmp_path / "peer", {"env": "cheetah-run", "algo": "brax-sac", "seeds": 1}, [
        {"env_steps": 0, "time/elapsed": 3.0, "eval/return": 1.0},
        {"env_steps": 200, "time/elapsed": 40.0, "eval/return": 400.0}])
    out = tmp_path / "report"
    assert report.main([str(tmp_path), "--out", str(out)]) == 0
    rows = {r["algo"]: r for r in report.summarise(
        [report.read_run(tmp_path / d) for d in ("dea", "sac_n2", "sac_n10", "peer")])}
    assert set(rows) == {"dea", "sac (N=2)", "sac (N=10)", "brax-sac"}
    dea = rows["dea"]
    assert dea["final"] == 600.0 and dea["aulc"] == 400.0 and dea["seeds"] == 2
    assert dea["s_to_peer_final"] == 20.0  # seed mean 200 at 10 s, 600 ≥ 400 at 20 s
    assert np.isnan(rows["sac (N=2)"]["s_to_peer_final"])  # never reaches 400
    assert (out / "summary.md").exists() and (out / "cheetah-run.png").exists()


def test_markdown_rounds_returns_and_shows_no_interval_for_one_seed(report, tmp_path):
    write_run(tmp_path / "a" / "dea", {"env": "cheetah-run", "algo": "dea", "seeds": 1}, [
        {"env_steps": 100, "time/elapsed": 1.0, "eval/return": 123.456}])
    write_run(tmp_path / "b" / "sac", {"env": "walker-run", "algo": "sac", "seeds": 2}, [
        {"env_steps": 100, "time/elapsed": 1.0, "eval/return": [10.4, 20.6]}])
    runs = [report.read_run(p) for p in (tmp_path / "a" / "dea", tmp_path / "b" / "sac")]
    table = report.summarise(runs)
    text = report.markdown(table, report.average_ranks(table))
    assert "| cheetah-run | dea | 1 | 123 | 123 — |" in text and "nan" not in text
    assert "avg rank" not in text  # dea and sac ran on different tasks: no ranks between them


def test_kappa_signals_restores_the_run_and_splits_the_sign_by_terminal_rows(tmp_path):
    """dea_mjx.kappa_signals on a tiny Hopper-v5 DEA run (random hoppers fall, so the replay
    holds terminal rows): κ̄ and κ as the run ended, and the split adding up."""
    from dea_mjx.logger import read_metrics
    from dea_mjx.run import main as run

    out = tmp_path / "run"
    assert run(["env=Hopper-v5", "algo=dea", "seeds=2", "total_steps=300", "warmup_steps=100",
                "batch_size=16", "hidden_sizes=[16]", "log_every=100", "eval_every=0",
                "eval_episodes=1", "episode_length=200", "progress=false", "checkpoint_every=200",
                "keep=5", f"out_dir={out}"]) == 0
    assert signals.main([str(out), "--every-checkpoint", "--samples", "256",
                         "--json", str(tmp_path / "s.json")]) == 0
    rows = json.loads((tmp_path / "s.json").read_text())["rows"]
    logged = {m["env_steps"]: m for m in read_metrics(out / "metrics.jsonl")}
    assert [(r["env_steps"], r["seed"]) for r in rows] == [(200, 0), (200, 1), (300, 0), (300, 1)]
    for r in rows:
        assert r["kappa_bar"] == pytest.approx(logged[r["env_steps"]]["kappa/bar"][r["seed"]], abs=1e-6)
        assert r["kappa"] == pytest.approx(logged[r["env_steps"]]["kappa/actor"][r["seed"]], abs=1e-6)
        assert r["atanh_sum"] == pytest.approx(np.arctanh(r["kappa_bar"]) + np.arctanh(r["kappa"]), abs=1e-5)
        share = r["terminal_share"]
        assert 0 < share < 1  # falling hoppers: both kinds of rows are there
        assert r["kappa_signal"] == pytest.approx(share * r["sign_terminal"] + (1 - share) * r["sign_other"], abs=1e-6)
        assert r["kappa_bar_signal"] == pytest.approx(-0.99 * (1 - share) * r["sign_other"], abs=1e-6)
    # --adam N vector steps (2 envs each) from a checkpoint train as the run did: 200 -> its 300
    assert signals.main([str(out), "--adam", "50", "--from", "200", "--every", "25",
                         "--json", str(tmp_path / "a.json")]) == 0
    adam = json.loads((tmp_path / "a.json").read_text())["rows"]
    assert [(r["env_steps"], r["seed"]) for r in adam] == [(s, i) for s in (200, 250, 300) for i in (0, 1)]
    for r in adam:
        if r["env_steps"] in logged:
            assert np.tanh(r["rho_bar"]) == pytest.approx(logged[r["env_steps"]]["kappa/bar"][r["seed"]], abs=1e-6)
            assert np.tanh(r["rho"]) == pytest.approx(logged[r["env_steps"]]["kappa/actor"][r["seed"]], abs=1e-6)
        assert np.isfinite(r["adam_step_bar"]) and np.isfinite(r["adam_step"]) and r["scale_memory"] > 0

def test_a_null_variant_key_is_labelled_by_what_it_means(report, tmp_path):
    base = {"env": "ant", "algo": "sac", "seeds": 1}
    write_run(tmp_path / "paper", {**base, "target_entropy": None}, [
        {"env_steps": 100, "time/elapsed": 1.0, "eval/return": 1.0}])
    write_run(tmp_path / "brax", {**base, "target_entropy": -4.0}, [
        {"env_steps": 100, "time/elapsed": 1.0, "eval/return": 2.0}])
    table = report.summarise([report.read_run(tmp_path / d) for d in ("paper", "brax")])
    assert {r["algo"] for r in table} == {"sac (H_target=-dim(A))", "sac (H_target=-4.0)"}
    assert "None" not in report.markdown(table, report.average_ranks(table))


def test_two_peer_cells_at_different_settings_are_two_rows(report, tmp_path):
    base = {"env": "hopper", "algo": "brax-sac", "seeds": 1, "num_envs": 16}
    for name, updates, final in (("u2", 2, 1.0), ("u4", 4, 2.0)):
        write_run(tmp_path / name, {**base, "grad_updates_per_step": updates}, [
            {"env_steps": 100, "time/elapsed": 1.0, "eval/return": final}])
    table = report.summarise([report.read_run(tmp_path / d) for d in ("u2", "u4")])
    assert {r["algo"] for r in table} == {"brax-sac (U=2)", "brax-sac (U=4)"}
    # one peer cell alone keeps its plain name
    assert [r["algo"] for r in report.summarise([report.read_run(tmp_path / "u2")])] == ["brax-sac"]


def test_a_run_older_than_a_key_is_labelled_with_its_default(report, tmp_path):
    # matmul_dtype came after some committed runs: their config.yaml lacks it, and they ran float32.
    base = {"env": "ant", "algo": "dea", "seeds": 1}
    write_run(tmp_path / "old", base, [{"env_steps": 100, "time/elapsed": 1.0, "eval/return": 1.0}])
    write_run(tmp_path / "bf16", {**base, "matmul_dtype": "bfloat16"}, [
        {"env_steps": 100, "time/elapsed": 1.0, "eval/return": 2.0}])
    table = report.summarise([report.read_run(tmp_path / d) for d in ("old", "bf16")])
    assert {r["algo"] for r in table} == {"dea (matmul=float32)", "dea (matmul=bfloat16)"}
    # ... and one that names the default is the same experiment as one that predates the key:
    # one row of both runs' seeds.
    write_run(tmp_path / "new", {**base, "matmul_dtype": "float32"}, [
        {"env_steps": 100, "time/elapsed": 1.0, "eval/return": 1.0}])
    table = report.summarise([report.read_run(tmp_path / d) for d in ("old", "new")])
    assert [(r["algo"], r["seeds"]) for r in table] == [("dea", 2)]


def test_a_key_the_rule_does_not_read_sets_no_runs_apart(report, tmp_path):
    """κ's reads are DEA's own key: two SAC-rule cells that differ only there are one
    experiment, one row of both cells' seeds; two DEA cells that differ there are two rows."""
    for algo in ("sac", "dea"):
        for reads, final in (("updated", 1.0), ("pre_update", 2.0)):
            write_run(tmp_path / algo / reads, {"env": "ant", "algo": algo, "seeds": 1, "kappa_critics": reads},
                      [{"env_steps": 100, "time/elapsed": 1.0, "eval/return": final}])
    table = report.summarise([report.read_run(p) for p in sorted(tmp_path.glob("*/*"))])
    assert sorted((r["algo"], r["seeds"]) for r in table) == [
        ("dea (κ reads=pre_update)", 1), ("dea (κ reads=updated)", 1), ("sac", 2)]


def test_an_unfinished_cell_is_reported_only_when_named(report, tmp_path, capsys):
    cfg = {"env": "cheetah-run", "seeds": 1}
    rows = [{"env_steps": 100, "time/elapsed": 1.0, "eval/return": 5.0}]
    write_run(tmp_path / "cheetah-run" / "dea", {**cfg, "algo": "dea"}, rows)
    write_run(tmp_path / "cheetah-run" / "brax-sac.partial" / "seed_0", {**cfg, "algo": "brax-sac"}, rows)
    out = tmp_path / "report"
    assert report.main([str(tmp_path / "cheetah-run"), "--out", str(out)]) == 0
    assert "skipped unfinished cell" in capsys.readouterr().out
    assert "brax-sac" not in (out / "summary.md").read_text()
    (tmp_path / "cheetah-run" / "brax-sac.partial" / "seed_0" / "summary.json").write_text("{}")
    cut = tmp_path / "cheetah-run" / "brax-sac.partial" / "seed_1"
    write_run(cut, {**cfg, "algo": "brax-sac", "seed": 1}, [{**rows[0], "env_steps": 50, "eval/return": 1.0}])
    capsys.readouterr()
    assert report.main([str(tmp_path / "cheetah-run" / "brax-sac.partial"), "--out", str(out)]) == 0
    assert f"left out {cut}: cut before its end" in capsys.readouterr().out
    brax = next(r for r in csv_rows(out / "summary.csv") if r["algo"] == "brax-sac")
    assert (brax["seeds"], float(brax["final"])) == ("1", 5.0)  # the finished seed alone


def test_the_table_names_the_card_each_cell_ran_on(report, tmp_path):
    """Cells of one study may run on different cards or a CPU: the card stands beside the wall
    seconds, from cell.json (the peer's in the folder above its seeds), else the run's summary;
    a run that says neither shows a dash."""
    rows = [{"env_steps": 100, "time/elapsed": 1.0, "eval/return": 5.0}]
    cfg = {"env": "cheetah-run", "seeds": 1}
    write_run(tmp_path / "dea", {**cfg, "algo": "dea"}, rows)
    (tmp_path / "dea" / "cell.json").write_text(json.dumps({"card": "NVIDIA H100 80GB HBM3"}))
    write_run(tmp_path / "brax-sac" / "seed_0", {**cfg, "algo": "brax-sac"}, rows)
    (tmp_path / "brax-sac" / "cell.json").write_text(json.dumps({"card": "cpu"}))
    write_run(tmp_path / "sac", {**cfg, "algo": "sac"}, rows)
    (tmp_path / "sac" / "summary.json").write_text(json.dumps({"device_kind": "cpu"}))
    write_run(tmp_path / "redq", {**cfg, "algo": "redq"}, rows)
    table = report.summarise([report.read_run(tmp_path / d) for d in ("dea", "brax-sac/seed_0", "sac", "redq")])
    assert {r["algo"]: r["card"] for r in table} == {"dea": "H100 80GB HBM3", "brax-sac": "cpu",
                                                     "sac": "cpu", "redq": "—"}
    assert "| 5 | H100 80GB HBM3 | 1 |" in report.markdown(table, {})


def test_a_cell_run_on_two_cards_names_both(report, tmp_path):
    """A cell can go on over calls that got different cards: the peer's seeds (each whole in one
    call) name theirs in their summaries, our cell lists its calls' cards; the row names every
    card once, not only the last call's."""
    rows = [{"env_steps": 100, "time/elapsed": 1.0, "eval/return": 5.0}]
    cfg = {"env": "cheetah-run", "seeds": 1}
    (tmp_path / "brax-sac").mkdir()
    (tmp_path / "brax-sac" / "cell.json").write_text(json.dumps({"card": "NVIDIA H100 80GB HBM3"}))
    for i, card in enumerate(("NVIDIA H200", "NVIDIA H200", "NVIDIA H100 80GB HBM3")):
        write_run(tmp_path / "brax-sac" / f"seed_{i}", {**cfg, "algo": "brax-sac"}, rows)
        (tmp_path / "brax-sac" / f"seed_{i}" / "summary.json").write_text(json.dumps({"device_kind": card}))
    write_run(tmp_path / "dea", {**cfg, "algo": "dea"}, rows)
    (tmp_path / "dea" / "cell.json").write_text(json.dumps(
        {"card": "NVIDIA H100 80GB HBM3", "calls": [{"card": "NVIDIA H200"}, {"card": "NVIDIA H100 80GB HBM3"}]}))
    runs = [report.read_run(p) for p in (*sorted((tmp_path / "brax-sac").glob("seed_*")), tmp_path / "dea")]
    assert {r["algo"]: r["card"] for r in report.summarise(runs)} == {
        "brax-sac": "H100 80GB HBM3, H200", "dea": "H100 80GB HBM3, H200"}


def test_until_compares_a_cut_cell_with_finished_ones_at_its_budget(report, tmp_path, capsys):
    """A cell cut at 50 steps beside one that ran 100: ``--until 50`` reads both to 50 steps,
    so the finished run's final, AULC and wall seconds are those it had there."""
    cfg = {"env": "cheetah-run", "seeds": 1}
    write_run(tmp_path / "dea", {**cfg, "algo": "dea"},
              [{"env_steps": s, "time/elapsed": s / 10, "eval/return": r} for s, r in ((50, 4.0), (100, 8.0))])
    write_run(tmp_path / "redq.partial", {**cfg, "algo": "redq"},
              [{"env_steps": 50, "time/elapsed": 7.0, "eval/return": 6.0}])
    out = tmp_path / "report"
    assert report.main([str(tmp_path / "dea"), str(tmp_path / "redq.partial"), "--out", str(out),
                        "--until", "50"]) == 0
    rows = {r["algo"]: r for r in csv_rows(out / "summary.csv")}
    assert (float(rows["dea"]["final"]), float(rows["dea"]["aulc"]), float(rows["dea"]["wall_s"])) == (4.0, 4.0, 5.0)
    assert float(rows["redq"]["final"]) == 6.0
    assert (out / "summary.md").read_text().startswith("Every run read up to 50 env steps")
    with pytest.raises(SystemExit):
        report.main([str(tmp_path / "dea"), "--out", str(out), "--until", "0"])
    assert "--until must be a positive number of env steps, got 0" in capsys.readouterr().err


def csv_rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_a_rows_wall_seconds_are_all_its_seeds_and_a_cpu_is_named(report, tmp_path):
    """The peer trains its seeds one after another, a run each: its row's wall time is their
    sum, not one seed's; so are ours where a run trained one seed. A CPU run's card names the
    model and cores its summary recorded."""
    cfg = {"env": "cheetah-run", "seeds": 1}
    for i, wall in enumerate((50.0, 60.0, 70.0)):
        write_run(tmp_path / "brax-sac" / f"seed_{i}", {**cfg, "algo": "brax-sac"},
                  [{"env_steps": 0, "time/elapsed": 3.0, "eval/return": 1.0},
                   {"env_steps": 200, "time/elapsed": wall, "eval/return": 400.0}])
    (tmp_path / "brax-sac" / "cell.json").write_text(json.dumps({"card": "NVIDIA H100 80GB HBM3"}))
    write_run(tmp_path / "dea", {**cfg, "seeds": 5, "algo": "dea"},
              [{"env_steps": 200, "time/elapsed": 30.0, "eval/return": [400.0] * 5}])
    (tmp_path / "dea" / "summary.json").write_text(json.dumps(
        {"device_kind": "cpu", "host": {"cpu": "Some CPU", "cores": 2}}))
    runs = [report.read_run(p) for p in (*sorted((tmp_path / "brax-sac").glob("seed_*")), tmp_path / "dea")]
    rows = {r["algo"]: r for r in report.summarise(runs)}
    assert rows["brax-sac"]["wall_s"] == 180.0 and rows["brax-sac"]["seeds"] == 3
    assert rows["dea"]["wall_s"] == 30.0  # five seeds vmapped in one run
    assert rows["dea"]["card"] == "cpu (Some CPU, 2 cores)"


def test_a_legend_of_long_labels_takes_one_column_and_widens_the_figure_to_hold_it():
    short = report_module.legend_shape(["dea (5 seeds)", "sac (5 seeds)", "redq (5 seeds)", "brax-sac"], 20)
    assert short == (3, 2, 20)
    columns, rows, width = report_module.legend_shape(["x" * 160, "y" * 40], 11)
    assert (columns, rows) == (1, 2) and width >= 0.075 * 160  # the longest name fits in one line


def test_metrics_draws_a_panel_per_logged_key_and_names_a_key_no_run_logged(report, tmp_path, capsys):
    base = {"env": "cheetah-run", "seeds": 2, "ensemble_size": 10}
    rows = [{"env_steps": s, "eval/return": [s / 10, s / 5], "alpha/value": [a, 2 * a], "actor/entropy": [1.0, 2.0]}
            for s, a in ((100, 0.5), (200, 0.01), (300, 0.005))]
    write_run(tmp_path / "runs" / "dea", {**base, "algo": "dea"}, rows)
    write_run(tmp_path / "runs" / "sac", {**base, "algo": "sac", "ensemble_size": 2}, rows)
    out = tmp_path / "report"
    assert report.main([str(tmp_path / "runs"), "--out", str(out), "--metrics", "alpha/value,actor/entropy"]) == 0
    assert (out / "cheetah-run.png").is_file() and (out / "cheetah-run_metrics.png").is_file()
    capsys.readouterr()
    with pytest.raises(SystemExit):
        report.main([str(tmp_path / "runs"), "--out", str(out), "--metrics", "alpha/value,kappa/bar"])
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert "--metrics kappa/bar: no run logged it" in error and "alpha/value" in error


def test_a_training_metric_is_drawn_at_the_middle_of_the_steps_it_averages(report, tmp_path):
    # A logged α is the mean over the updates since the row before: a peer that logs every 200
    # steps and a run that logs every 100 line up at the middles of their intervals.
    peer = {"dir": tmp_path, "cfg": {"seeds": 1}, "rows": [
        {"env_steps": 0, "eval/return": 1.0}, {"env_steps": 200, "eval/return": 2.0, "alpha/value": 0.5}]}
    ours = {"dir": tmp_path, "cfg": {"seeds": 1}, "rows": [
        {"env_steps": 0}, {"env_steps": 100, "alpha/value": 0.7}, {"env_steps": 200, "alpha/value": 0.3}]}
    np.testing.assert_array_equal(report.series(peer, "alpha/value", midpoints=True)[0], [100.0])
    np.testing.assert_array_equal(report.series(ours, "alpha/value", midpoints=True)[0], [50.0, 150.0])
    np.testing.assert_array_equal(report.series(peer, "eval/return")[0], [0.0, 200.0])


def test_the_peer_is_also_shown_on_our_episodes_with_each_final_s_standard_error(report, tmp_path):
    """The column that compares both sides on the same episodes: ours' finals as they are, the
    peer's ``eval/return_our_episodes`` (a dash where the peer did not log it)."""
    write_run(tmp_path / "sac", {"env": "ant", "algo": "sac", "seeds": 2}, [
        {"env_steps": 100, "time/elapsed": 1.0, "eval/return": [10.0, 30.0]}])
    for name, seed, own, ours in (("peer0", 0, 50.0, 40.0), ("peer1", 1, 70.0, 20.0)):
        write_run(tmp_path / name, {"env": "ant", "algo": "brax-sac", "seeds": 1, "seed": seed}, [
            {"env_steps": 100, "time/elapsed": 1.0, "eval/return": own, "eval/return_our_episodes": ours}])
    write_run(tmp_path / "old" / "peer", {"env": "hopper", "algo": "brax-sac", "seeds": 1}, [
        {"env_steps": 100, "time/elapsed": 1.0, "eval/return": 5.0}])
    table = report.summarise([report.read_run(p) for p in
                              (tmp_path / "sac", tmp_path / "peer0", tmp_path / "peer1", tmp_path / "old" / "peer")])
    rows = {(r["env"], r["algo"]): r for r in table}
    assert rows[("ant", "sac")]["final_our_episodes"] == 20.0 and rows[("ant", "sac")]["final_se"] == 10.0
    assert rows[("ant", "brax-sac")]["final"] == 60.0 and rows[("ant", "brax-sac")]["final_our_episodes"] == 30.0
    assert rows[("ant", "brax-sac")]["final_se"] == 10.0
    assert np.isnan(rows[("hopper", "brax-sac")]["final_our_episodes"])
    text = report.markdown(table, {})
    assert "| 10 | 30 |" in text and "| — | — |" in text  # the hopper peer: one seed, no log of ours


def test_welch_s_gap_matches_a_hand_computed_one_and_scipy_s_test(report):
    """ours [1, 2, 3] against [2, 4, 6, 8]: the difference −3, variances of the means 1/3 and
    5/3, so the standard error √2 and Welch–Satterthwaite's df 4 / (1/18 + 25/27) ≈ 4.075."""
    from scipy import stats

    gap = report.welch(np.array([1.0, 2.0, 3.0]), np.array([2.0, 4.0, 6.0, 8.0, np.nan]))
    assert gap["diff"] == -3.0 and gap["relative"] == pytest.approx(-0.6)
    assert gap["se"] == pytest.approx(np.sqrt(2.0))
    df = 4 / (1 / 18 + 25 / 27)
    half = stats.t.ppf(0.95, df) * np.sqrt(2.0)
    assert (gap["lo"], gap["hi"]) == pytest.approx((-3.0 - half, -3.0 + half))
    assert gap["p"] == pytest.approx(stats.ttest_ind([1, 2, 3], [2, 4, 6, 8], equal_var=False).pvalue)
    assert np.isnan(report.welch(np.array([1.0]), np.array([2.0, 3.0]))["p"])  # one seed: no spread


def test_the_gap_to_the_peer_reads_our_episodes_only_where_every_peer_seed_logged_them(report, tmp_path):
    write_run(tmp_path / "sac", {"env": "ant", "algo": "sac", "seeds": 2}, [
        {"env_steps": 100, "time/elapsed": 1.0, "eval/return": [10.0, 30.0]},
        {"env_steps": 200, "time/elapsed": 2.0, "eval/return": [30.0, 50.0]}])
    for name, seed, own, ours in (("peer0", 0, 50.0, 40.0), ("peer1", 1, 70.0, 20.0)):
        write_run(tmp_path / name, {"env": "ant", "algo": "brax-sac", "seeds": 1, "seed": seed}, [
            {"env_steps": 100, "time/elapsed": 1.0, "eval/return": own - 20},
            {"env_steps": 200, "time/elapsed": 2.0, "eval/return": own, "eval/return_our_episodes": ours}])
    runs = [report.read_run(tmp_path / d) for d in ("sac", "peer0", "peer1")]
    (gap,) = report.peer_gaps(runs)
    assert gap["episodes"] == "the same" and (gap["seeds"], gap["peer_seeds"]) == (2, 2)
    assert gap["final_diff"] == 40.0 - 30.0  # ours 40 against the peer's 30 on our episodes
    assert gap["aulc_relative"] == pytest.approx((30.0 - 50.0) / 50.0)  # 30 against (40 + 60) / 2
    write_run(tmp_path / "peer2", {"env": "ant", "algo": "brax-sac", "seeds": 1, "seed": 2}, [
        {"env_steps": 200, "time/elapsed": 2.0, "eval/return": 90.0}])  # logged before our episodes were
    (gap,) = report.peer_gaps(runs + [report.read_run(tmp_path / "peer2")])
    assert gap["episodes"] == "each side's own" and gap["final_diff"] == 40.0 - 70.0
    text = report.gaps_markdown([gap])
    assert "| ant | sac | brax-sac | 2 / 3 | each side's own | -30 [" in text and "| -42.9% |" in text
    out = tmp_path / "report"
    assert report.main([str(tmp_path / d) for d in ("sac", "peer0", "peer1", "peer2")] + ["--out", str(out)]) == 0
    assert "Against the peer" in (out / "summary.md").read_text() and text.splitlines()[-1] in (out / "summary.md").read_text()
    (row,) = csv_rows(out / "gaps.csv")
    assert (row["algo"], row["peer"], float(row["final_diff"])) == ("sac", "brax-sac", -30.0)


def test_where_the_peer_ran_several_cells_a_row_compares_with_the_one_at_its_settings(report, tmp_path):
    for name, updates, finals in (("peer_u8", 8, (90.0, 110.0)), ("peer_u16", 16, (190.0, 210.0))):
        for seed, final in enumerate(finals):
            write_run(tmp_path / f"{name}_{seed}", {"env": "cheetah-run", "algo": "brax-sac", "seeds": 1, "seed": seed,
                                                    "grad_updates_per_step": updates, "max_replay_size": 1000000}, [
                {"env_steps": 100, "time/elapsed": 1.0, "eval/return": final}])
    for name, updates, finals in (("u8", 8, [90.0, 110.0]), ("u16", 16, [210.0, 230.0]), ("u4", 4, [1.0, 2.0])):
        write_run(tmp_path / name, {"env": "cheetah-run", "algo": "sac", "seeds": 2, "updates_per_step": updates}, [
            {"env_steps": 100, "time/elapsed": 1.0, "eval/return": finals}])
    runs = [report.read_run(p) for p in sorted(tmp_path.iterdir())]
    gaps = report.peer_gaps(runs)
    assert {(g["algo"], g["peer"], g["final_diff"]) for g in gaps} == {
        ("sac (U=8)", "brax-sac (U=8)", 0.0), ("sac (U=16)", "brax-sac (U=16)", 20.0)}  # U = 4: no peer cell
    # The time to the peer's final reads the same cell: U = 8 reaches its peer's 100 at 1 s (the
    # U = 16 peer's 200 it never reaches).
    reach = {r["algo"]: r["s_to_peer_final"] for r in report.summarise(runs)}
    assert reach["sac (U=8)"] == reach["sac (U=16)"] == 1.0 and np.isnan(reach["sac (U=4)"])


def test_training_signals_are_compared_over_the_peers_own_windows(report, tmp_path):
    """Ours log every 100 steps, the peer every 300: ours' means integrated over the peer's
    windows (hand-computed), each row read as constant over its own steps."""
    write_run(tmp_path / "sac", {"env": "ant", "algo": "sac", "seeds": 2}, [
        {"env_steps": 0, "time/elapsed": 0.0},
        {"env_steps": 100, "time/elapsed": 1.0, "alpha/value": [1.0, 3.0]},
        {"env_steps": 200, "time/elapsed": 2.0, "alpha/value": [2.0, 4.0]},
        {"env_steps": 300, "time/elapsed": 3.0, "alpha/value": [6.0, 8.0], "eval/return": [1.0, 1.0]}])
    for seed, alpha in ((0, 3.0), (1, 5.0)):
        write_run(tmp_path / f"peer{seed}", {"env": "ant", "algo": "brax-sac", "seeds": 1, "seed": seed}, [
            {"env_steps": 0, "time/elapsed": 0.0, "eval/return": 0.0},
            {"env_steps": 150, "time/elapsed": 1.0, "alpha/value": alpha},
            {"env_steps": 300, "time/elapsed": 2.0, "alpha/value": alpha + 2, "eval/return": 1.0}])
    runs = [report.read_run(tmp_path / d) for d in ("sac", "peer0", "peer1")]
    report.label_variants(runs)
    means = report.window_means(runs[0], "alpha/value", [(0, 150), (150, 300), (250, 400)])
    np.testing.assert_allclose(means, [[4 / 3, 10 / 3], [14 / 3, 20 / 3], [6.0, 8.0]])  # 150-300: (50·2 + 100·6) / 150
    text = report.signals_table(runs, ["alpha/value"])
    assert "| brax-sac |" not in text  # the peer's row is what the others compare with
    # 0-150: ours (4/3 + 10/3) / 2 = 2.333 ± 1, the peer 4 ± 1: -41.7%, z = -1.667 / √2 = -1.2
    assert "| ant | sac | 0-150 | alpha/value | 2.333 ± 1 (2) | 4 ± 1 (2) | -41.7% | -1.2 |" in text
    assert "| ant | sac | 150-300 | alpha/value | 5.667 ± 1 (2) | 6 ± 1 (2) | -5.6% | -0.2 |" in text
