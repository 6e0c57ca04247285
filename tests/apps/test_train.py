"""``swarmkit train`` / ``swarmkit eval`` end to end through the CLI, on a tiny budget."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from tests.cli import swarmkit

TINY = [
    "+experiment=quickstart",
    "env.n_worlds=8",
    "env.n_agents=2",
    "algo.n_steps=32",
    "algo.batch_size=256",
    "algo.policy_net=[32,32]",
    "algo.value_net=[32,32]",
    "train.total_timesteps=2048",
    "train.eval_every=1024",
    "train.eval_episodes=4",
    "train.checkpoint_every=1024",
    "train.select_episodes=6",
    "train.progress=false",
]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    cwd = tmp_path_factory.mktemp("train")
    out = swarmkit("train", *TINY, cwd=cwd)
    assert out.returncode == 0, out.stderr[-3000:]
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("run directory: "))
    path = Path(line.split(": ", 1)[1])
    assert path.parent.parent == cwd / "runs"
    return path


def test_train_writes_config_checkpoints_logs_and_plots(run_dir):
    assert (run_dir / ".hydra" / "config.yaml").is_file()
    resolved = (run_dir / "config.yaml").read_text()
    assert "total_timesteps: 2048" in resolved and "${" not in resolved
    assert (run_dir / "final" / "model.zip").is_file() and (
        run_dir / "final" / "vecnormalize.pkl"
    ).is_file()
    assert (run_dir / "best" / "model.zip").is_file() and (
        run_dir / "best" / "vecnormalize.pkl"
    ).is_file()
    ckpts = sorted((run_dir / "checkpoints").glob("model_*_steps.zip"))
    assert (
        len(ckpts) == 2
        and len(list((run_dir / "checkpoints").glob("model_vecnormalize_*.pkl"))) == 2
    )
    pngs = list((run_dir / "plots").glob("paths_*.png"))
    assert len(pngs) == 2 and all(p.read_bytes()[:4] == b"\x89PNG" for p in pngs)
    # Flights recorded during training (the untrained policy and the last one).
    assert len(list((run_dir / "recordings").glob("flight_*.rrd"))) >= 2
    history = [json.loads(ln) for ln in (run_dir / "eval_history.jsonl").read_text().splitlines()]
    assert len(history) == 2 and all(h["episodes"] == 4 for h in history)
    # Both evaluated models were candidates, and the final model (at 2048 steps too, but
    # one PPO update after the last evaluation) is flown beside them on the same 6 fresh
    # episodes; best/ holds the best of the three.
    selection = json.loads((run_dir / "selection.json").read_text())
    assert selection["episodes"] == 6 and len(selection["options"]) == 3
    assert [(o["label"], o["timesteps"]) for o in selection["options"]][-1] == ("final", 2048)
    assert sorted(o["timesteps"] for o in selection["options"]) == [1024, 2048, 2048]
    best = json.loads((run_dir / "best" / "metrics.json").read_text())
    assert best["episodes"] == 6 and best["selected_from"] == selection["chosen"]
    assert best["success_rate"] == max(o["success_rate"] for o in selection["options"])
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(next((run_dir / "tb").iterdir())))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for term in ("progress", "collide", "separation", "cohesion", "velocity"):
        assert f"reward/{term}" in tags
    assert {"eval/success_rate", "time/fps", "rollout/ep_rew_mean"} <= tags


def test_resume_continues_the_step_count(run_dir):
    before = {
        p.relative_to(run_dir): p.stat().st_mtime_ns for p in run_dir.rglob("*") if p.is_file()
    }
    out = swarmkit("train", f"resume={run_dir}", "train.total_timesteps=3072", cwd=run_dir.parent)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "resuming" in out.stdout and "at 2048 steps" in out.stdout
    ckpts = sorted(
        int(p.name.split("_")[1]) for p in (run_dir / "checkpoints").glob("model_*_steps.zip")
    )
    assert ckpts[-1] == 3072
    # Nothing written by the first launch was replaced, except the final model.
    after = {
        p.relative_to(run_dir): p.stat().st_mtime_ns for p in run_dir.rglob("*") if p.is_file()
    }
    changed = {n.name for n in before if after.get(n) != before[n]}
    assert changed <= {
        "model.zip",
        "vecnormalize.pkl",
        "eval_history.jsonl",
        "metrics.json",
        "selection.json",
        "train.log",
    }
    assert (run_dir / ".hydra" / "overrides.yaml").read_text().count("resume=") == 0


def test_resume_trains_on_with_the_config_the_run_started_with(run_dir, tmp_path):
    import yaml

    # As if the experiment had been edited since the first launch: the run started with
    # 1024 steps more than it has trained, today's files give 2048, which it has done.
    run = _copy_run(run_dir, tmp_path)
    done = _checkpoints(run)[-1]
    config = yaml.safe_load((run / "config.yaml").read_text())
    assert config["train"]["total_timesteps"] == 2048 <= done
    config["train"]["total_timesteps"] = done + 1024
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    out = swarmkit("train", f"resume={run}", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"at {done} steps" in out.stdout and _checkpoints(run)[-1] == done + 1024
    (note,) = [ln for ln in out.stderr.splitlines() if ln.startswith("note: resume=")]
    assert f"train.total_timesteps (today 2048, trained {done + 1024})" in note


def test_a_checkpoint_path_flies_with_its_own_normalization(run_dir, tmp_path):
    from swarmkit.apps.runs import model_files
    from swarmkit.core.errors import ConfigError

    ckpt = run_dir / "checkpoints" / "model_1024_steps.zip"
    model, stats = model_files(run_dir, str(ckpt))
    assert (model, stats) == (ckpt, run_dir / "checkpoints" / "model_vecnormalize_1024_steps.pkl")
    assert model_files(run_dir, "latest")[1].name.startswith("model_vecnormalize_")
    # A model of this run copied away from its statistics is refused, not flown raw.
    apart = run_dir / "apart"
    apart.mkdir()
    try:
        lone = apart / "model.zip"
        lone.write_bytes(ckpt.read_bytes())
        with pytest.raises(ConfigError, match="no observation-normalization statistics"):
            model_files(run_dir, str(lone))
    finally:
        shutil.rmtree(apart)


def test_a_checkpoint_path_is_a_zip_of_the_run(run_dir, tmp_path):
    from swarmkit.apps.runs import model_files
    from swarmkit.core.errors import ConfigError

    outside = tmp_path / "model.zip"
    outside.write_bytes((run_dir / "final" / "model.zip").read_bytes())
    with pytest.raises(ConfigError) as exc:
        model_files(run_dir, str(outside))
    assert str(exc.value) == (
        f"checkpoint={outside}: {outside} lies outside the run directory {run_dir}; a run "
        "flies its own models (to fly another run's, give run=<that run's dir>)"
    )
    with pytest.raises(ConfigError) as exc:
        model_files(run_dir, str(run_dir / "final" / "vecnormalize.pkl"))
    assert str(exc.value) == (
        f"checkpoint={run_dir / 'final' / 'vecnormalize.pkl'}: not a .zip file; allowed: best, "
        f"final, latest or the path of a model .zip inside {run_dir}"
    )
    # A path that leaves the run through `..` or a link is outside too.
    sneaky = run_dir / "checkpoints" / ".." / ".." / outside.parent.name / "model.zip"
    link = run_dir / "elsewhere.zip"
    link.symlink_to(outside)
    try:
        for path in (sneaky, link):
            with pytest.raises(ConfigError, match="lies outside the run directory"):
                model_files(run_dir, str(path))
    finally:
        link.unlink()


def test_eval_of_the_run_writes_eval_json(run_dir):
    out = swarmkit("eval", f"run={run_dir}", "episodes=6", cwd=run_dir.parent)
    assert out.returncode == 0, out.stderr[-3000:]
    report = json.loads(next(run_dir.glob("eval/*/eval.json")).read_text())
    assert report["n_episodes"] == 6 and len(report["episodes"]) == 6
    assert sum(report["end_reasons"].values()) == 6
    # The rate is the share of episodes that ended in success, and the per-episode log
    # and the end-reason counts tell the same story.
    reasons = [e["end_reason"] for e in report["episodes"]]
    assert report["success_rate"] == reasons.count("success") / 6
    counted = {r: n for r, n in report["end_reasons"].items() if n}
    assert counted == {r: reasons.count(r) for r in set(reasons)}
    assert report["n_agents"] == 2


def test_eval_flies_the_config_the_run_trained_with(run_dir, tmp_path):
    import yaml

    # As if the experiment had been edited since the run: it trained 20-step episodes
    # (0.4 s), today's files give 600.
    run = _copy_run(run_dir, tmp_path)
    config = yaml.safe_load((run / "config.yaml").read_text())
    assert config["env"]["max_steps"] == 600 and config["env"]["dt"] == 0.02
    config["env"]["max_steps"] = 20
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    lengths = {}
    for extra in ([], ["env.max_steps=30"]):
        before = set(run.glob("eval/*/eval.json"))
        out = swarmkit("eval", f"run={run}", "episodes=4", *extra, cwd=tmp_path)
        assert out.returncode == 0, out.stderr[-3000:]
        (path,) = set(run.glob("eval/*/eval.json")) - before
        episodes = json.loads(path.read_text())["episodes"]
        lengths[tuple(extra)] = [round(e["time_s"] / 0.02) for e in episodes]
        drift = [ln for ln in out.stderr.splitlines() if ln.startswith("note: run=")]
        named = "env.max_steps (today 600, trained 20)"
        assert (named in drift[0]) if not extra else drift == []
    # No episode of a 0.4 s flight lands: every one flies to its step limit.
    assert lengths[()] == [20] * 4
    assert lengths[("env.max_steps=30",)] == [30] * 4  # a typed override wins


def test_eval_of_a_controller_on_an_easy_track_succeeds(tmp_path):
    out = swarmkit(
        "eval",
        "controller=waypoint",
        "world=empty",
        "world.track=line",
        "sensor=lidar",
        "reward.obstacle_avoidance.variant=lidar",
        "episodes=10",
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    report = json.loads(next(tmp_path.glob("runs/eval/*/eval.json")).read_text())
    assert report["success_rate"] == 1.0 and report["n_episodes"] == 10
    assert report["waypoint_pass_rate"] == [1.0]
    assert report["completion_time_s"]["mean"] > 0


def test_eval_needs_a_run_or_a_controller(tmp_path):
    out = swarmkit("eval", cwd=tmp_path)
    assert out.returncode == 2
    assert "run=<run dir>" in out.stderr and "controller=<name>" in out.stderr


def _trained_steps(run_dir: Path) -> int:
    from stable_baselines3 import PPO

    return PPO.load(str(run_dir / "final" / "model.zip"), device="cpu").num_timesteps


def _run_dir(out) -> Path:
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("run directory: "))
    return Path(line.split(": ", 1)[1])


def _train_tiny(tmp_path, total: int, *overrides: str):
    """The tiny run with a budget of ``total`` steps; asserts that it succeeded."""
    tiny = [a for a in TINY if not a.startswith("train.total_timesteps")]
    out = swarmkit("train", *tiny, f"train.total_timesteps={total}", *overrides, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    return out


def test_stop_success_ends_training_at_the_first_good_evaluation(tmp_path):
    # Any evaluation reaches a success rate of 0: training stops at the first, 1024 steps.
    out = _train_tiny(tmp_path, 8192, "train.stop_success=0")
    assert "stopping at 1024 steps: evaluation success" in out.stdout
    run_dir = _run_dir(out)
    assert len((run_dir / "eval_history.jsonl").read_text().splitlines()) == 1
    assert _trained_steps(run_dir) == 1024


def test_max_minutes_ends_training_on_the_clock(tmp_path):
    out = _train_tiny(tmp_path, 100000, "train.max_minutes=0.0001")
    assert "min of wall-clock time reached train.max_minutes=0.0001" in out.stdout
    assert _trained_steps(_run_dir(out)) < 100000


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("train.stop_success=1.5", "train.stop_success=1.5: a success rate in [0, 1] or null"),
        ("train.max_minutes=0", "train.max_minutes=0"),
        ("train.select_top=-1", "train.select_top=-1: must be 0 (off) or more"),
        ("train.select_episodes=0", "train.select_episodes=0: an integer from 1 to 4096"),
    ],
)
def test_bad_stopping_rules_are_refused(tmp_path, override, message):
    out = swarmkit("train", *TINY, override, cwd=tmp_path)
    assert out.returncode == 2
    assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1


def swarmkit_env(overrides: list[str]):
    from swarmkit.core.env import make_env

    return make_env([*overrides, "env.n_worlds=1"])


def test_eval_and_record_fly_without_the_training_margin(tmp_path):
    """A run's collision margin is dropped for a test flight unless typed again."""
    import yaml

    from swarmkit.apps.runs import TEST_OVERRIDES, expand_run

    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    trained = ["world.track=2", "env.collision_margin=0.05"]
    (run / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(trained))
    _, args = expand_run([f"run={run}", "seed=7"], "run", TEST_OVERRIDES)
    assert args == [*trained, "env.collision_margin=0", "seed=7", f"run={run}"]
    assert swarmkit_env(args[:-1]).collision_radius == 0.3
    _, args = expand_run([f"run={run}", "env.collision_margin=0.1"], "run", TEST_OVERRIDES)
    assert swarmkit_env(args[:-1]).collision_radius == pytest.approx(0.4)
    # Resuming a run keeps its margin.
    _, args = expand_run([f"resume={run}"], "resume")
    assert swarmkit_env(args[:-1]).collision_radius == pytest.approx(0.35)
    # The same for a margin the experiment sets for the track.
    (run / ".hydra" / "overrides.yaml").write_text(
        yaml.safe_dump(["+experiment=lidar", "world.track=3"])
    )
    _, args = expand_run([f"run={run}"], "run", TEST_OVERRIDES)
    assert swarmkit_env(args[:-1]).collision_radius == 0.3
    _, args = expand_run([f"resume={run}"], "resume")
    assert swarmkit_env(args[:-1]).collision_radius == pytest.approx(0.35)


