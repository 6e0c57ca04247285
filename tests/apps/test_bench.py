"""``swarmkit bench``: the quick run writes a complete bench.json; no timing is asserted."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from swarmkit.apps.bench import Target, env_arrays, parse_args
from swarmkit.apps.cli import main
from swarmkit.core.env import make_env


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    assert main(["bench", "--quick", f"out={out}"]) == 0
    return json.loads(out.read_text())


def test_quick_bench_writes_every_section(quick_report):
    r = quick_report
    assert r["quick"] is True
    for key in ("machine", "simulation", "kernels", "jit", "ppo", "memory", "worlds", "targets"):
        assert key in r
    m = r["machine"]
    assert m["cores"] >= 1 and m["cpu"]
    assert set(m["versions"]) >= {"numpy", "numba", "torch", "stable-baselines3"}


def test_simulation_rows_cover_both_sensors_sizes_and_threads(quick_report):
    rows = quick_report["simulation"]
    sensors = {r["sensor"] for r in rows}
    assert sensors == {"full_state", "lidar"}
    for r in rows:
        assert r["agents"] == 4 * r["n_worlds"]
        assert r["agent_steps_per_s"] > 0 and r["load"] >= 0
        assert r["threads"] in (1, 2)
    lidar = [r for r in rows if r["sensor"] == "lidar"]
    assert {(r["n_rays"], r["n_sectors"]) for r in lidar} == {(60, 6)}
    assert {k["kernel"] for k in quick_report["kernels"]} == {
        "dynamics quadrotor",
        "sensor full_state",
        "sensor lidar",
    }


def test_jit_ppo_and_memory_sections(quick_report):
    j = quick_report["jit"]
    assert j["compile_cold_s"] is None  # skipped with --quick
    assert j["load_warm_s"] is not None and j["import_s"] > 0
    (ppo,) = quick_report["ppo"]
    assert ppo["algo"] == "ppo" and ppo["experiment"] == "quickstart"
    assert ppo["samples"] >= ppo["rollouts"] * ppo["agents"]
    shares = ppo["env_share"] + ppo["update_share"] + ppo["rollout_other_share"]
    assert shares == pytest.approx(1.0)
    for m in quick_report["memory"]:
        assert m["bytes_per_agent"] == pytest.approx(sum(m["by_array"].values()))


def test_per_world_layouts_are_timed_beside_the_shared_world(quick_report):
    w = quick_report["worlds"]
    # --quick: 1024 agents in 256 worlds of 4; the full bench takes 16384 in 4096.
    assert (w["agents"], w["n_worlds"]) == (1024, 256)
    assert w["overrides"] == {
        "shared": [],
        "per_world": ["world.layouts=per_world", "world.regenerate_every=1"],
        "shared layout, random tracks": ["world.track=random"],
        "per_world, random tracks": [
            "world.layouts=per_world",
            "world.regenerate_every=1",
            "world.track=random",
        ],
    }
    cases = w["cases"]
    rate = {name: c["agent_steps_per_s"] for name, c in cases.items()}
    assert w["ratio"] == pytest.approx(rate["per_world"] / rate["shared"])
    assert w["ratio_random_tracks"] == pytest.approx(
        rate["per_world, random tracks"] / rate["shared layout, random tracks"]
    )
    assert w["ratio_random_tracks_to_shared"] == pytest.approx(
        rate["per_world, random tracks"] / rate["shared"]
    )
    # Random actions crash quadrotors: worlds reset, and per_world draws at every reset.
    assert cases["per_world"]["world_resets_per_step"] > 0
    assert cases["per_world, random tracks"]["world_resets_per_step"] > 0
    assert w["layout_draw_us"] > 0 and w["track_draw_us"] > 0 and w["draws"] == 256
    assert w["track_draw_around_columns_us"] > 0 and w["columns_per_layout"] == 100
    # Each world's 100 columns of 5 doubles, shared by its 4 agents: 1000 B per agent.
    m = w["memory"]
    assert m["layouts"] == "per_world" and m["by_array"]["worlds.columns"] == 1000.0
    shared = next(r for r in quick_report["memory"] if r["sensor"] == "lidar")
    assert shared["layouts"] == "shared" and "worlds.columns" not in shared["by_array"]
    assert m["bytes_per_agent"] > shared["bytes_per_agent"] + 1000.0 - 1.0


def test_targets_have_verdicts(quick_report):
    verdicts = {t["target"].split(" [")[0]: t["verdict"] for t in quick_report["targets"]}
    # --quick stops at 4096 agents, so the 16384-agent target is not measured.
    assert verdicts["full-state sim, 2 threads, 16384 agents"] == "not measured"
    ratio = "LiDAR step with per-world layouts fresh at every reset / shared world"
    assert ratio in verdicts
    for v in verdicts.values():
        assert v == "met" or v == "not measured" or v.startswith("missed by ")


def test_verdict_wording():
    at_least = Target("rate", 100.0, "1/s", True)
    assert at_least.verdict(150.0) == "met"
    assert at_least.verdict(75.0) == "missed by 25%"
    assert at_least.verdict(99.6) == "missed by 0.4%"
    below = Target("share", 0.10, "", False)
    assert below.verdict(0.05) == "met"
    assert below.verdict(0.15) == "missed by 50%"
    assert below.verdict(None) == "not measured"


def test_memory_counts_state_once_and_skips_the_world():
    env = make_env(["env.n_worlds=8", "reset=start"])
    growing, fixed = env_arrays(env)
    # ctx.position is a view of env.state: counted once, under its first name.
    assert growing["env.state"] == env.state.nbytes
    assert env.world.esdf.values.nbytes not in {**growing, **fixed}.values()
    assert sum(growing.values()) / env.num_envs < 2048
    assert np.all(np.array(list(growing.values())) > 0)


def test_a_memory_of_frames_is_counted_per_agent():
    env = make_env(["env.n_worlds=8", "reset=start", "env.obs_frames=4", "env.obs_frame_every=5"])
    growing, _ = env_arrays(env)
    D = env.sensor.obs_dim
    # A ring of (4 - 1) x 5 + 1 = 16 frames and the 4 stacked, float32, for 32 agents.
    assert growing["history.ring"] == 8 * 4 * 16 * D * 4
    assert growing["history.stacked"] == 8 * 4 * 4 * D * 4


def test_checkpoint_pool_is_fixed_and_per_world_buffers_grow():
    base = ["env.n_worlds=8", "reset=checkpoint"]
    pool_growing, pool_fixed = env_arrays(make_env([*base, "reset.capacity=256"]))
    world_growing, world_fixed = env_arrays(
        make_env([*base, "reset.shared=false", "reset.capacity=8"])
    )
    # One pool: 1 waypoint x 256 checkpoints x 4 agents, each 23 doubles and one int32.
    assert pool_fixed["reset.state"] == 256 * 4 * 23 * 8
    assert pool_fixed["reset.wp_index"] == 256 * 4 * 4
    # Per world: 8 worlds x 1 waypoint x 8 checkpoints x 4 agents.
    assert world_growing["reset.state"] == 8 * 8 * 4 * 23 * 8
    assert world_growing["reset.wp_index"] == 8 * 8 * 4 * 4
    # Shared layouts keep no layout seed per checkpoint: one map, nothing to remember.
    buffers = {"reset.state", "reset.wp_index", "reset.count", "reset.next_slot"}
    assert buffers <= set(world_growing) and not buffers & set(pool_growing)
    assert buffers <= set(pool_fixed) and not buffers & set(world_fixed)
    assert set(world_growing) - set(pool_growing) == buffers


def test_args_split_flags_out_and_overrides(tmp_path):
    quick, out, overrides = parse_args(["--quick", f"out={tmp_path}", "world.seed=3"])
    assert quick and out == Path(tmp_path) / "bench.json" and overrides == ["world.seed=3"]


def test_bad_flag_and_bad_override_fail_in_one_line(capsys):
    assert main(["bench", "--fast"]) == 2
    assert "unknown flag" in capsys.readouterr().err
    assert main(["bench", "sensor=nope"]) == 2
    assert "sensor" in capsys.readouterr().err
