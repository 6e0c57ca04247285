"""The fused reward pass gives the same values, bit for bit, as the terms one by one."""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
import pytest

from swarmkit.core.env import make_env
from swarmkit.core.registry import REWARDS
from swarmkit.core.reward import FusedTerm, RewardTerm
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
    single_out = np.empty_like(env.reward)
    manager.compute(env.ctx, single_out, fused=False)
    return fused_out, fused_terms, single_out, manager.last_terms()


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


def test_a_term_without_a_fused_function_runs_beside_the_fused_pass(registered):
    registered("test_constant_bonus", ConstantBonus)
    env = _flown(["+reward.bonus.term=test_constant_bonus", "+reward.bonus.weight=0.5"], 5)
    manager = env.rewards
    assert not manager.fused
    assert "bonus" not in manager.fused_names
    assert len(manager.fused_names) == len(manager.names) - 1  # the nine others stay fused
    fused_out, fused_terms, single_out, single_terms = _both_ways(env)
    assert np.all(fused_terms["bonus"] == 0.5)
    assert np.array_equal(fused_out, single_out)
    for name in fused_terms:
        assert np.array_equal(fused_terms[name], single_terms[name]), name


@nb.njit(cache=True, inline="always")
def altitude_error(position, params, w, a):
    """|z - params[0]|: a term's per-agent function defined outside swarmkit."""
    return abs(position[w, a, 2] - params[0])


@nb.njit(cache=True, parallel=True)
def _altitude_kernel(position, height, out):
    params = np.array([height])
    for w in nb.prange(out.shape[0]):
        for a in range(out.shape[1]):
            out[w, a] = altitude_error(position, params, w, a)


class AltitudeError(RewardTerm):
    """A plugin from outside swarmkit that joins the fused pass with its own function."""

    @dataclass
    class Params:
        height: float = 2.0  # m

    def fused(self):
        return FusedTerm(altitude_error, ("position", "params"), (self.params.height,))

    def compute(self, ctx, out):
        _altitude_kernel(ctx.position, self.params.height, out)


def test_a_term_from_elsewhere_joins_the_fused_pass(registered):
    registered("test_altitude_error", AltitudeError)
    env = _flown(["+reward.altitude.term=test_altitude_error", "+reward.altitude.weight=-2"], 20)
    manager = env.rewards
    assert manager.fused and "altitude" in manager.fused_names
    fused_out, fused_terms, single_out, single_terms = _both_ways(env)
    z = env.positions[..., 2]
    assert np.allclose(fused_terms["altitude"], -2.0 * np.abs(z - 2.0), rtol=0, atol=1e-12)
    assert np.array_equal(fused_out, single_out)
    for name in fused_terms:
        assert np.array_equal(fused_terms[name], single_terms[name]), name


def test_a_fused_term_must_name_inputs_of_the_pass():
    with pytest.raises(TypeError, match="altitude"):
        FusedTerm(altitude_error, ("altitude", "params"))
    with pytest.raises(TypeError, match="extra"):
        FusedTerm(altitude_error, ("position", "extra"))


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


def test_an_edited_term_source_gets_a_kernel_of_its_own(tmp_path, monkeypatch):
    """The generated kernel's file is named by the term sources, so an edit is never stale."""
    import importlib
    import sys

    from swarmkit.core import fused

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    module = tmp_path / "edited_term.py"
    template = (
        "import numba as nb\n\n@nb.njit(cache=True)\n"
        "def value(position, w, a):\n    return {}\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    results = []
    for constant in ("1.0", "2.0"):
        module.write_text(template.format(constant))
        sys.modules.pop("edited_term", None)
        importlib.invalidate_caches()
        fn = importlib.import_module("edited_term").value
        kernel = fused.build_kernel([FusedTerm(fn, ("position",))], [0], True)
        pos = np.zeros((2, 3, 3))
        values = np.zeros((1, 2, 3))
        out = np.zeros((2, 3))
        inputs = [pos if name != "esdf" else np.zeros((2, 3)) for name in fused.FUSED_INPUTS]
        kernel(np.array([1.0]), np.zeros((1, 1)), *inputs, values, out)
        results.append(float(out[0, 0]))
    assert results == [1.0, 2.0]
    assert len(list((tmp_path / "cache" / "swarmkit_fused").glob("swarmkit_fused_*.py"))) == 2
