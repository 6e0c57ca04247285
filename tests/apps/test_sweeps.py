"""Sweeps through Hydra's launchers: joblib locally, submitit in its local mode."""

from __future__ import annotations

from swarmkit.core.config import conf_dir
from tests.apps.test_train import TINY
from tests.cli import swarmkit


def test_joblib_sweep_runs_jobs_in_parallel(tmp_path):
    tiny = [o for o in TINY if not o.startswith(("train.eval_every", "train.checkpoint_every"))]
    out = swarmkit(
        "train",
        "-m",
        "seed=1,2",
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        "train.threads=1",
        "train.eval_every=0",
        "train.checkpoint_every=0",
        *tiny,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    jobs = sorted(tmp_path.glob("runs/train-multirun/*/*/final/model.zip"))
    assert len(jobs) == 2
    seeds = sorted((j.parent.parent / ".hydra" / "overrides.yaml").read_text() for j in jobs)
    assert "seed=1" in seeds[0] and "seed=2" in seeds[1]


def test_submitit_local_launcher_runs_a_job(tmp_path):
    tiny = [o for o in TINY if not o.startswith(("train.eval_every", "train.checkpoint_every"))]
    out = swarmkit(
        "train",
        "-m",
        "seed=3",
        "hydra/launcher=submitit_local",
        "hydra.launcher.timeout_min=10",
        "train.threads=1",
        "train.eval_every=0",
        "train.checkpoint_every=0",
        *tiny,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert len(list(tmp_path.glob("runs/train-multirun/*/*/final/model.zip"))) == 1


def test_slurm_example_composes():
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("config", ["hydra/launcher=slurm"], return_hydra_config=True)
    launcher = cfg.hydra.launcher
    assert launcher._target_.endswith("SlurmLauncher")
    assert launcher.cpus_per_task == 8 and launcher.timeout_min == 180
