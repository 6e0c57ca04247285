"""The ``swarmkit`` console script: dispatch, plugin listing and bad-input handling."""

from __future__ import annotations

import json
import re
import time

from tests.cli import swarmkit


def test_help_lists_subcommands():
    out = swarmkit("--help")
    assert out.returncode == 0
    assert "plugins" in out.stdout and "config" in out.stdout


def test_every_subcommand_answers_help():
    # Hydra's own help for the commands it parses, a usage line for the others.
    assert "Configuration groups" in swarmkit("train", "--help").stdout
    for name, usage in [
        ("view", "usage: swarmkit view <file.rrd> [--web] [--bind ADDR]"),
        ("plugins", "usage: swarmkit plugins"),
        ("config", "usage: swarmkit config [overrides ...]"),
        ("bench", "usage: swarmkit bench [--quick] [out=bench.json] [overrides ...]"),
    ]:
        out = swarmkit(name, "--help")
        assert out.returncode == 0, out.stderr
        assert out.stdout.splitlines()[0] == usage


def test_plugins_lists_every_kind_with_its_package():
    out = swarmkit("plugins")
    assert out.returncode == 0, out.stderr
    rows = [line.split() for line in out.stdout.splitlines()[1:]]
    listed = {(r[0], r[1]): r[2] for r in rows}
    assert listed[("dynamics", "quadrotor")] == "swarmkit"
    assert ("sensor", "lidar") in listed
    assert ("world", "random_columns") in listed
    assert ("reward", "separation") in listed


def test_config_composes_experiment_overrides():
    out = swarmkit("config", "+experiment=lidar", "world.seed=3")
    assert out.returncode == 0, out.stderr
    assert "name: lidar" in out.stdout
    # The world block's seed line, whole: "seed: 30" must not pass for it.
    world = out.stdout.split("\nworld:\n", 1)[1]
    assert re.search(r"^  seed: 3$", world, flags=re.MULTILINE), world


def test_unknown_command_exits_2():
    out = swarmkit("fly")
    assert out.returncode == 2
    assert "unknown command 'fly'" in out.stderr


def test_bad_override_is_one_line_and_exit_2():
    out = swarmkit("config", "sensor=sonar")
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert "sonar" in lines[0] and "lidar" in lines[0]
    assert "Traceback" not in out.stderr


def test_full_error_shows_traceback():
    out = swarmkit("config", "sensor=sonar", env={"HYDRA_FULL_ERROR": "1"})
    assert out.returncode == 2
    assert "Traceback" in out.stderr


def test_a_damaged_experiment_file_is_one_line(tmp_path):
    experiments = tmp_path / "conf" / "experiment"
    experiments.mkdir(parents=True)
    (experiments / "cut.yaml").write_text("# @package _global_\nenv: {n_agents: [1, 2\n")
    (experiments / "empty.yaml").write_text("")
    searchpath = f"hydra.searchpath=[file://{tmp_path / 'conf'}]"
    out = swarmkit("config", searchpath, "+experiment=cut")
    assert out.returncode == 2
    (line,) = out.stderr.strip().splitlines()
    assert line.startswith("error: invalid YAML: while parsing a flow sequence in ")
    assert f'"{experiments / "cut.yaml"}", line 2' in line
    out = swarmkit("config", searchpath, "+experiment=empty")
    assert out.returncode == 2
    assert out.stderr == (
        "error: +experiment=empty: the experiment file is empty or does not start with "
        "`# @package _global_`, so none of its settings would apply\n"
    )


def test_an_evaluation_never_writes_into_a_folder_of_the_same_second(tmp_path):
    # Folders for the next 60 s are taken, as by evaluations started in those seconds:
    # this one gets a folder of its own beside them (<time>-2), and theirs stay as they were.
    base = tmp_path / "runs" / "eval"
    now = time.time()
    taken = [time.strftime("%Y-%m-%d_%H-%M-%S", time.localtime(now + s)) for s in range(60)]
    for name in taken:
        (base / name).mkdir(parents=True)
        (base / name / "eval.json").write_text('{"flown_by": "another evaluation"}')
    out = swarmkit(
        "eval", "controller=waypoint", "episodes=1", "env.max_steps=20",
        cwd=tmp_path,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    mine = [p for p in base.iterdir() if p.name not in taken]
    assert len(mine) == 1 and mine[0].name[:-2] in taken and mine[0].name.endswith("-2")
    assert json.loads((mine[0] / "eval.json").read_text())["episodes"]
    for name in taken:
        assert json.loads((base / name / "eval.json").read_text()) == {
            "flown_by": "another evaluation"
        }
