"""The held-out suite: every case flown on the same seeded episodes, one report."""

from __future__ import annotations

import json

import pytest
import yaml

from swarmkit.apps.suite import load_suite, standard_error
from tests.cli import swarmkit

LIDAR = ["sensor=lidar", "reward.obstacle_avoidance.variant=lidar"]


def test_the_shipped_suite_lists_every_held_out_case():
    episodes, common, cases = load_suite("heldout")
    assert episodes == 100 and common == ["seed=0"]
    assert len(cases) == 1 + 4 + 10 + 2 + 1
    assert "world.layout_seed=1000000000" in cases["columns"]
    assert "env.n_agents=16" in cases["columns_16_agents"]
    assert "world.track=7" in cases["forest_track_7"]
    assert "world=mesh" in cases["mesh_forest"]


def test_standard_error_of_a_success_rate():
    assert standard_error(0.9, 100) == pytest.approx(0.03)
    assert standard_error(1.0, 100) == 0.0


def test_a_suite_flies_every_case_on_the_same_episodes(tmp_path):
    suite = tmp_path / "two.yaml"
    held = ["world.layouts=per_world", "world.track=random", "world.layout_seed=1000000000"]
    suite.write_text(
        yaml.safe_dump(
            {
                "episodes": 3,
                "seed": 0,
                "cases": {
                    "columns": {"overrides": ["world=random_columns", *held]},
                    "line": {"overrides": ["world=empty", "world.track=line"]},
                },
            }
        )
    )
    runs = []
    for _ in range(2):
        out = swarmkit(
            "eval", "controller=waypoint", *LIDAR, f"suite={suite}", "env.max_steps=200",
            cwd=tmp_path,
        )  # fmt: skip
        assert out.returncode == 0, out.stderr[-3000:]
        assert "columns" in out.stdout and "line" in out.stdout
        runs.append(sorted(tmp_path.glob("runs/eval/*_two/eval.json"))[-1])
    a, b = (json.loads(p.read_text()) for p in runs)
    assert a["flown_by"] == "controller waypoint" and set(a["cases"]) == {"columns", "line"}
    cols = a["cases"]["columns"]
    assert cols["n_episodes"] == 3
    assert [e["layout_seed"] for e in cols["episodes"]] == [10**9, 10**9 + 1, 10**9 + 2]
    assert a["cases"]["line"]["episodes"][0]["track"] == "line"
    # The same seeded episodes both times: the same tracks and the same outcomes.
    assert a["cases"]["columns"]["episodes"] == b["cases"]["columns"]["episodes"]


def test_a_bad_suite_is_one_line_and_exit_2(tmp_path):
    out = swarmkit("eval", "controller=waypoint", "suite=nonesuch", cwd=tmp_path)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "error: suite=nonesuch: unknown suite; one of heldout or a .yaml path"
    ]


def test_a_case_naming_a_missing_mesh_fails_before_any_case_flies(tmp_path):
    suite = tmp_path / "late.yaml"
    cases = {
        "line": {"overrides": ["world=empty", "world.track=line"]},
        "mesh": {"overrides": ["world=mesh", "world.path=no/forest.obj", "world.track=random"]},
    }
    suite.write_text(yaml.safe_dump({"episodes": 2, "seed": 0, "cases": cases}))
    out = swarmkit("eval", "controller=waypoint", *LIDAR, f"suite={suite}", cwd=tmp_path)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "error: suite case 'mesh': world.path='no/forest.obj': mesh file not found"
    ]
    assert "line: success" not in out.stdout  # the first case was not flown


def test_a_case_flies_the_suites_world_whatever_the_run_trained_on():
    from swarmkit.apps.suite import episodes_of_case

    _, common, cases = load_suite("heldout")
    # `generalize` trains on 80 to 120 columns with 0.1 m start noise: a forest case must
    # not inherit the column count (the forest has no such parameter), and the column
    # case flies its own 100 columns, as a controller does.
    run = ["+experiment=generalize"]
    forest, _ = episodes_of_case(run, common, cases["forest_track_3"])
    columns, _ = episodes_of_case(run, common, cases["columns"])
    alone, _ = episodes_of_case(["controller=boids"], common, cases["columns"])
    assert "n_columns" not in forest["world"] and str(forest["world"]["track"]) == "3"
    assert columns["world"] == alone["world"] and columns["world"]["n_columns"] == 100
    assert columns["env"]["start_jitter"] == alone["env"]["start_jitter"] == 0.0
    # The policy's side stays the run's: 12 sectors in point form, three neighbours.
    assert (columns["sensor"]["n_sectors"], columns["sensor"]["sector_obs"]) == (12, "point")
    assert columns["sensor"]["n_neighbours"] == 3 and alone["sensor"]["name"] == "full_state"
    assert forest["world"]["name"] == "forest"


