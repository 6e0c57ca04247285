"""``train.init_from``: a training that starts from another run's policy."""

from __future__ import annotations

import pickle

import pytest
import torch

from tests.apps.test_train import TINY, _run_dir
from tests.cli import swarmkit


@pytest.fixture(scope="module")
def source_run(tmp_path_factory):
    """The tiny run trained for 2048 steps: the policy the others start from."""
    out = swarmkit("train", *TINY, "train.select_top=0", cwd=tmp_path_factory.mktemp("source"))
    assert out.returncode == 0, out.stderr[-3000:]
    return _run_dir(out)


def _load(folder):
    from stable_baselines3 import PPO

    with open(folder / "vecnormalize.pkl", "rb") as f:
        stats = pickle.load(f)
    return PPO.load(str(folder / "model.zip"), device="cpu").policy, stats


def test_a_run_started_from_another_goes_on_from_its_actor_and_statistics(tmp_path, source_run):
    from swarmkit.apps.imitation import actor_parameters

    # Its whole budget (2048 steps) within the critic's warm-up (4096): the actor it ends
    # with is the source's, to the bit, but for the exploration noise, which starts afresh.
    out = swarmkit(
        "train",
        *TINY,
        "train.select_top=0",
        f"train.init_from={{run:{source_run},checkpoint:final,critic_warmup:4096}}",
        "algo.log_std_init=-1.5",
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"starting from {source_run / 'final' / 'model.zip'}" in out.stdout
    source, source_stats = _load(source_run / "final")
    started, started_stats = _load(_run_dir(out) / "final")
    pairs = list(zip(actor_parameters(source), actor_parameters(started), strict=True))
    for a, b in pairs[:-1]:  # hidden layers and mean head
        assert torch.equal(a, b)
    assert torch.all(pairs[-1][1] == -1.5)  # log std: algo.log_std_init, frozen since
    assert not torch.all(pairs[-1][0] == -1.5)
    critic = zip(source.value_net.parameters(), started.value_net.parameters(), strict=True)
    assert any(not torch.equal(a, b) for a, b in critic)
    # The observation statistics go on from the source's: its count, plus the first
    # reset's 16 observations (8 worlds x 2 agents) and 2048 steps' worth.
    gained = started_stats.obs_rms.count - source_stats.obs_rms.count
    assert gained == pytest.approx(16 + 2048)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            ["train.init_from={run:/nonexistent/run}"],
            "train.init_from.run=/nonexistent/run: not a directory",
        ),
        (
            ["train.init_from={run:SOURCE,checkpoint:nothing.zip}"],
            "train.init_from: checkpoint=nothing.zip:",
        ),
        (
            # A third agent is one more neighbour: its relative position, 3 values more.
            ["train.init_from={run:SOURCE}", "env.n_agents=3"],
            "its policy observes 24 values but this training's env has 27",
        ),
        (
            ["train.init_from={run:SOURCE}", "algo.policy_net=[16,16]"],
            "its networks differ from algo.policy_net, algo.value_net and algo.action_bins",
        ),
        (
            # The source's Gaussian head into a training of binned actions.
            ["train.init_from={run:SOURCE}", "algo.action_bins=21"],
            "its networks differ from algo.policy_net, algo.value_net and algo.action_bins",
        ),
        (
            ["train.init_from={run:SOURCE}", "algo.normalize_obs=false"],
            "was trained with observation normalization; set algo.normalize_obs=true",
        ),
        (
            [
                "train.init_from={run:SOURCE,critic_warmup:1024}",
                "train.imitation={teacher:waypoint,steps:1024}",
            ],
            "train.init_from.critic_warmup=1024: must be 0 with train.imitation",
        ),
    ],
)
def test_a_bad_start_is_refused_in_one_line(tmp_path, source_run, overrides, message):
    overrides = [o.replace("SOURCE", str(source_run)) for o in overrides]
    out = swarmkit("train", *TINY, *overrides, cwd=tmp_path)
    assert out.returncode == 2, out.stderr[-2000:]
    assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr
