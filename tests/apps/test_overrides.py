"""Overrides a command would replace or never read are refused: one line, exit 2."""

from __future__ import annotations

import pytest
import yaml

from swarmkit.apps.overrides import refuse_algo_changes, refuse_unhonoured
from swarmkit.core.errors import ConfigError
from tests.cli import swarmkit

EASY = [
    "world=empty",
    "world.track=line",
    "sensor=lidar",
    "reward.obstacle_avoidance.variant=lidar",
]


def one_line(out) -> str:
    assert out.returncode == 2, out.stdout[-2000:] + out.stderr[-2000:]
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    return lines[0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["eval", "controller=waypoint", *EASY, "env.n_worlds=0"],
            "error: env.n_worlds=0: swarmkit eval cannot honour it: eval flies one world per "
            "episode; set episodes=N",
        ),
        (
            ["record", "controller=waypoint", *EASY, "env.n_worlds=-5"],
            "error: env.n_worlds=-5: swarmkit record cannot honour it: record flies one world "
            "per episode, up to 16 at once; set episodes=N",
        ),
        (
            ["eval", "controller=waypoint", *EASY, "reset=checkpoint"],
            "error: reset=checkpoint: swarmkit eval cannot honour it: in eval every episode "
            "starts at the track's start (reset=start), the same for every policy",
        ),
        (
            ["train", "+typo_key=1"],
            "error: +typo_key=1: 'typo_key' is not a swarmkit setting, so nothing would read "
            "it; the top-level keys are algo, checkpoint, controller, dynamics, env, episodes, "
            "experiment, out, per_track, policy, reset, resume, reward, run, seed, sensor, "
            "train, world",
        ),
    ],
)
def test_unhonoured_overrides_are_refused(tmp_path, args, message):
    out = swarmkit(*args, cwd=tmp_path)
    assert one_line(out) == message
    assert not (tmp_path / "runs").exists()  # refused before Hydra made a folder


@pytest.mark.parametrize(
    ("command", "override", "why"),
    [
        ("eval", "reset.p_save=0.5", "in eval every episode starts at the track's start"),
        ("eval", "algo.n_epochs=3", "eval it flies a trained policy or a controller"),
        ("eval", "train.total_timesteps=5", "eval it flies a trained policy or a controller"),
        ("eval", "out=x.rrd", "eval writes eval.json into its own folder"),
        ("eval", "resume=/tmp/run", "eval does not train; give run=<run dir>"),
        ("record", "sensor.full_scan=false", "recordings trace every ray to its return"),
        ("record", "reset=random_along_track", "in a recording every episode starts"),
        ("train", "controller=waypoint", "train learns a policy; eval and record fly"),
        ("train", "checkpoint=latest", "a resumed run goes on from its newest checkpoint"),
        ("train", "episodes=10", "train's evaluations fly train.eval_episodes"),
        ("train", "run=/tmp/run", "train does not fly a run; continue one with resume="),
        ("train", "out=x.rrd", "out= names the file of swarmkit record"),
        ("config", "++typo_key=1", None),
    ],
)
def test_each_rule_names_the_override_and_why(command, override, why):
    with pytest.raises(ConfigError) as exc:
        refuse_unhonoured(command, [override])
    if why is None:
        assert str(exc.value).startswith(f"{override}: 'typo_key' is not a swarmkit setting")
    else:
        assert str(exc.value).startswith(f"{override}: swarmkit {command} cannot honour it: {why}")


@pytest.mark.parametrize(
    ("command", "overrides"),
    [
        ("eval", ["reset=start", "episodes=7", "seed=3", "env.collision_margin=0.05", "-m"]),
        ("record", ["sensor.full_scan=true", "out=a.rrd", "+world.tracks.t={waypoints:[]}"]),
        ("train", ["+experiment=lidar", "algo.n_epochs=3", "env.n_worlds=16", "~train.x"]),
        ("config", ["+per_track.x=1", "hydra.job.name=x", "seed=1,2"]),
    ],
)
def test_what_a_command_honours_passes(command, overrides):
    refuse_unhonoured(command, overrides)


def test_a_multirun_fails_like_a_single_run(tmp_path):
    out = swarmkit("eval", "-m", "controller=waypoint", "sensor=sonar", cwd=tmp_path)
    assert one_line(out).startswith("error: In 'config': Could not find 'sensor/sonar'")
    # A bad value inside a sweep, not its first, is found too.
    out = swarmkit("eval", "-m", "controller=waypoint", "sensor=lidar,sonar", cwd=tmp_path)
    assert one_line(out).startswith("error: In 'config': Could not find 'sensor/sonar'")
    assert not (tmp_path / "runs").exists()


def _run_dir(tmp_path, overrides: list[str]):
    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(overrides))
    return run


def test_resume_refuses_algo_settings_the_checkpoint_keeps(tmp_path):
    run = _run_dir(tmp_path, ["+experiment=quickstart", "algo.n_epochs=3"])
    out = swarmkit("train", f"resume={run}", "algo.n_epochs=10", "algo.ent_coef=0.01", cwd=tmp_path)
    assert one_line(out) == (
        f"error: resume={run}: algo.ent_coef, algo.n_epochs cannot change in a resumed run "
        "(the checkpoint keeps the settings it trained with); only algo.learning_rate, "
        "algo.learning_rate_final, algo.device can; start a new run to change the others"
    )
    run_args = ["+experiment=quickstart", "algo.n_epochs=3"]
    # The learning rate and the device apply; a value equal to the run's is no change.
    refuse_algo_changes(run_args, ["algo.learning_rate=1e-4", "algo.device=cpu"], run)
    refuse_algo_changes(run_args, ["algo.n_epochs=3", "train.total_timesteps=10"], run)
    with pytest.raises(ConfigError) as exc:
        refuse_algo_changes(run_args, ["algo=ppo_thesis"], run)
    # Every setting that differs, except n_epochs: the run's own algo.n_epochs=3 holds.
    changed = str(exc.value).split(": ", 1)[1].split(" cannot change")[0]
    assert changed == (
        "algo.batch_size, algo.log_std_init, algo.n_steps, algo.normalize_obs, "
        "algo.normalize_reward, algo.policy_net, algo.value_net"
    )


def test_resume_keeps_its_own_directory(tmp_path):
    run = _run_dir(tmp_path, ["+experiment=quickstart"])
    out = swarmkit("train", f"resume={run}", "hydra.run.dir=elsewhere", cwd=tmp_path)
    assert one_line(out) == (
        "error: hydra.run.dir=elsewhere: swarmkit train cannot honour it: a resumed run goes "
        "on in its own directory"
    )