def test_a_run_flies_every_case_with_the_sensor_it_trained_with(tmp_path):
    import yaml

    from swarmkit.apps.export import Trained
    from swarmkit.apps.suite import episodes_of_case
    from swarmkit.core.config import compose
    from swarmkit.core.env import to_plain

    # A `generalize` run made before its experiment gave 12 sectors, a waypoint range and
    # the heading frame: its record says 6 sectors and has no waypoint_range or frame.
    run = ["+experiment=generalize", "seed=1"]
    config = to_plain(compose(run))
    config["sensor"]["n_sectors"] = 6
    del config["sensor"]["waypoint_range"], config["sensor"]["frame"]
    # Nor had the env a memory of frames: a run without the setting flies its default, 1.
    del config["env"]["obs_frames"], config["env"]["obs_frame_every"]
    (tmp_path / ".hydra").mkdir()
    (tmp_path / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(run))
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(config))
    _, common, cases = load_suite("heldout")
    trained = Trained.of_run(tmp_path)
    flown, drift = episodes_of_case(run, common, cases["columns"], trained)
    assert drift.startswith(f"note: run={tmp_path} flies the config it trained with (")
    assert flown["sensor"]["n_sectors"] == 6 and "waypoint_range" not in flown["sensor"]
    assert "sensor.n_sectors (today 12, trained 6)" in drift
    assert "sensor.waypoint_range (today 8.0, trained without it)" in drift
    assert "frame" not in flown["sensor"]  # the sensor's default: the world frame
    assert "sensor.frame (today 'heading', trained without it)" in drift
    assert "obs_frame" not in drift  # today's files give the default the run flies
    assert flown["world"]["n_columns"] == 100  # the case's world, as for every flyer
    # A typed override is the user's: it flies, and no note names it.
    flown, drift = episodes_of_case(
        [*run, "sensor.n_sectors=12"], common, cases["columns"], trained
    )
    assert flown["sensor"]["n_sectors"] == 12 and "n_sectors" not in drift
    assert "waypoint_range" in drift


def test_world_settings_typed_with_a_suite_are_refused(tmp_path):
    out = swarmkit("eval", "controller=waypoint", "suite=heldout", "world.seed=3", cwd=tmp_path)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "error: world.seed=3: swarmkit eval cannot honour it: a suite's cases set the world "
        "and the starts they fly; write a case for it"
    ]


def test_a_run_trained_with_rewind_resets_flies_the_suite_from_the_starts(tmp_path):
    from swarmkit.apps.export import Trained
    from swarmkit.apps.runs import TEST_OVERRIDES, TRAINING_ONLY, expand_run
    from swarmkit.apps.suite import episodes_of_case
    from swarmkit.core.config import compose
    from swarmkit.core.env import to_plain

    # Its training episodes restarted before crashes; the suite's cases start at the
    # track's start, where `reset.p_rewind` has no meaning and is not replayed.
    run = ["+experiment=generalize", "seed=1", "reset=rewind", "reset.p_rewind=1.0"]
    (tmp_path / ".hydra").mkdir()
    (tmp_path / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(run))
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(to_plain(compose(run))))
    run_dir, rest = expand_run([f"run={tmp_path}"], "run", TEST_OVERRIDES, TRAINING_ONLY)
    assert rest == ["+experiment=generalize", "seed=1", *TEST_OVERRIDES, f"run={tmp_path}"]
    _, common, cases = load_suite("heldout")
    for case in ("columns", "thesis_track_3", "mesh_forest"):
        flown, _ = episodes_of_case(rest, common, cases[case], Trained.of_run(run_dir))
        assert flown["reset"] == {"name": "start"}
        assert flown["sensor"]["n_sectors"] == 12  # the rest of the run's config flies

def test_a_run_older_than_a_setting_it_would_fly_otherwise_today_gets_a_note(tmp_path):
    """Where today's files give a run's experiment a memory of 3 frames, a run recorded
    without the setting flies 1, and the note says so."""
    import yaml

    from swarmkit.apps.export import Trained
    from swarmkit.apps.suite import episodes_of_case
    from swarmkit.core.config import compose
    from swarmkit.core.env import to_plain

    run = ["+experiment=generalize", "env.obs_frames=3"]
    config = to_plain(compose(run))
    del config["env"]["obs_frames"]
    (tmp_path / ".hydra").mkdir()
    (tmp_path / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(run))
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(config))
    _, common, cases = load_suite("heldout")
    flown, drift = episodes_of_case(run, common, cases["columns"], Trained.of_run(tmp_path))
    assert "obs_frames" not in flown["env"]
    assert "env.obs_frames (today 3, trained without it)" in drift
    assert "obs_frame_every" not in drift  # recorded, and the same
