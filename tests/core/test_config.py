"""Config composition through the public ``swarmkit.compose``."""

from __future__ import annotations

from pathlib import Path

import pytest
from omegaconf import OmegaConf

import swarmkit
from swarmkit.core.errors import ConfigError

CONF = Path(__file__).resolve().parents[2] / "conf"


def test_defaults_select_one_plugin_per_group():
    cfg = swarmkit.compose([])
    assert cfg.dynamics.name == "quadrotor"
    assert cfg.sensor.name == "full_state"
    assert cfg.world.name == "random_columns"
    assert cfg.env.n_agents == 4
    assert cfg.env.dt == 0.02


def test_group_choice_and_value_override():
    cfg = swarmkit.compose(["sensor=lidar", "world.seed=3", "env.n_agents=3"])
    assert cfg.sensor.name == "lidar"
    assert cfg.world.seed == 3
    assert cfg.env.n_agents == 3


def test_reward_terms_are_a_named_mapping():
    cfg = swarmkit.compose(["reward.separation.weight=-2", "~reward.cohesion"])
    assert cfg.reward.separation.weight == -2
    assert "cohesion" not in cfg.reward
    assert "progress" in cfg.reward


@pytest.mark.parametrize("path", sorted((CONF / "experiment").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_experiment_composes(path):
    assert path.read_text().startswith("# @package _global_")
    cfg = swarmkit.compose([f"+experiment={path.stem}"])
    own = OmegaConf.load(path)
    # Every group the file picks is the one composed ...
    for entry in own.get("defaults", []):
        if isinstance(entry, str):
            continue
        for key, choice in entry.items():
            group = key.removeprefix("override /")
            assert cfg[group].name == choice, (group, choice)
    # ... and every plain value it sets is the composed value, not a default's.
    checked = 0
    for dotted, value in _leaves(OmegaConf.to_container(own, resolve=False)):
        if dotted.startswith(("defaults", "per_track")) or (
            isinstance(value, str) and "${" in value
        ):
            continue
        assert OmegaConf.select(cfg, dotted) == value, dotted
        checked += 1
    assert checked >= 1


def _leaves(tree, prefix=""):
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from _leaves(value, f"{prefix}{key}.")
    else:
        yield prefix[:-1], tree


def test_bad_override_is_one_clear_error():
    with pytest.raises(ConfigError) as err:
        swarmkit.compose(["dynamics=warp_drive"])
    message = str(err.value)
    assert "warp_drive" in message and "quadrotor" in message
    assert "\n" not in message


def test_config_files_have_no_experiment_default():
    # `+experiment=NAME` only works while config.yaml does not list experiment.
    import yaml

    defaults = yaml.safe_load((CONF / "config.yaml").read_text())["defaults"]
    groups = {next(iter(d)) if isinstance(d, dict) else d for d in defaults}
    assert "experiment" not in groups
    assert {"dynamics", "sensor", "world", "reward", "reset"} <= groups


@pytest.mark.parametrize(
    ("experiment", "track", "steps", "margin"),
    [
        ("lidar", 1, 40_000_000, 0.0),
        ("lidar", 3, 60_000_000, 0.05),
        ("lidar", 4, 80_000_000, 0.05),
        ("full_state", 2, 24_000_000, 0.0),
    ],
)
def test_the_thesis_experiments_set_each_tracks_budget_and_margin(experiment, track, steps, margin):
    cfg = swarmkit.compose([f"+experiment={experiment}", f"world.track={track}"])
    assert cfg.train.total_timesteps == steps and cfg.env.collision_margin == margin
    typed = ["train.total_timesteps=1000", "env.collision_margin=0.01", f"world.track={track}"]
    cfg = swarmkit.compose([f"+experiment={experiment}", *typed])
    assert cfg.train.total_timesteps == 1000 and cfg.env.collision_margin == 0.01
    # A track the experiment lists nothing for trains with the defaults.
    cfg = swarmkit.compose([f"+experiment={experiment}", "world=empty", "world.track=line"])
    assert cfg.train.total_timesteps == 20_000_000 and cfg.env.collision_margin == 0.0


def test_a_training_mapping_takes_fields_its_experiment_did_not_list():
    # generalize sets seven of train.imitation's fields; the others merge in beside them,
    # by key or in a mapping, and null still turns the phase off.
    cfg = swarmkit.compose(["+experiment=generalize", "train.imitation.action_noise=0.1"])
    assert cfg.train.imitation.action_noise == 0.1 and cfg.train.imitation.updates == 32
    # The teacher's parameters too: a mapping adds to the experiment's yaw, a key replaces it.
    teacher = ["+experiment=generalize", "train.imitation.teacher_params={cruise_speed:2.0}"]
    params = swarmkit.compose(teacher).train.imitation.teacher_params
    assert dict(params) == {"yaw": "velocity", "cruise_speed": 2.0}
    teacher = ["+experiment=generalize", "train.imitation.teacher_params.yaw=hold"]
    assert dict(swarmkit.compose(teacher).train.imitation.teacher_params) == {"yaw": "hold"}
    cfg = swarmkit.compose(
        ["+experiment=generalize", "train.imitation={steps:1000,learning_rate:0.01}"]
    )
    imitation = cfg.train.imitation
    assert (imitation.steps, imitation.learning_rate, imitation.teacher) == (1000, 0.01, "planner")
    assert (
        swarmkit.compose(["+experiment=generalize", "train.imitation=null"]).train.imitation is None
    )
    cfg = swarmkit.compose(["train.init_from={run:runs/a,critic_warmup:10}"])
    assert dict(cfg.train.init_from) == {"run": "runs/a", "critic_warmup": 10}
