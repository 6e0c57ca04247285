"""``swarmkit export``: the ONNX file and its interface, its parity with SB3, its flights
through ``eval`` and ``record``, its latency and its refusals, on a policy trained in seconds."""

from __future__ import annotations

import copy
import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.apps.test_train import TINY
from tests.cli import swarmkit

pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

OBS_DIM = 24  # lidar, 2 agents: v 3 + R 9 + p_wp 3 + one neighbour 3 + 6 sectors
# Flights of 20 agents gain nothing from a second thread, and on a busy 2-core machine
# threads that wait for each other make every step many times slower.
ONE_THREAD = {"OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}


def run(*args: str, cwd: Path):
    return swarmkit(*args, cwd=cwd, env=ONE_THREAD)


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    import numba
    import torch

    before = torch.get_num_threads(), numba.get_num_threads()
    torch.set_num_threads(1)
    numba.set_num_threads(1)
    yield
    torch.set_num_threads(before[0])
    numba.set_num_threads(before[1])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    cwd = tmp_path_factory.mktemp("export")
    out = run("train", *TINY, "train.record_every=0", "train.threads=1", cwd=cwd)
    assert out.returncode == 0, out.stderr[-3000:]
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("run directory: "))
    return Path(line.split(": ", 1)[1])


@pytest.fixture(scope="module")
def exported(run_dir) -> Path:
    out = run("export", f"run={run_dir}", cwd=run_dir.parent)
    assert out.returncode == 0, out.stderr[-3000:]
    path = run_dir / "best" / "model.onnx"
    assert f"wrote {path}" in out.stdout
    return path


def _eval_json(root: Path, before: set[Path] | None = None) -> dict:
    found = set(root.glob("**/eval/*/eval.json")) - (before or set())
    assert len(found) == 1, found
    return json.loads(found.pop().read_text())


def _flight_env(run_dir: Path, n_worlds: int):
    from swarmkit.apps.evaluate import episodes_config
    from swarmkit.apps.export import run_config
    from swarmkit.core.env import SwarmVecEnv

    config, _ = run_config(run_dir)
    flight = episodes_config(config, n_worlds)
    flight["env"] = {**flight["env"], "collision_margin": 0.0}
    return SwarmVecEnv(flight)


# -- the file ------------------------------------------------------------------------


