"""Packaging: the wheel carries conf/, and third-party plugins load through entry points.

Both tests install into a throwaway venv that sees this environment's dependencies
(through a ``.pth`` file naming this environment's site-packages) but gets swarmkit
itself from the freshly built wheel.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PLUGIN_PKG = ROOT / "tests" / "plugin_pkg"


def _run(*cmd: str | Path, cwd: Path | None = None) -> subprocess.CompletedProcess:
    out = subprocess.run(
        [str(c) for c in cmd], cwd=cwd, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, f"{cmd} failed:\n{out.stdout}\n{out.stderr}"
    return out


def _sh(*cmd: str | Path, cwd: Path | None = None) -> str:
    return _run(*cmd, cwd=cwd).stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """A venv with swarmkit installed from its wheel (not editable) and the example plugins."""
    work = tmp_path_factory.mktemp("install")
    src = work / "src"
    shutil.copytree(
        ROOT,
        src,
        ignore=shutil.ignore_patterns(".git", "runs", "build", "dist", "*.egg-info", "__pycache__"),
    )
    wheels = work / "wheels"
    for package in (src, src / "tests" / "plugin_pkg"):
        pip = ("-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-w", wheels)
        build = _run(sys.executable, *pip, package)
        # setuptools warns of config folders left out of `packages` and of deprecated metadata.
        assert "BuildBackendWarning" not in build.stderr, build.stderr
    env_dir = work / "venv"
    venv.create(env_dir, with_pip=True)
    python = env_dir / "bin" / "python"
    # This environment's packages, after the venv's own: swarmkit comes from the wheel.
    # (A .pth line adds a path without running that folder's own .pth files, so the
    # editable install of the source tree stays out.)
    own_site = _sh(
        python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    ).strip()
    deps = [p for p in sys.path if p.endswith("site-packages")]
    Path(own_site, "_deps.pth").write_text("\n".join(deps) + "\n")
    _sh(python, "-m", "pip", "install", "--no-deps", "--no-index", *sorted(wheels.glob("*.whl")))
    return python


def test_wheel_ships_configs_and_composes_from_anywhere(installed, tmp_path):
    where = _sh(
        installed,
        "-c",
        "import swarmkit, swarmkit.core.config as c; print(swarmkit.__file__); print(c.conf_dir())",
        cwd=tmp_path,
    )
    module_file, conf = where.split()
    assert "site-packages" in module_file and str(ROOT) not in module_file
    shipped = sorted(p.relative_to(conf).as_posix() for p in Path(conf).rglob("*.yaml"))
    ours = sorted(p.relative_to(ROOT / "conf").as_posix() for p in (ROOT / "conf").rglob("*.yaml"))
    assert shipped == ours and "experiment/lidar.yaml" in shipped and "config.yaml" in shipped
    plugins = _sh(installed, "-m", "swarmkit.apps.cli", "plugins", cwd=tmp_path)
    assert "quadrotor" in plugins and "random_columns" in plugins
    cfg = _sh(installed, "-m", "swarmkit.apps.cli", "config", "+experiment=lidar", cwd=tmp_path)
    assert "name: lidar" in cfg
    # The console script itself, as a user types it.
    script = installed.parent / "swarmkit"
    assert "name: lidar" in _sh(script, "config", "+experiment=lidar", cwd=tmp_path)


def test_third_party_plugins_are_used_by_name(installed, tmp_path):
    plugins = _sh(installed, "-m", "swarmkit.apps.cli", "plugins", cwd=tmp_path)
    rows = {tuple(line.split()[:2]): line.split()[2] for line in plugins.splitlines()[1:]}
    assert rows[("dynamics", "velocity_command")] == "swarmkit-example-plugins"
    assert rows[("reward", "altitude")] == "swarmkit-example-plugins"
    # The plugin's own yaml is on the config search path: pick it like a built-in.
    cfg = _sh(
        installed, "-m", "swarmkit.apps.cli", "config", "dynamics=velocity_command", cwd=tmp_path
    )
    assert "name: velocity_command" in cfg and "speed_max: 2.0" in cfg
    # Build it and step it through the registry, as the env does.
    code = (
        "import numpy as np, swarmkit\n"
        "from swarmkit.core.registry import DYNAMICS\n"
        "cfg = swarmkit.compose(['dynamics=velocity_command', 'dynamics.speed_max=1.0'])\n"
        "p = {k: v for k, v in cfg.dynamics.items() if k != 'name'}\n"
        "dyn = DYNAMICS.build(cfg.dynamics.name, p, 'dynamics', dt=0.02)\n"
        "s = dyn.initial_state(np.zeros((2, 3)), np.zeros(2))\n"
        "a = np.array([[1.0, 0, 0], [0, -1.0, 0]])\n"
        "for _ in range(500): dyn.step(s, a, np.zeros((2, 0)))\n"
        "print(round(s[0, 3], 6), round(s[1, 4], 6))\n"
    )
    assert _sh(installed, "-c", code, cwd=tmp_path).split() == ["1.0", "-1.0"]
    code = (
        "from swarmkit.core.registry import DYNAMICS\n"
        "try:\n"
        "    DYNAMICS.build('velocity_command', {'speed_max': 'fast'}, 'dynamics', dt=0.02)\n"
        "except ValueError as e:\n"
        "    print(e)\n"
    )
    assert _sh(installed, "-c", code, cwd=tmp_path).strip() == (
        "dynamics.speed_max='fast': expected a number"
    )
    # The altitude term joins the fused reward pass with its own per-agent function, and
    # scores what its own compute does.
    code = (
        "import numpy as np, swarmkit\n"
        "env = swarmkit.make_env(['+reward.altitude.weight=-1', '+reward.altitude.height=2.5',"
        " 'env.n_worlds=2'])\n"
        "r = env.rewards\n"
        "print(r.fused, 'altitude' in r.fused_names)\n"
        "env.step_arrays(np.zeros((env.num_envs, 4)))\n"
        "fused = r.last_terms()['altitude'].copy()\n"
        "out = np.empty_like(env.reward)\n"
        "r.compute(env.ctx, out, fused=False)\n"
        "z = env.positions[..., 2]\n"
        "print(np.array_equal(fused, r.last_terms()['altitude']),"
        " np.allclose(fused, -np.abs(z - 2.5), rtol=0, atol=1e-12))\n"
    )
    assert _sh(installed, "-c", code, cwd=tmp_path).split() == ["True", "True", "True", "True"]


@pytest.mark.parametrize("index", [None, "https://download.pytorch.org/whl/cpu"])
def test_run_script_installs_pinned_torch_from_the_named_index(tmp_path, index):
    """`./run` pins torch and hands SWARMKIT_TORCH_INDEX to that one install only.

    The venv's python is a stand-in that logs the arguments it gets, so the script's
    install steps are seen without installing anything.
    """
    venv_dir = tmp_path / "venv"
    (venv_dir / "bin").mkdir(parents=True)
    log = tmp_path / "calls.log"
    for tool in ("python", "swarmkit"):
        stub = venv_dir / "bin" / tool
        stub.write_text(f'#!/bin/sh\necho "{tool} $*" >> "{log}"\n')
        stub.chmod(0o755)
    env = {k: v for k, v in os.environ.items() if k != "SWARMKIT_TORCH_INDEX"}
    env["SWARMKIT_VENV"] = str(venv_dir)
    if index:
        env["SWARMKIT_TORCH_INDEX"] = index
    out = subprocess.run(
        [ROOT / "run", "swarmkit", "--help"], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    calls = log.read_text().splitlines()
    torch_calls = [c for c in calls if "torch==" in c]
    flag = f" --index-url {index} " if index else " "
    assert torch_calls == [f"python -m pip install --quiet{flag}torch==2.13.0"], calls
    project = [c for c in calls if "-e .[test]" in c]
    assert len(project) == 1 and "--index-url" not in project[0]
    assert calls[-1] == "swarmkit --help"
