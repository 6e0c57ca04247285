"""``train.curriculum``: a world generator parameter moved through stages as training
succeeds, checked at construction, restored on resume and logged."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from swarmkit.apps.callbacks import Curriculum
from swarmkit.apps.train import CurriculumParams, TrainParams
from swarmkit.core.env import make_env
from swarmkit.core.errors import ConfigError
from swarmkit.core.registry import make_params
from tests.cli import swarmkit

PER_WORLD = [
    "world=random_columns",
    "world.layouts=per_world",
    "world.track=random",
    "world.n_columns=[0,40]",
    "reset=start",
]


@pytest.fixture(scope="module")
def env():
    return make_env([*PER_WORLD, "env.n_worlds=64"])


def stages(*values, promote_at: float = 0.75, window: int = 4, param: str = "n_columns"):
    return CurriculumParams(param, list(values), promote_at, window)


def test_promotion_follows_the_success_of_the_last_window(env):
    c = Curriculum(stages([0, 5], [10, 20], [30, 40]), env)
    assert c.stage == 0
    assert not c.record([True, False, True])  # 3 episodes: the window of 4 is not full
    assert c.success_rate() == pytest.approx(2 / 3)
    assert c.record([True])  # 3 of the last 4 succeeded: 0.75 reaches promote_at
    assert c.stage == 1 and c.success_rate() is None  # the new stage starts an empty window
    assert not c.record([False] * 4)
    assert not c.record([True, True])  # last 4: F F T T = 0.5
    assert c.record([True])  # F T T T = 0.75
    assert c.stage == 2
    assert not c.record([True] * 10)  # the last stage stays
    assert c.promotions == [[0, 0], [0, 1], [0, 2]]


def test_promote_at_zero_moves_on_at_every_full_window(env):
    c = Curriculum(stages([0, 5], [10, 20], [30, 40], promote_at=0.0, window=3), env)
    assert [c.record([False]) for _ in range(7)] == [False, False, True, False, False, True, False]


def test_the_layouts_drawn_after_a_promotion_use_the_new_stage(env):
    c = Curriculum(stages([0, 5], [30, 40], promote_at=1.0, window=2), env)
    env.reset()
    assert env.worlds.n_columns.max() <= 5
    assert env.worlds.columns.shape[1] == 40  # sized by the configured world.n_columns
    assert c.record([True, True])
    env.reset()
    counts = env.worlds.n_columns
    assert counts.min() >= 30 and counts.max() <= 40
    # Each world's columns keep the configured 1 m clearance from its track's starts.
    for w in range(4):
        cols = env.worlds.world_columns(w)
        gap = np.hypot(*(cols[:, None, :2] - env.worlds.starts[w, None, :, :2]).T) - cols[:, 2]
        assert gap.min() >= 1.0 - 1e-9
    # Evaluation envs are built from the config: the configured 0 to 40 columns.
    fresh = make_env([*PER_WORLD, "env.n_worlds=64"])
    assert fresh.world.params.n_columns == (0, 40)
    assert fresh.worlds.n_columns.min() < 30


def test_a_promotion_forgets_the_checkpoints_of_the_last_stage():
    env = make_env([*PER_WORLD, "env.n_worlds=8", "reset=checkpoint", "reset.p_save=1.0"])
    c = Curriculum(stages([0, 5], [30, 40], promote_at=0.0, window=1), env)
    env.reset_strategy.count[:] = 3  # as if three swarm states had been saved
    assert c.record([True])
    assert (env.reset_strategy.count == 0).all()


def test_random_track_parameters_move_too():
    env = make_env([*PER_WORLD, "env.n_worlds=32"])
    param = "random_track.n_waypoints"
    c = Curriculum(stages([1, 1], [3, 4], param=param, promote_at=0.0, window=1), env)
    env.reset()
    assert (env.worlds.n_waypoints == 1).all()
    assert c.record([False])
    env.reset()
    assert env.worlds.n_waypoints.min() == 3 and env.worlds.n_waypoints.max() == 4


@pytest.mark.parametrize(
    ("param", "value", "overrides", "message"),
    [
        ("n_trees", [1, 2], [], "'n_trees' is not a parameter of world 'random_columns'; allowed:"),
        ("area", [5, 5], [], "'area' is not drawn per layout by world 'random_columns'"),
        (
            "n_columns",
            [30, 60],
            [],
            "n_columns=[30, 60] draws up to 60 columns; the arrays hold 40",
        ),
        ("n_columns", [5, 2], [], "world.n_columns=(5, 2): a count >= 0, or [low, high]"),
        ("column_radius", [0.2, 0.3], ["world.layouts=shared"], "needs world.layouts=per_world"),
        ("random_track.spacing", 2.0, ["world.track=1"], "needs world.track=random"),
        ("random_track.turn", 30, [], "random_track has no field 'turn'"),
        (
            "random_track.n_waypoints",
            [2, 6],
            [],
            "holds up to 6 waypoints; the arrays hold 4",
        ),
        # 100 columns 12 m clear of a random track do not fit into the 20 x 20 m area.
        ("clearance", 12.0, ["world.n_columns=[100,100]"], "did not fit the area with clearance"),
    ],
)
def test_a_stage_the_world_cannot_hold_is_refused_at_construction(param, value, overrides, message):
    env = make_env([*PER_WORLD, "env.n_worlds=2", *overrides])
    with pytest.raises(ConfigError) as err:
        Curriculum(stages([0, 5] if param == "n_columns" else value, value, param=param), env)
    text = str(err.value)
    assert text.startswith("train.curriculum.stages[")
    assert message in text and "\n" not in text


def test_an_empty_or_bad_curriculum_is_refused_with_its_key():
    bad = {
        "stages": "train.curriculum.stages=[]: needs at least one stage",
        "promote_at": "train.curriculum.promote_at=1.5: a success rate in [0, 1]",
        "window": "train.curriculum.window=0: at least 1 episode",
    }
    values = {"stages": [], "promote_at": 1.5, "window": 0}
    for key, message in bad.items():
        cfg = {"param": "n_columns", "stages": [[1, 2]], key: values[key]}
        with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
            make_params(TrainParams, {"curriculum": cfg}, "train")


def test_a_resumed_run_restores_the_stage_of_its_checkpoint(env, tmp_path):
    params = stages([0, 5], [10, 20], [30, 40])
    saved = {"param": "n_columns", "stages": params.stages}
    saved["promotions"] = [[0, 0], [512, 1], [1536, 2]]
    (tmp_path / "curriculum.json").write_text(json.dumps(saved))
    c = Curriculum(params, env, tmp_path, timesteps=1024)
    assert c.stage == 1 and c.describe() == "stage 1 of 3, n_columns=[10, 20]"
    assert env.world.params.n_columns == (10, 20)
    c._on_training_start()  # training from step 1024 again drops the promotion at 1536
    kept = json.loads((tmp_path / "curriculum.json").read_text())
    assert kept["promotions"] == [[0, 0], [512, 1]]
    other = stages([0, 5], [10, 20])
    with pytest.raises(ConfigError, match="resume with the run's own curriculum"):
        Curriculum(other, env, tmp_path, timesteps=1024)


# -- through the CLI ------------------------------------------------------------------

TINY = [
    "+experiment=quickstart",
    "world=random_columns",
    "world.layouts=per_world",
    "world.track=random",
    "world.n_columns=[0,20]",
    "env.n_worlds=8",
    "env.n_agents=2",
    "env.max_steps=40",
    "algo.n_steps=32",
    "algo.batch_size=256",
    "algo.policy_net=[32,32]",
    "algo.value_net=[32,32]",
    "train.total_timesteps=2048",
    "train.eval_every=0",
    "train.record_every=0",
    "train.checkpoint_every=0",
    "train.progress=false",
]


def test_training_moves_through_the_stages_and_logs_them(tmp_path):
    # promote_at=0: every 4 finished training episodes move to the next stage.
    curriculum = "{param:n_columns,stages:[[0,2],[4,8],[10,20]],promote_at:0,window:4}"
    out = swarmkit("train", *TINY, f"train.curriculum={curriculum}", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("run directory: "))
    run_dir = Path(line.split(": ", 1)[1])
    saved = json.loads((run_dir / "curriculum.json").read_text())
    promotions = saved["promotions"]
    assert [s for _, s in promotions] == [0, 1, 2]
    assert 0 < promotions[1][0] < promotions[2][0] <= 2048
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(next((run_dir / "tb").iterdir())))
    acc.Reload()
    # Logged at the end of each rollout (8 worlds x 2 agents x 32 steps = 512 samples):
    # the stage of the last promotion at or before that step, and its midpoint.
    logged = [(e.step, e.value) for e in acc.Scalars("curriculum/stage")]
    assert [s for s, _ in logged] == [512, 1024, 1536, 2048]
    expected = [max(st for t, st in promotions if t <= step) for step, _ in logged]
    assert [v for _, v in logged] == expected and expected[-1] == 2
    midpoints = {0: 1.0, 1: 6.0, 2: 15.0}
    assert [e.value for e in acc.Scalars("curriculum/n_columns")] == [
        midpoints[s] for s in expected
    ]
    assert "curriculum/success" in acc.Tags()["scalars"]


def test_a_bad_curriculum_fails_in_one_line_before_training(tmp_path):
    out = swarmkit(
        "train", *TINY, "train.curriculum={param:n_columns,stages:[[0,2],[10,30]]}", cwd=tmp_path
    )
    assert out.returncode == 2
    assert out.stderr.strip() == (
        "error: train.curriculum.stages[1]: n_columns=[10, 30] draws up to 30 columns; the "
        "arrays hold 20, the upper bound of the configured world.n_columns=[0, 20]: raise it"
    )