def test_the_file_holds_the_graph_and_describes_its_interface(run_dir, exported):
    import onnx
    from onnx import numpy_helper

    import swarmkit
    from swarmkit.apps.runs import load_sb3

    model = onnx.load(str(exported))
    graph = model.graph
    dims = [[d.dim_param or d.dim_value for d in v.type.tensor_type.shape.dim] for v in graph.input]
    assert [v.name for v in graph.input] == ["obs"] and dims == [["batch", OBS_DIM]]
    dims = [
        [d.dim_param or d.dim_value for d in v.type.tensor_type.shape.dim] for v in graph.output
    ]
    assert [v.name for v in graph.output] == ["action"] and dims == [["batch", 4]]
    # Plain arithmetic only: normalization, two hidden layers of 32 with ReLU, the action
    # layer and the two clips.
    ops = [n.op_type for n in graph.node]
    assert ops == ["Cast", "Add", "Sqrt", "Sub", "Div", "Clip", "Cast"] + [
        "Gemm", "Relu", "Gemm", "Relu", "Gemm", "Clip",
    ]  # fmt: skip
    consts = {t.name: numpy_helper.to_array(t) for t in graph.initializer}
    assert consts["layer0.weight"].shape == (32, OBS_DIM) and consts["layer4.weight"].shape == (
        4,
        32,
    )
    # The VecNormalize statistics, in float64 as SB3 keeps them, and its epsilon and clip.
    _, norm = load_sb3(run_dir / "best" / "model.zip", run_dir / "best" / "vecnormalize.pkl")
    assert np.array_equal(consts["obs_mean"], norm.obs_rms.mean)
    assert np.array_equal(consts["obs_var"], norm.obs_rms.var)
    assert consts["obs_epsilon"] == 1e-8 and consts["clip_obs_hi"] == 10.0
    assert consts["obs_mean"].dtype == np.float64 and not np.allclose(norm.obs_rms.var, 1.0)

    # The metadata and the JSON beside the file say the same.
    meta = {p.key: json.loads(p.value) for p in model.metadata_props}
    info = json.loads(exported.with_suffix(".json").read_text())
    assert {f"swarmkit.{k}": v for k, v in info.items() if k not in ("parity", "latency")} == meta
    assert info["format"] == "swarmkit-policy/1"
    assert info["swarmkit_version"] == swarmkit.__version__ == model.producer_version
    blocks = [
        (b["name"], b["start"], b["stop"], b["frame"], b["unit"], b["vector"])
        for b in info["observation"]["blocks"]
    ]
    assert blocks == [
        ("velocity", 0, 3, "world", "m/s", 3),
        ("rotation", 3, 12, "body->world", "-", 0),
        ("waypoint", 12, 15, "world", "m", 3),
        ("neighbours", 15, 18, "world", "m", 3),
        ("sectors", 18, 24, "-", "m", 0),
    ]
    assert set(info["observation"]["frames"]) == {"world", "body->world", "-"}
    history = info["observation"]["history"]
    assert (history["count"], history["every_steps"], history["every_s"]) == (1, 1, 0.02)
    sensor = info["sensor"]
    assert (sensor["name"], sensor["n_rays"], sensor["n_sectors"]) == ("lidar", 60, 6)
    assert (sensor["max_range"], sensor["neighbours"]) == (10.0, 1)
    assert info["dt"] == 0.02 and info["n_agents"] == 2
    # Quadrotor of Table 5.1: a[0] = +1 is 4 f_max = 13.6 N; hover at m g = 7.16 N is
    # a[0] = 0.73 * 9.81 / 6.8 - 1 = 0.0531; body rates 6, 6, 3 rad/s at +-1.
    thrust, *rates = info["action"]["components"]
    assert thrust["at_plus_one"] == pytest.approx(13.6) and thrust["at_minus_one"] == 0.0
    assert thrust["hover_action"] == pytest.approx(0.73 * 9.81 / 6.8 - 1.0)
    assert [r["scale"] for r in rates] == [6.0, 6.0, 3.0] and rates[0]["unit"] == "rad/s"
    assert info["normalization"]["epsilon"] == 1e-8 and info["normalization"]["clip_obs"] == 10.0
    assert info["network"]["layers"] == [[OBS_DIM, 32], "Relu", [32, 32], "Relu", [32, 4]]
    assert info["config"]["train"]["total_timesteps"] == 2048
    assert (
        info["config"]["world"]["name"] == "empty" and "+experiment=quickstart" in info["overrides"]
    )
    source = info["source"]
    digest = hashlib.sha256((run_dir / "best" / "model.zip").read_bytes()).hexdigest()
    assert source["model"] == "best/model.zip" and source["model_sha256"] == digest
    # Checked at export on 16 worlds x 2 agents x 64 steps of flight plus 256 far-out
    # observations.
    assert info["parity"]["observations"] == 16 * 2 * 64 + 256
    assert info["parity"]["max_abs_diff"] <= 1e-5


# -- parity --------------------------------------------------------------------------


def test_onnxruntime_gives_sb3s_actions_on_10000_flown_observations(run_dir, exported):
    from stable_baselines3 import PPO

    from swarmkit.apps.export import OnnxPolicy
    from swarmkit.apps.runs import load_policy

    env = _flight_env(run_dir, 10)
    act, _, _ = load_policy(run_dir, "best", env)
    obs = env.reset()
    seen, ended = [], 0
    for _ in range(500):  # 10 worlds x 2 agents x 500 steps: several episodes each
        seen.append(obs.copy())
        obs, _, _ = env.step_arrays(act(obs))
        ended += len(env.done_worlds)
    flown = np.concatenate(seen)
    assert flown.shape == (10_000, OBS_DIM) and ended >= 10
    sb3 = act(flown)
    ort = OnnxPolicy(exported).act(flown)
    assert ort.shape == (10_000, 4) and ort.dtype == np.float32
    assert np.abs(ort - sb3).max() <= 1e-5
    # The normalization is in the graph: SB3 on raw observations is far from it.
    raw = PPO.load(str(run_dir / "best" / "model.zip"), device="cpu")
    assert np.abs(raw.predict(flown, deterministic=True)[0] - ort).max() > 0.05


def test_the_graph_clips_observations_and_actions_as_sb3_does(run_dir):
    """A network scaled up (actions far outside [-1, 1]) on observations normalized past
    +-clip_obs: both clips are exercised, and the graph still matches SB3."""
    import onnxruntime

    from swarmkit.apps.export import policy_graph
    from swarmkit.apps.runs import load_sb3, sb3_act

    model_path = run_dir / "best" / "model.zip"
    model, norm = load_sb3(model_path, run_dir / "best" / "vecnormalize.pkl")
    model.policy.action_net.weight.data *= 20.0
    env = _flight_env(run_dir, 16)
    flown = np.concatenate(
        [env.reset(), *(env.step_arrays(np.zeros((32, 4)))[0] for _ in range(60))]
    )
    far = (np.random.default_rng(1).standard_normal((2000, OBS_DIM)) * 1e3).astype(np.float32)
    assert (np.abs(norm.normalize_obs(far)) == 10.0).mean() > 0.5  # clip_obs reached
    obs = np.concatenate([flown, far]).astype(np.float32)
    session = onnxruntime.InferenceSession(
        policy_graph(model, norm, model_path).SerializeToString(),
        providers=["CPUExecutionProvider"],
    )
    ort = session.run(["action"], {"obs": obs})[0]
    sb3 = sb3_act(model, norm)(obs)
    assert np.abs(ort - sb3).max() <= 1e-5
    clipped = np.abs(ort) == 1.0
    assert clipped[len(flown) :].mean() > 0.9  # past clip_obs, the actions leave [-1, 1]
    assert clipped[: len(flown)].mean() < 0.1  # in flight they mostly stay inside


def _metrics(run_dir: Path, plain_extra: dict, episodes: int) -> dict:
    """``swarmkit eval``'s own steps, in this process: config, env, actor, rollout, summary."""
    from swarmkit.apps.evaluate import episodes_config, rollout, summarize
    from swarmkit.apps.export import run_config
    from swarmkit.apps.runs import actor
    from swarmkit.core.env import SwarmVecEnv

    config, _ = run_config(run_dir)
    plain = episodes_config({**config, **plain_extra, "run": str(run_dir)}, episodes)
    plain["env"]["collision_margin"] = 0.0
    env = SwarmVecEnv(plain)
    act, _, _ = actor(plain, env, "eval")
    return summarize(rollout(env, act), env, log=True)


def test_100_episodes_end_alike_with_sb3_and_with_the_file(run_dir, exported):
    sb3 = _metrics(run_dir, {}, 100)
    ort = _metrics(run_dir, {"policy": "onnx"}, 100)
    assert sum(sb3["end_reasons"].values()) == 100
    assert ort["success_rate"] == sb3["success_rate"]
    assert ort["end_reasons"] == sb3["end_reasons"]
    # Not only the same ends: the same flights, to float32 rounding of the actions.
    assert ort["track_fraction"] == pytest.approx(sb3["track_fraction"], abs=1e-4)
    assert ort["speed_mean_m_s"] == pytest.approx(sb3["speed_mean_m_s"], abs=1e-4)


def test_no_torch_call_on_the_flight_of_the_file(run_dir, exported, monkeypatch):
    import torch

    from swarmkit.apps.evaluate import rollout
    from swarmkit.apps.export import OnnxPolicy
    from swarmkit.apps.runs import load_policy

    env = _flight_env(run_dir, 4)
    sb3, _, _ = load_policy(run_dir, "best", env)
    flyer = OnnxPolicy(exported)

    def refuse(*args, **kwargs):
        raise AssertionError("a torch module ran")

    monkeypatch.setattr(torch.nn.Module, "__call__", refuse)
    ep = rollout(env, flyer.act)
    assert (ep.reason > 0).all()
    with pytest.raises(AssertionError, match="a torch module ran"):
        sb3(env.reset())


# -- through the CLI -----------------------------------------------------------------


