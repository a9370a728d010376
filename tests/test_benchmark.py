"""``tools/benchmark.py --quick``: one row of each kind, and the JSON names who is who."""

import json

import pytest

from conftest import load_tool


@pytest.mark.slow
def test_quick_rows_name_ours_the_peer_and_the_ceiling(tmp_path):
    benchmark = load_tool("benchmark")
    out = tmp_path / "bench.json"
    benchmark.main(["--quick", "--modes", "massive,peer", "--parallel", "2", "--out", str(out)])
    report = json.loads(out.read_text())
    assert report["device"]["platform"] == "cpu" and report["device"]["jax"]
    rows = {r["kind"]: r for r in report["results"]}
    assert set(rows) == {"env_only", "dea", "sac", "brax"}
    for kind in ("env_only", "dea", "sac", "brax"):
        assert rows[kind]["env"] == "cartpole-balance" and rows[kind]["parallel_envs"] == 2
        assert rows[kind]["env_steps_per_s"] > 0
    dea, sac, brax = rows["dea"], rows["sac"], rows["brax"]
    assert dea["ensemble_size"] == 10 and sac["ensemble_size"] == brax["ensemble_size"] == 2
    assert dea["compile_s"] > 0 and dea["updates_per_s"] > 0 and dea["replay_bytes"] > 0
    assert dea["ours_over_env_only"] == dea["env_steps_per_s"] / rows["env_only"]["env_steps_per_s"]
    assert brax["ours_n2_over_brax"] == sac["env_steps_per_s"] / brax["env_steps_per_s"]  # like for like
    assert dea["updates_per_s_total"] == dea["updates_per_s"]  # one seed
    assert report["total_s"] > 0


def test_interleaved_rows_take_their_repeats_in_turn():
    """Side-by-side rows share the machine's noise: each call warms once, then the repeats go
    A, B, A, B, ... and each row's median comes from its own timings."""
    benchmark = load_tool("benchmark")
    order = []
    calls = [lambda name=name: order.append(name) for name in "ab"]
    timings = benchmark.interleaved(calls, 3)
    assert order == ["a", "b"] + ["a", "b"] * 3
    assert [len(times) for _, times in timings] == [3, 3]
    row = benchmark.with_rates({"seeds": 2}, 1.5, [0.5, 0.25, 1.0], 100)
    assert row["chunk_s"] == 0.5 and row["compile_s"] == 1.0
    assert row["updates_per_s_per_seed"] == 200 and row["updates_per_s_total"] == 400