def test_eval_reports_the_collision_radius_it_tested(tmp_path):
    easy = ["world=empty", "world.track=line", "sensor=lidar"]
    easy += ["reward.obstacle_avoidance.variant=lidar", "episodes=2"]
    out = swarmkit("eval", "controller=waypoint", *easy, "env.collision_margin=0.05", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    report = json.loads(next(tmp_path.glob("runs/eval/*/eval.json")).read_text())
    assert report["collision_radius_m"] == pytest.approx(0.35)
    assert "collision radius [m]" in out.stdout


def test_the_margin_schedule_is_linear_over_its_span():
    from swarmkit.apps.callbacks import MarginSchedule

    down = MarginSchedule(0.05, 0.0, [0.25, 0.75], total_timesteps=4000)
    margins = [down.margin_at(t) for t in (0, 1000, 1500, 2000, 3000, 4000)]
    assert margins == pytest.approx([0.05, 0.05, 0.0375, 0.025, 0.0, 0.0])
    step = MarginSchedule(0.0, 0.04, [0.5, 0.5], total_timesteps=100)
    assert [step.margin_at(t) for t in (50, 51)] == [0.0, 0.04]


def test_train_moves_the_margin_and_evaluates_at_the_final_one(tmp_path):
    # 8 worlds x 2 agents x 32 steps: rollouts of 512 samples start at 0, 512, 1024 and
    # 1536 steps, a quarter of the budget apart; the margin reaches 0 at half of it.
    out = _train_tiny(
        tmp_path,
        2048,
        "env.collision_margin=0.05",
        "train.collision_margin_final=0",
        "train.collision_margin_span=[0,0.5]",
    )
    run_dir = _run_dir(out)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(next((run_dir / "tb").iterdir())))
    acc.Reload()
    logged = [(e.step, e.value) for e in acc.Scalars("train/collision_margin")]
    assert [s for s, _ in logged] == [512, 1024, 1536, 2048]
    assert [v for _, v in logged] == pytest.approx([0.05, 0.025, 0.0, 0.0])
    history = [json.loads(ln) for ln in (run_dir / "eval_history.jsonl").read_text().splitlines()]
    assert [h["collision_radius_m"] for h in history] == pytest.approx([0.3, 0.3])
    best = json.loads((run_dir / "best" / "metrics.json").read_text())
    assert best["collision_radius_m"] == pytest.approx(0.3)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("train.collision_margin_final=-0.1", "train.collision_margin_final=-0.1: a margin >= 0"),
        (
            "train.collision_margin_span=[0.6,0.2]",
            "train.collision_margin_span=[0.6, 0.2]: [begin, end]: fractions of total_timesteps",
        ),
    ],
)
def test_a_bad_margin_schedule_is_refused(tmp_path, override, message):
    out = swarmkit("train", *TINY, override, cwd=tmp_path)
    assert out.returncode == 2
    assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1