def test_the_file_alone_flies_its_own_world_as_sb3_does(run_dir, exported, tmp_path):
    """20 episodes through the CLI: the file, copied away from its run, ends them as SB3
    does on the run's own config."""
    shutil.copy(exported, tmp_path / "policy.onnx")
    out = run("eval", "policy=policy.onnx", "episodes=20", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    ort = _eval_json(tmp_path)
    assert ort["track"]["name"] == "line" and ort["n_agents"] == 2 and ort["policy"] == "onnx"
    sb3 = _metrics(run_dir, {}, 20)
    assert sb3["n_episodes"] == ort["n_episodes"] == 20
    ends = [[e["end_reason"] for e in m["episodes"]] for m in (sb3, ort)]
    assert ends[0] == ends[1]
    assert (ort["success_rate"], ort["end_reasons"]) == (sb3["success_rate"], sb3["end_reasons"])
    assert ort["track_fraction"] == pytest.approx(sb3["track_fraction"], abs=1e-4)


def test_a_files_world_comes_from_its_config_and_overrides_change_it():
    from swarmkit.apps.export import flight_config

    embedded = {
        "seed": 7,
        "env": {"n_agents": 2, "max_steps": 600, "dt": 0.02},
        "world": {"name": "empty", "track": "line", "flight_height": 1.5},
        "sensor": {"name": "lidar", "n_rays": 60},
        "train": {"total_timesteps": 2048},
    }
    # What this swarmkit composes: other defaults, the launch keys and the overrides.
    composed = {
        "seed": 3,
        "env": {"n_agents": 4, "max_steps": 25, "dt": 0.01, "collision_margin": 0.0},
        "world": {"name": "empty", "track": "1", "flight_height": 2.0},
        "sensor": {"name": "lidar", "n_rays": 60, "full_scan": False},
        "episodes": 5,
        "policy": "/tmp/p.onnx",
    }
    out = flight_config(composed, embedded, ["seed=3", "env.max_steps=25", "episodes=5"])
    assert out["seed"] == 3 and out["env"] == {"n_agents": 2, "max_steps": 25, "dt": 0.02}
    assert out["world"] == embedded["world"] and out["sensor"] == embedded["sensor"]
    assert (out["episodes"], out["policy"]) == (5, "/tmp/p.onnx") and "train" not in out
    # A group choice takes the whole group; a deletion removes the key.
    composed["sensor"].pop("n_rays")
    out = flight_config(composed, embedded, ["world=empty", "~sensor.n_rays"])
    assert out["world"] == composed["world"] and out["sensor"] == {"name": "lidar"}
    # An experiment restates everything: the composed config stands.
    assert flight_config(composed, embedded, ["+experiment=lidar"]) == composed
    # A setting the overrides changed without naming it (an interpolation reading
    # world.track) is theirs too: the baseline, composed without them, tells.
    baseline = copy.deepcopy(composed)
    baseline["env"]["max_steps"], baseline["world"]["track"] = 600, "line"
    out = flight_config(composed, embedded, ["world.track=1"], baseline=baseline)
    assert (out["env"]["max_steps"], out["world"]["track"]) == (25, "1")
    assert out["env"]["n_agents"] == 2 and out["world"]["flight_height"] == 1.5


@pytest.mark.slow
def test_a_100_episode_eval_through_the_cli_ends_alike_either_way(run_dir, exported):
    reports = []
    for extra in ([], ["policy=onnx"]):
        before = set(run_dir.glob("eval/*/eval.json"))
        out = run("eval", f"run={run_dir}", "episodes=100", *extra, cwd=run_dir.parent)
        assert out.returncode == 0, out.stderr[-3000:]
        reports.append(_eval_json(run_dir, before))
    sb3, ort = reports
    assert ort["policy"] == "onnx" and "policy" not in sb3
    assert (ort["success_rate"], ort["end_reasons"]) == (sb3["success_rate"], sb3["end_reasons"])


def test_record_flies_the_file_as_sb3_flies_the_run(run_dir, exported, tmp_path):
    from swarmkit.apps.export import run_config
    from swarmkit.apps.recording import MAX_RECORD_WORLDS, record_flights, recording_config
    from swarmkit.apps.runs import load_policy
    from swarmkit.core.env import SwarmVecEnv

    shutil.copy(exported, tmp_path / "policy.onnx")
    out = run("record", "policy=policy.onnx", "episodes=2", "out=flight.rrd", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert (tmp_path / "flight.rrd").stat().st_size > 10_000
    wrote = next(ln for ln in out.stdout.splitlines() if ln.startswith("wrote"))
    # The same two flights from the run's SB3 model, as `swarmkit record run=` flies them.
    config, _ = run_config(run_dir)
    plain = recording_config({**config, "env": {**config["env"], "collision_margin": 0.0}}, 2)
    assert MAX_RECORD_WORLDS >= 2
    env = SwarmVecEnv(plain)
    act, _, _ = load_policy(run_dir, "best", env)
    flights = record_flights(env, act, tmp_path / "sb3.rrd", 2)
    steps = sum(f.length for f in flights)
    assert wrote.split(": ", 1)[1].startswith(f"2 episode(s), {steps} steps, ended by ")


def test_eval_of_a_run_exports_a_missing_or_stale_file(run_dir, capsys):
    from swarmkit.apps.export import read_interface, run_export

    path = run_export(run_dir, "final")
    assert path == run_dir / "final" / "model.onnx" and "exported" in capsys.readouterr().out
    stamp = path.stat().st_mtime_ns
    assert run_export(run_dir, "final") == path and path.stat().st_mtime_ns == stamp
    assert capsys.readouterr().out == ""
    # A file made from other model files, or unreadable, is exported again.
    info = json.loads(path.with_suffix(".json").read_text())
    assert (
        info["source"]["model_sha256"]
        == hashlib.sha256((run_dir / "final" / "model.zip").read_bytes()).hexdigest()
    )
    path.write_bytes(b"left over")
    assert run_export(run_dir, "final") == path and "exported" in capsys.readouterr().out
    assert read_interface(path)["source"]["model"] == "final/model.zip"


def test_export_bench_times_one_agent_and_a_batch_on_one_thread(exported, tmp_path):
    copy = tmp_path / "policy.onnx"
    shutil.copy(exported, copy)
    shutil.copy(exported.with_suffix(".json"), copy.with_suffix(".json"))
    out = run("export", f"policy={copy}", "--bench", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    rows = json.loads(copy.with_suffix(".json").read_text())["latency"]["rows"]
    assert [r["batch"] for r in rows] == [1, 256] and all(r["threads"] == 1 for r in rows)
    for r in rows:
        assert 0 < r["median_us"] <= r["p99_us"] and r["calls"] >= 100
    # A batch of 256 costs less per agent than 256 calls of one.
    assert rows[1]["per_agent_median_us"] < rows[0]["median_us"]


# -- refusals ------------------------------------------------------------------------


def _one_error_line(out) -> str:
    assert out.returncode == 2, (out.stdout[-2000:], out.stderr[-2000:])
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), out.stderr
    return lines[0]


def test_export_refuses_a_corrupt_model_and_writes_nothing(run_dir, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(run_dir, broken, ignore=shutil.ignore_patterns("eval", "*.onnx", "*.json"))
    (broken / "best" / "model.zip").write_bytes(b"PK\x03\x04 not really a zip")
    line = _one_error_line(run("export", f"run={broken}", cwd=tmp_path))
    assert f"{broken}/best/model.zip: not a readable Stable-Baselines3 model" in line
    assert not list(broken.rglob("*.onnx")) and not list(broken.rglob("*.tmp"))


def _main(capsys, *args: str) -> str:
    """``swarmkit <args>`` in this process, for the refusals that need no Hydra run."""
    from swarmkit.apps.cli import main

    capsys.readouterr()
    rc = main(list(args))
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: "), (rc, err)
    return err[0]


def test_export_refuses_a_run_without_a_model_and_bad_arguments(run_dir, tmp_path, capsys):
    empty = tmp_path / "empty"
    shutil.copytree(run_dir / ".hydra", empty / ".hydra")
    assert f"{empty}/final/model.zip does not exist" in _main(capsys, "export", f"run={empty}")
    line = _main(capsys, "export", f"run={tmp_path}")
    assert "not a swarmkit run directory" in line
    line = _main(capsys, "export", f"run={run_dir}", f"out={tmp_path / 'policy.txt'}")
    assert "suffix .onnx" in line and not (tmp_path / "policy.txt").exists()
    assert "unexpected argument" in _main(capsys, "export", f"run={run_dir}", "episodes=3")
    assert "exactly one of" in _main(capsys, "export")


def test_a_failed_export_leaves_the_previous_file_and_no_temporary(run_dir, monkeypatch):
    from swarmkit.apps import export
    from swarmkit.core.errors import ConfigError

    path = run_dir / "best" / "model.onnx"
    export.export_run(run_dir, "best")
    before = path.read_bytes()
    # A tolerance nothing meets fails the check after the graph was written.
    monkeypatch.setattr(export, "PARITY_TOLERANCE", -1.0)
    with pytest.raises(ConfigError, match="nothing written"):
        export.export_run(run_dir, "best")
    assert path.read_bytes() == before
    assert not [p for p in (run_dir / "best").iterdir() if p.name.startswith(".")]


def test_eval_refuses_a_file_for_other_observations(exported, tmp_path):
    """The overrides reach the file's world: with 3 agents and 12 sectors its observation
    would be 15 + 3 x 2 + 12 = 33 values, not 24."""
    shutil.copy(exported, tmp_path / "policy.onnx")
    line = _one_error_line(
        run(
            "eval",
            "policy=policy.onnx",
            "env.n_agents=3",
            "sensor.n_sectors=12",
            "episodes=2",
            cwd=tmp_path,
        )
    )
    assert f"policy={tmp_path / 'policy.onnx'}: the policy observes 24 values" in line
    assert "expected 24, got 33" in line
    assert "env.n_agents=3 (made for 2), sensor.n_sectors=12 (made for 6)" in line
    assert not list(tmp_path.rglob("eval.json"))


def test_eval_refuses_a_file_for_one_frame_in_an_env_of_two(exported, tmp_path):
    shutil.copy(exported, tmp_path / "policy.onnx")
    line = _one_error_line(
        run("eval", "policy=policy.onnx", "env.obs_frames=2", "episodes=2", cwd=tmp_path)
    )
    assert f"observes {OBS_DIM} values" in line and f"got {2 * OBS_DIM}" in line
    assert line.endswith("env.obs_frames=2 (made for 1)")


def _trained_and_exported(tmp_path: Path, *overrides: str) -> tuple[Path, dict]:
    """A tiny run trained with ``overrides`` and exported: its directory and model.json."""
    out = run("train", *TINY, *overrides, "train.record_every=0", "train.threads=1", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("run directory: "))
    run_dir = Path(line.split(": ", 1)[1])
    out = run("export", f"run={run_dir}", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    return run_dir, json.loads((run_dir / "best" / "model.json").read_text())


def _flies_alike_either_way(run_dir: Path) -> None:
    """20 episodes end alike through SB3 and through the file."""
    sb3 = _metrics(run_dir, {}, 20)
    ort = _metrics(run_dir, {"policy": "onnx"}, 20)
    assert sum(sb3["end_reasons"].values()) == 20
    assert ort["end_reasons"] == sb3["end_reasons"]
    assert ort["track_fraction"] == pytest.approx(sb3["track_fraction"], abs=1e-4)


def test_a_policy_with_a_memory_of_frames_exports_and_flies_as_sb3_does(tmp_path):
    """Trained on 3 frames 5 steps apart, the file takes 3 x 24 values, says so, and
    flies 20 episodes as SB3 flies them."""
    run_dir, info = _trained_and_exported(tmp_path, "env.obs_frames=3", "env.obs_frame_every=5")
    assert info["input"]["shape"] == ["batch", 3 * OBS_DIM]
    assert info["observation"]["dim"] == OBS_DIM and info["observation"]["blocks"][-1]["stop"] == 24
    history = info["observation"]["history"]
    assert (history["count"], history["every_steps"], history["every_s"]) == (3, 5, 0.1)
    assert info["parity"]["max_abs_diff"] <= 1e-5
    _flies_alike_either_way(run_dir)


def test_eval_refuses_a_broken_file_and_a_wrong_pair_of_actors(tmp_path, capsys):
    from swarmkit.apps.runs import check_actor
    from swarmkit.core.errors import ConfigError

    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"\x08\x07 not a model")
    line = _main(capsys, "eval", f"policy={junk}")
    assert f"policy={junk}: not a readable ONNX model" in line
    assert "no such file" in _main(capsys, "record", f"policy={tmp_path / 'none.onnx'}")
    assert "expected onnx" in _main(capsys, "eval", "policy=model.zip")
    with pytest.raises(ConfigError, match="give run=<run dir> with it"):
        check_actor({"policy": "onnx"}, "eval")
    with pytest.raises(ConfigError, match="brings its own config"):
        check_actor({"policy": "p.onnx", "run": "runs/x"}, "eval")
    with pytest.raises(ConfigError, match="exactly one of"):
        check_actor({"policy": "p.onnx", "controller": {"name": "waypoint"}}, "eval")


def test_a_policy_of_binned_actions_exports_and_flies_as_sb3_does(tmp_path):
    """21 bins per action entry: the graph computes the refined mode as SB3 does, and
    20 episodes end alike either way."""
    run_dir, info = _trained_and_exported(tmp_path, "algo.action_bins=21")
    assert info["output"]["shape"] == ["batch", 4]
    assert info["parity"]["max_abs_diff"] <= 1e-5
    _flies_alike_either_way(run_dir)
