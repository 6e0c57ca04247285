"""The layers: core imports only core, a plugin package only core and itself, apps anything.

The rule is read from the import statements of every module, including imports inside
functions and under ``TYPE_CHECKING``, so no dependency hides from it.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import swarmkit

PACKAGE = Path(swarmkit.__file__).parent
PLUGIN_PACKAGES = ("dynamics", "sensors", "rewards", "worlds", "resets", "controllers")


def layer(module: str) -> str:
    """``core``, ``apps``, a plugin package's name, or ``swarmkit`` for the package root."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "swarmkit"


def allowed(importer: str, imported: str) -> bool:
    src, dst = layer(importer), layer(imported)
    if src == "apps":
        return True
    if src in ("core", "swarmkit"):
        return dst == "core"
    return dst in ("core", src)


def swarmkit_imports(source: str, module: str) -> list[tuple[int, str]]:
    """(line, module) of every swarmkit module that ``source`` imports."""
    found = []
    package = module if module.endswith("__init__") else module.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the importing package
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                name = f"{base}.{node.module}" if node.module else base
            else:
                name = node.module or ""
            found.append((node.lineno, name))
    return [(line, name) for line, name in found if name.split(".")[0] == "swarmkit"]


def modules() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        name = ".".join(rel.parts)
        out.append((name.removesuffix(".__init__"), path))
    return out


def violations() -> list[str]:
    bad = []
    for module, path in modules():
        for line, imported in swarmkit_imports(path.read_text(), module):
            if not allowed(module, imported):
                bad.append(f"{path.relative_to(PACKAGE.parent)}:{line} imports {imported}")
    return bad


def test_dependencies_point_from_apps_to_plugins_to_core():
    assert violations() == []


@pytest.mark.parametrize(
    ("importer", "imported", "ok"),
    [
        ("swarmkit.core.simulation", "swarmkit.core.world", True),
        ("swarmkit.core.episode", "swarmkit.worlds.base", False),
        ("swarmkit.core.env", "swarmkit.apps.cli", False),
        ("swarmkit.sensors.lidar", "swarmkit.worlds.base", False),
        ("swarmkit.sensors.lidar", "swarmkit.sensors.base", True),
        ("swarmkit.rewards.cohesion", "swarmkit.core.reward", True),
        ("swarmkit.controllers.boids", "swarmkit.apps.evaluate", False),
        ("swarmkit.apps.bench", "swarmkit.worlds.mesh", True),
        ("swarmkit", "swarmkit.core.config", True),
    ],
)
def test_the_rule_itself(importer, imported, ok):
    assert allowed(importer, imported) is ok


def test_imports_inside_functions_and_type_checking_are_seen():
    source = (
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from swarmkit.worlds.base import World\n"
        "def f():\n    from swarmkit.apps.runs import actor\n"
        "from . import registry\n"
    )
    found = swarmkit_imports(source, "swarmkit.core.simulation")
    # ast.walk visits the module's own statements before those nested in blocks.
    assert sorted(found) == [
        (3, "swarmkit.worlds.base"),
        (5, "swarmkit.apps.runs"),
        (6, "swarmkit.core"),
    ]


def test_the_simulation_builds_and_steps_without_hydra_or_an_rl_library():
    """A plain mapping builds the simulation; Hydra, OmegaConf, SB3 and torch stay unloaded."""
    script = """
import sys
import numpy as np
from swarmkit.core.simulation import Simulation
sim = Simulation({
    "env": {"n_worlds": 3, "n_agents": 2, "max_steps": 50},
    "world": {"name": "random_columns", "track": 1},
    "dynamics": {"name": "quadrotor"},
    "sensor": {"name": "full_state"},
    "reward": {"progress": {"weight": 1.0}, "collide": {"weight": -10.0}},
    "reset": {"name": "start"},
})
obs = sim.reset(seed=1)
hover = np.tile(sim.dynamics.hover_action(), (sim.num_agents, 1))
for _ in range(60):
    obs, reward, done = sim.step_arrays(hover)
assert obs.shape == (6, sim.sensor.obs_dim) and reward.shape == (6,)
loaded = [m for m in ("hydra", "omegaconf", "stable_baselines3", "torch") if m in sys.modules]
print(len(sim.done_worlds), sim.steps.tolist(), loaded)
"""
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True
    ).stdout.split("\n")[-2]
    # 60 hover steps with episodes of 50: every world timed out at step 50 and is 10 steps
    # into its next episode; nothing of the config system or of an RL library was loaded.
    assert out == "0 [10, 10, 10] []"