# -- faults ------------------------------------------------------------------------


def one_line(out) -> str:
    assert out.returncode == 2, out.stdout[-2000:] + out.stderr[-2000:]
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    return lines[0]


def _copy_run(run_dir: Path, into: Path) -> Path:
    """The run's models, checkpoints and records, without its logs and pictures."""
    copy = into / "run"
    shutil.copytree(run_dir, copy, ignore=shutil.ignore_patterns("tb", "recordings", "plots"))
    return copy


def _checkpoints(run: Path) -> list[int]:
    return sorted(
        int(p.name.split("_")[1]) for p in (run / "checkpoints").glob("model_*_steps.zip")
    )


def _every_file_is_whole(run: Path) -> None:
    """Each file a later command reads parses; temporary leftovers are hidden files."""
    import pickle

    import yaml

    from tests.apps.test_recording import verify

    for p in run.rglob("*"):
        if not p.is_file() or p.name.startswith(".") or "tb" in p.relative_to(run).parts:
            continue
        if p.suffix == ".json":
            json.loads(p.read_text())
        elif p.suffix == ".jsonl":
            [json.loads(line) for line in p.read_text().splitlines()]
        elif p.suffix == ".yaml":
            yaml.safe_load(p.read_text())
        elif p.suffix == ".zip":
            with zipfile.ZipFile(p) as z:
                assert z.testzip() is None, p
        elif p.suffix == ".pkl":
            pickle.loads(p.read_bytes())
        elif p.suffix == ".rrd":
            assert verify(p).returncode == 0, p


