"""The fused reward pass gives the same values, bit for bit, as the terms one by one."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from swarmkit.core.env import make_env
from swarmkit.core.registry import REWARDS
from swarmkit.rewards.base import RewardTerm
from swarmkit.rewards.separation import Separation

LIDAR = ["sensor=lidar", "reward.obstacle_avoidance.variant=lidar"]


def _flown(overrides: list[str], steps: int = 40):
    """An env after ``steps`` random steps: agents spread out, some crash and restart."""
    env = make_env(["env.n_worlds=16", "seed=3", *overrides])
    rng = np.random.default_rng(1)
    for _ in range(steps):
        env.step_arrays(rng.uniform(-1, 1, (env.num_envs, env.action_space.shape[0])))
    return env


def _both_ways(env):
    """The rewards and weighted terms of the env's current step, fused and term by term."""
    manager = env.rewards
    fused_out = np.empty_like(env.reward)
    manager.compute(env.ctx, fused_out)
    fused_terms = {k: v.copy() for k, v in manager.last_terms().items()}
    plan, manager._fused = manager._fused, None
    try:
        single_out = np.empty_like(env.reward)
        manager.compute(env.ctx, single_out)
        single_terms = manager.last_terms()
    finally:
        manager._fused = plan
    return fused_out, fused_terms, single_out, single_terms


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        LIDAR,
        [
            "reward.collide.shared=true",
            "reward.velocity.cap=null",
            "reward.separation.clearance=0.4",
        ],
        ["env.n_agents=1"],
        ["env.n_agents=6", "~reward.progress", "reward.velocity_alignment.weight=-3"],
    ],
    ids=["default", "lidar", "other-params", "one-agent", "six-agents-reordered"],
)
def test_fused_pass_equals_the_terms_one_by_one(overrides):
    env = _flown(overrides)
    assert env.rewards.fused
    fused_out, fused_terms, single_out, single_terms = _both_ways(env)
    assert np.array_equal(fused_out, single_out)
    assert fused_terms.keys() == single_terms.keys()
    for name in fused_terms:
        assert np.array_equal(fused_terms[name], single_terms[name]), name
    # The step was not trivial: several terms are non-zero somewhere.
    assert sum(bool(np.any(v != 0)) for v in fused_terms.values()) >= 4


class ConstantBonus(RewardTerm):
    """A plugin from outside swarmkit: 1 for every agent."""

    @dataclass
    class Params:
        pass

    def compute(self, ctx, out):
        out[:] = 1.0


@pytest.fixture
def registered(monkeypatch):
    """Register a reward plugin for one test only (the registry is global)."""

    def register(name: str, cls: type) -> None:
        monkeypatch.setitem(REWARDS._plugins, name, cls)
        monkeypatch.setitem(REWARDS._sources, name, "tests")
        monkeypatch.setattr(cls, "plugin_name", name, raising=False)

    return register


def test_a_plugin_from_elsewhere_turns_the_fused_pass_off(registered):
    registered("test_constant_bonus", ConstantBonus)
    env = _flown(["+reward.bonus.term=test_constant_bonus", "+reward.bonus.weight=0.5"], 5)
    assert not env.rewards.fused
    out = np.empty_like(env.reward)
    env.rewards.compute(env.ctx, out)
    terms = env.rewards.last_terms()
    assert np.all(terms["bonus"] == 0.5)
    assert np.allclose(out, sum(terms.values()), rtol=0, atol=1e-12)


class DoubledSeparation(Separation):
    """A subclass of a built-in term with a compute of its own."""

    def compute(self, ctx, out):
        super().compute(ctx, out)
        out *= 2.0


def test_a_subclass_that_overrides_compute_is_scored_by_its_compute(registered):
    registered("test_doubled_separation", DoubledSeparation)
    env = _flown(["+reward.separation.term=test_doubled_separation", "env.n_agents=6"], 5)
    assert not env.rewards.fused
    out = np.empty_like(env.reward)
    env.rewards.compute(env.ctx, out)
    doubled = env.rewards.last_terms()["separation"].copy()
    plain = np.empty_like(doubled)
    Separation.compute(env.rewards.terms[env.rewards.names.index("separation")], env.ctx, plain)
    weight = env.rewards.weights[env.rewards.names.index("separation")]
    assert np.any(plain > 0)
    assert np.array_equal(doubled, 2.0 * plain * weight)


def test_a_changed_term_source_flushes_the_fused_kernel_cache():
    from pathlib import Path

    import swarmkit.rewards.fused as fused

    cache = fused.fused_rewards._cache
    stamp = Path(cache.cache_path) / "fused_rewards.sources"
    flushed = []
    real_flush = cache.flush
    cache.flush = lambda: flushed.append(True)
    try:
        stamp.write_text("a digest of other sources")
        fused._flush_if_sources_changed()
        assert flushed == [True] and stamp.read_text() != "a digest of other sources"
        fused._flush_if_sources_changed()  # unchanged sources: kept
        assert flushed == [True]
    finally:
        cache.flush = real_flush