def test_a_killed_training_resumes_from_its_newest_checkpoint(tmp_path):
    """kill -9 mid-run; a second training is kept out while the first lives; the resumed
    run goes on from the newest checkpoint and ends with a whole best/."""
    tiny = [a for a in TINY if not a.startswith(("train.total_timesteps", "train.eval_every"))]
    log = tmp_path / "first.log"
    args = ["train.total_timesteps=1000000", "train.eval_every=2048", "train.record_every=4"]
    with open(log, "w") as f:
        first = subprocess.Popen(
            [sys.executable, "-m", "swarmkit.apps.cli", "train", *tiny, *args],
            cwd=tmp_path,
            stdout=f,
            stderr=subprocess.STDOUT,
            env={k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"},
        )
    try:
        # Hydra picks the folder; it is the one that gets a lock file.
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline:
            found = [p.parent for p in tmp_path.glob("runs/train/*/train.lock")]
            if found and 2048 in _checkpoints(found[0]):
                run = found[0]
                break
            assert first.poll() is None, log.read_text()[-3000:]
            time.sleep(0.5)
        else:
            pytest.fail("no checkpoint at 2048 steps within 10 minutes")
        second = swarmkit("train", f"resume={run}", cwd=tmp_path)
        assert one_line(second) == (
            f"error: run directory {run} is in use by the training of pid {first.pid} "
            "(train.lock); wait for it to end or stop it"
        )
        assert list(run.glob(".hydra-resume-*")) == []
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    newest = _checkpoints(run)[-1]
    _every_file_is_whole(run)
    assert (run / "train.lock").read_text() == f"{first.pid}\n"  # the dead owner's
    # One more checkpoint interval after the newest checkpoint, then the run ends.
    out = swarmkit("train", f"resume={run}", f"train.total_timesteps={newest + 1024}", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"resuming {run} from model_{newest}_steps.zip at {newest} steps" in out.stdout
    assert _checkpoints(run)[-1] == newest + 1024
    assert _trained_steps(run) == newest + 1024
    assert not (run / "train.lock").exists()
    selection = json.loads((run / "selection.json").read_text())
    best = json.loads((run / "best" / "metrics.json").read_text())
    assert best["selected_from"] == selection["chosen"] and best["episodes"] == 6
    _every_file_is_whole(run)
    done = swarmkit("eval", f"run={run}", "episodes=2", cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]


def test_a_damaged_model_or_statistics_file_is_one_line(run_dir, tmp_path):
    run = _copy_run(run_dir, tmp_path)
    model = run / "best" / "model.zip"
    model.write_bytes(model.read_bytes()[:1000])
    out = swarmkit("eval", f"run={run}", "episodes=2", cwd=tmp_path)
    assert one_line(out).startswith(f"error: checkpoint=best: cannot load the model {model}: "), (
        out.stderr
    )
    from swarmkit.apps.runs import load_stats
    from swarmkit.core.env import make_env
    from swarmkit.core.errors import ConfigError

    stats = run / "final" / "vecnormalize.pkl"
    stats.write_bytes(stats.read_bytes()[:100])
    with pytest.raises(ConfigError) as exc:
        load_stats(stats, make_env(TINY), "checkpoint=final")
    assert str(exc.value).startswith(
        f"checkpoint=final: cannot load the normalization statistics {stats}: "
    )


def test_resume_names_a_damaged_checkpoint(run_dir, tmp_path):
    run = _copy_run(run_dir, tmp_path)
    newest = run / "checkpoints" / f"model_{_checkpoints(run)[-1]}_steps.zip"
    newest.write_bytes(b"PK\x03\x04 cut short")
    out = swarmkit("train", f"resume={run}", cwd=tmp_path)
    assert one_line(out).startswith(f"error: resume={run}: cannot load the model {newest}: ")


def test_a_damaged_run_config_is_one_line(run_dir, tmp_path):
    run = _copy_run(run_dir, tmp_path)
    (run / "config.yaml").write_text("env: {n_agents: 2\n")
    for command in (["eval", f"run={run}", "episodes=2"], ["train", f"resume={run}"]):
        line = one_line(swarmkit(*command, cwd=tmp_path))
        assert line.startswith(f"error: {run / 'config.yaml'}: not readable YAML (")
    (run / "config.yaml").write_text("- a list\n")
    line = one_line(swarmkit("eval", f"run={run}", "episodes=2", cwd=tmp_path))
    assert line == f"error: {run / 'config.yaml'}: expected a mapping, got list"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "is empty; it may have been cut short"),
        (b"- +experiment=quickstart\n- 'env.n_", "is not valid YAML (ScannerError: "),
        (b"seed: 3\n", "is not a list of overrides"),
    ],
)
def test_a_damaged_run_record_is_one_line(tmp_path, content, message):
    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    record = run / ".hydra" / "overrides.yaml"
    record.write_bytes(content)
    out = swarmkit("eval", f"run={run}", cwd=tmp_path)
    assert one_line(out).startswith(f"error: run={run}: {record} {message}")


def test_a_policy_of_four_that_sees_three_neighbours_flies_a_swarm_of_eight(tmp_path):
    # LiDAR: 15 + 3 x 3 neighbours + 6 sectors = 30 values, whatever the swarm's size.
    out = _train_tiny(
        tmp_path, 1024, "env.n_agents=4", "sensor.n_neighbours=3", "train.eval_every=0",
        "train.record_every=0", "train.checkpoint_every=0",
    )  # fmt: skip
    run_dir = _run_dir(out)
    from stable_baselines3 import PPO

    model = PPO.load(str(run_dir / "final" / "model.zip"), device="cpu")
    assert model.observation_space.shape == (30,)
    done = swarmkit(
        "eval", f"run={run_dir}", "checkpoint=final", "env.n_agents=8", "episodes=2",
        cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(next(run_dir.glob("eval/*/eval.json")).read_text())
    assert report["n_agents"] == 8 and report["n_episodes"] == 2
    assert all(len(e["waypoints_passed"]) == 8 for e in report["episodes"])
    # Seeing every other agent, eight agents observe 15 + 3 x 7 + 6 = 42 values.
    refused = swarmkit(
        "eval", f"run={run_dir}", "checkpoint=final", "env.n_agents=8",
        "sensor.n_neighbours=null", "episodes=2", cwd=tmp_path,
    )  # fmt: skip
    assert refused.returncode == 2
    assert "observes 30 values but this env gives 42 (expected 30, got 42)" in refused.stderr


def test_a_new_training_into_a_folder_in_use_is_refused_before_hydra_writes(tmp_path):
    from swarmkit.apps.train import train_command
    from swarmkit.core.errors import ConfigError

    run = tmp_path / "mine"
    run.mkdir()
    script = (
        "import sys, time\n"
        "from swarmkit.core.files import pid_lock\n"
        "with pid_lock(sys.argv[1]):\n"
        "    print('held', flush=True); time.sleep(120)\n"
    )
    holder = subprocess.Popen(
        [sys.executable, "-c", script, str(run / "train.lock")], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline() == "held\n"
        with pytest.raises(ConfigError) as exc:
            train_command([*TINY, f"hydra.run.dir={run}"])
        assert str(exc.value) == (
            f"run directory {run} is in use by the training of pid {holder.pid} (train.lock); "
            "wait for it to end or stop it"
        )
        assert sorted(p.name for p in run.iterdir()) == ["train.lock"]  # no .hydra/ written
    finally:
        holder.kill()
        holder.wait()
