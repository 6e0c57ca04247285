"""``swarmkit export``: a run's policy as one ONNX file that flies without Python, torch or pickles.

The graph folds the run's observation normalization, the actor network and the action
clipping together; its metadata (and a JSON file beside it) says what goes in and what
comes out. ``OnnxPolicy`` flies such a file through onnxruntime for ``eval`` and ``record``.
"""

from __future__ import annotations

import copy
import hashlib
import inspect
import json
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmkit.core.errors import ConfigError

INPUT = "obs"
OUTPUT = "action"
FORMAT = "swarmkit-policy/1"  # what the metadata holds and how; raised on a breaking change
OPSET = 17
# IR version 8 goes with opset 17; older runtimes refuse a newer IR, which the onnx
# package would write by default.
IR_VERSION = 8
PARITY_TOLERANCE = 1e-5  # largest |onnxruntime - SB3| action difference an export accepts
# The export flies the SB3 policy this long in the run's world to check the graph on
# real observations: worlds x steps, each world giving n_agents observations a step.
CHECK_WORLDS = 16
CHECK_STEPS = 64
# Config keys that make up the world a policy flies in; `swarmkit eval policy=<file>`
# takes them from the file, not from the installed defaults.
WORLD_KEYS = ("seed", "env", "world", "sensor", "dynamics", "reward")
FRAMES = {
    "world": "the world's fixed frame, z up (gravity along -z)",
    "body": "body frame of the agent: x forward, z along the thrust",
    "body->world": "rotation R(q) taking body vectors into the world frame, row-major",
    "-": "no frame (scalars)",
}


def _require_onnx() -> None:
    try:
        import onnx  # noqa: F401
        import onnxruntime  # noqa: F401
    except ImportError as exc:
        raise ConfigError(
            f"ONNX export and flight need the onnx extra ({exc.name} is missing): "
            "pip install 'swarmkit[onnx]'"
        ) from exc


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:300]}" if text else type(exc).__name__


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# -- the graph -----------------------------------------------------------------------


def actor_layers(model: Any, model_path: Path) -> list[tuple[str, Any]]:
    """The deterministic actor of an SB3 ``MlpPolicy`` as ``(op, params)`` steps.

    ``("Gemm", (W, b))`` for a linear layer (y = x W^T + b, as torch's ``Linear``), an
    activation's ONNX op with its attributes, and last, for a binned policy,
    ``("BinnedMode", (action_dim, bins))``: its logits to the refined mode. Anything else
    is refused: the graph must compute exactly what ``predict(deterministic=True)`` does.
    """
    from stable_baselines3.common.distributions import (
        DiagGaussianDistribution,
        StateDependentNoiseDistribution,
    )
    from stable_baselines3.common.torch_layers import FlattenExtractor
    from torch import nn

    from swarmkit.apps.policies import BinnedDistribution

    policy = model.policy
    refuse = f"{model_path}: cannot export {type(policy).__name__}"
    if not isinstance(getattr(policy, "pi_features_extractor", None), FlattenExtractor):
        raise ConfigError(f"{refuse}: only an MlpPolicy over a flat observation is exported")
    if policy.squash_output or not isinstance(
        policy.action_dist,
        DiagGaussianDistribution | StateDependentNoiseDistribution | BinnedDistribution,
    ):
        raise ConfigError(
            f"{refuse}: only unsquashed Gaussian or binned (algo.action_bins) actions are "
            "exported"
        )
    activations: dict[type, Callable[[nn.Module], tuple[str, dict]]] = {
        nn.ReLU: lambda m: ("Relu", {}),
        nn.Tanh: lambda m: ("Tanh", {}),
        nn.Sigmoid: lambda m: ("Sigmoid", {}),
        nn.ELU: lambda m: ("Elu", {"alpha": float(m.alpha)}),
        nn.LeakyReLU: lambda m: ("LeakyRelu", {"alpha": float(m.negative_slope)}),
    }
    steps: list[tuple[str, Any]] = []
    for module in [*policy.mlp_extractor.policy_net, policy.action_net]:
        if isinstance(module, nn.Linear):
            w = module.weight.detach().cpu().numpy().astype(np.float32)
            b = (
                module.bias.detach().cpu().numpy().astype(np.float32)
                if module.bias is not None
                else np.zeros(w.shape[0], dtype=np.float32)
            )
            steps.append(("Gemm", (w, b)))
        elif isinstance(module, nn.Identity):
            continue
        elif type(module) in activations:
            steps.append(activations[type(module)](module))
        else:
            raise ConfigError(f"{refuse}: its layer {type(module).__name__} has no ONNX form here")
    if isinstance(policy.action_dist, BinnedDistribution):
        steps.append(("BinnedMode", (policy.action_dist.action_dim, policy.action_dist.bins)))
    return steps


def binned_mode_nodes(x: str, y: str, action_dim: int, bins: int, const: Callable) -> list:
    """ONNX nodes from ``x``, (batch, action_dim * bins) logits, to ``y``, (batch,
    action_dim) actions: :func:`swarmkit.apps.policies.refined_mode`, the centres of the
    most likely bin and its two neighbours weighted by their probabilities."""
    from onnx import TensorProto, helper

    from swarmkit.apps.policies import bin_centres

    i64, f32 = np.int64, np.float32
    node = helper.make_node
    return [
        node("Reshape", [x, const("bins_shape", [0, action_dim, bins], i64)], ["logits"]),
        node("ArgMax", ["logits"], ["best"], axis=2, keepdims=1),
        node("Sub", [const("bin_index", np.arange(bins), i64), "best"], ["offset"]),
        node("Abs", ["offset"], ["distance"]),
        node("LessOrEqual", ["distance", const("one_bin", 1, i64)], ["near_bool"]),
        node("Cast", ["near_bool"], ["near"], to=TensorProto.FLOAT),
        node("ReduceMax", ["logits"], ["top"], axes=[2], keepdims=1),
        node("Sub", ["logits", "top"], ["shifted"]),
        node("Exp", ["shifted"], ["odds"]),
        node("Mul", ["odds", "near"], ["weight"]),
        node("Mul", ["weight", const("bin_centres", bin_centres(bins), f32)], ["moment"]),
        node("ReduceSum", ["moment", const("bin_axis", [2], i64)], ["moment_sum"], keepdims=0),
        node("ReduceSum", ["weight", "bin_axis"], ["weight_sum"], keepdims=0),
        node("Div", ["moment_sum", "weight_sum"], [y]),
    ]  # fmt: skip


def policy_graph(model: Any, norm: Any | None, model_path: Path) -> Any:
    """The ONNX model: raw observation (batch, obs_dim) -> action in [-1, 1] (batch, act_dim)."""
    from onnx import TensorProto, helper, numpy_helper

    obs_dim = int(model.observation_space.shape[0])
    act_dim = int(model.action_space.shape[0])
    nodes: list[Any] = []
    inits: list[Any] = []

    def const(name: str, value: Any, dtype: Any) -> str:
        inits.append(numpy_helper.from_array(np.asarray(value, dtype=dtype), name))
        return name

    x = INPUT
    if norm is not None and norm.norm_obs:
        rms = norm.obs_rms
        # VecNormalize.normalize_obs works in float64 (its statistics are float64) and
        # casts the result to float32; doing the same keeps the normalized observation
        # bit for bit what SB3 feeds the network.
        f64 = np.float64
        nodes += [
            helper.make_node("Cast", [x], ["obs_f64"], to=TensorProto.DOUBLE),
            helper.make_node(
                "Add",
                [const("obs_var", rms.var, f64), const("obs_epsilon", norm.epsilon, f64)],
                ["obs_var_eps"],
            ),
            helper.make_node("Sqrt", ["obs_var_eps"], ["obs_std"]),
            helper.make_node("Sub", ["obs_f64", const("obs_mean", rms.mean, f64)], ["obs_c"]),
            helper.make_node("Div", ["obs_c", "obs_std"], ["obs_z"]),
            helper.make_node(
                "Clip",
                [
                    "obs_z",
                    const("clip_obs_lo", -norm.clip_obs, f64),
                    const("clip_obs_hi", norm.clip_obs, f64),
                ],
                ["obs_z_clipped"],
            ),
            helper.make_node("Cast", ["obs_z_clipped"], ["obs_normalized"], to=TensorProto.FLOAT),
        ]
        x = "obs_normalized"
    for i, (op, params) in enumerate(actor_layers(model, model_path)):
        y = f"layer{i}"
        if op == "Gemm":
            w, b = params
            nodes.append(
                helper.make_node(
                    "Gemm",
                    [
                        x,
                        const(f"layer{i}.weight", w, np.float32),
                        const(f"layer{i}.bias", b, np.float32),
                    ],
                    [y],
                    transB=1,
                )
            )
        elif op == "BinnedMode":
            nodes += binned_mode_nodes(x, y, *params, const)
        else:
            nodes.append(helper.make_node(op, [x], [y], **params))
        x = y
    low = np.asarray(model.action_space.low, dtype=np.float32)
    high = np.asarray(model.action_space.high, dtype=np.float32)
    if not (np.all(low == low.min()) and np.all(high == high.max())):
        raise ConfigError(
            f"{model_path}: an action space with per-dimension bounds is not exported"
        )
    # predict() clips the Gaussian's mean to the action space; so does the graph.
    nodes.append(
        helper.make_node(
            "Clip",
            [
                x,
                const("action_lo", low.min(), np.float32),
                const("action_hi", high.max(), np.float32),
            ],
            [OUTPUT],
        )
    )
    graph = helper.make_graph(
        nodes,
        "swarmkit_policy",
        [helper.make_tensor_value_info(INPUT, TensorProto.FLOAT, ["batch", obs_dim])],
        [helper.make_tensor_value_info(OUTPUT, TensorProto.FLOAT, ["batch", act_dim])],
        inits,
    )
    onnx_model = helper.make_model(
        graph,
        opset_imports=[helper.make_opsetid("", OPSET)],
        producer_name="swarmkit",
        producer_version=_version(),
        doc_string=(
            "A swarmkit policy: raw observation -> deterministic action in [-1, 1], "
            "observation normalization and action clipping included. "
            "The metadata describes the observation and action."
        ),
    )
    onnx_model.ir_version = IR_VERSION
    return onnx_model


def _version() -> str:
    import swarmkit

    return str(swarmkit.__version__)


# -- the interface -------------------------------------------------------------------


def action_semantics(dynamics: Any) -> dict[str, Any]:
    """What each action dimension commands, from the dynamics config."""
    p = dynamics.params
    name = dynamics.plugin_name
    if name == "quadrotor":
        full = 4.0 * p.f_max
        rates = [float(w) for w in p.body_rate_max]
        return {
            "dynamics": name,
            "dim": 4,
            "components": [
                {
                    "index": 0,
                    "name": "collective_thrust",
                    "unit": "N",
                    "maps_to": "(a[0] + 1) / 2 * 4 f_max",
                    "at_minus_one": 0.0,
                    "at_plus_one": full,
                    "hover_action": float(dynamics.hover_action()[0]),
                },
                *(
                    {
                        "index": 1 + k,
                        "name": f"body_rate_{axis}",
                        "unit": "rad/s",
                        "frame": "body",
                        "maps_to": f"a[{1 + k}] * body_rate_max[{k}]",
                        "scale": rates[k],
                    }
                    for k, axis in enumerate("xyz")
                ),
            ],
            "mass_kg": float(p.mass),
            "f_max_n": float(p.f_max),
            "controller": "body-rate PID inside the dynamics (rate_kp, rate_ki, rate_kd)",
        }
    if name == "quadrotor_acceleration":
        return {
            "dynamics": name,
            "dim": 4,
            "components": [
                *(
                    {
                        "index": k,
                        "name": f"acceleration_{axis}",
                        "unit": "m/s^2",
                        "frame": "world" if k == 2 else p.frame,
                        "maps_to": f"a[{k}] * acceleration_max (gravity excluded)",
                        "scale": float(p.acceleration_max),
                    }
                    for k, axis in enumerate("xyz")
                ),
                {
                    "index": 3,
                    "name": "body_rate_z",
                    "unit": "rad/s",
                    "frame": "body",
                    "maps_to": "a[3] * body_rate_max[2]",
                    "scale": float(p.body_rate_max[2]),
                },
            ],
            "mass_kg": float(p.mass),
            "controller": "geometric attitude layer (attitude_gain, tilt_max), then the "
            "body-rate PID, inside the dynamics",
        }
    if name == "point_mass":
        return {
            "dynamics": name,
            "dim": 3,
            "components": [
                {
                    "index": k,
                    "name": f"acceleration_{axis}",
                    "unit": "m/s^2",
                    "frame": "world",
                    "maps_to": f"a[{k}] * accel_max",
                    "scale": float(p.accel_max),
                }
                for k, axis in enumerate("xyz")
            ],
        }
    return {"dynamics": name, "dim": int(dynamics.action_dim), "components": []}


def interface(
    env: Any,
    config: Mapping[str, Any],
    overrides: Sequence[str],
    model: Any,
    norm: Any | None,
    sources: Mapping[str, Any],
) -> dict[str, Any]:
    """Everything a user of the file needs besides the graph, as JSON-ready values."""
    sensor = env.sensor
    layout = sensor.layout
    frames, every = int(env.params.obs_frames), int(env.params.obs_frame_every)
    blocks = [
        {
            "name": c.name,
            "start": layout[c.name].start,
            "stop": layout[c.name].stop,
            "size": c.size,
            "frame": c.frame,
            "unit": c.unit,
            "vector": c.vector,
        }
        for c in sensor.components
    ]
    sensor_cfg = {**dict(config.get("sensor") or {}), "neighbours": env.n_agents - 1}
    return {
        "format": FORMAT,
        "swarmkit_version": _version(),
        "input": {"name": INPUT, "shape": ["batch", frames * sensor.obs_dim], "dtype": "float32"},
        "output": {
            "name": OUTPUT,
            "shape": ["batch", int(model.action_space.shape[0])],
            "dtype": "float32",
            "range": [-1.0, 1.0],
        },
        "observation": {
            "dim": int(sensor.obs_dim),
            "sensor": sensor.plugin_name,
            "blocks": blocks,
            "frames": {f: FRAMES.get(f, f) for f in dict.fromkeys(b["frame"] for b in blocks)},
            "raw": "unnormalized, as the env's sensor writes it; the graph normalizes",
            # The sensor's own account of its blocks: ray and sector order, padding ...
            "description": inspect.cleandoc(type(sensor).__doc__ or ""),
            # The input holds `count` such observations, newest first (blocks above index
            # the newest); a deployment keeps the last ones itself.
            "history": {
                "count": frames,
                "every_steps": every,
                "every_s": every * float(env.params.dt),
                "order": "newest first: [o(t), o(t - every), ..., o(t - (count - 1) every)]",
                "episode_start": "every frame holds the first observation",
            },
        },
        "sensor": sensor_cfg,
        "dt": float(env.params.dt),
        "n_agents": int(env.n_agents),
        "action": action_semantics(env.dynamics),
        "normalization": {
            "observations": bool(norm is not None and norm.norm_obs),
            "formula": "clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs), in float64",
            "epsilon": float(norm.epsilon) if norm is not None else None,
            "clip_obs": float(norm.clip_obs) if norm is not None else None,
            "action_clip": [-1.0, 1.0],
        },
        "network": {
            "layers": [
                list(p[0].shape[::-1]) if op == "Gemm" else op
                for op, p in actor_layers(model, Path(str(sources["model"])))
            ]
        },
        "source": dict(sources),
        "overrides": list(overrides),
        "config": dict(config),
    }


def _metadata(info: Mapping[str, Any]) -> dict[str, str]:
    """metadata_props are string pairs: one key per top-level entry, its value as JSON."""
    return {f"swarmkit.{k}": json.dumps(v, sort_keys=False) for k, v in info.items()}


def read_interface(path: Path, key: str = "policy") -> dict[str, Any]:
    """The interface stored in an exported file's metadata (through onnxruntime only)."""
    session = _session(path, key)
    return _interface_of(session, path, key)


def _interface_of(session: Any, path: Path, key: str) -> dict[str, Any]:
    props = session.get_modelmeta().custom_metadata_map
    info = {k[len("swarmkit.") :]: v for k, v in props.items() if k.startswith("swarmkit.")}
    if "format" not in info:
        raise ConfigError(
            f"{key}={path}: an ONNX model without swarmkit's metadata; export it with "
            f"`swarmkit export run=<run dir>`"
        )
    try:
        out = {k: json.loads(v) for k, v in info.items()}
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{key}={path}: unreadable swarmkit metadata ({_one_line(exc)})") from exc
    if out["format"] != FORMAT:
        raise ConfigError(
            f"{key}={path}: metadata format {out['format']!r}; this swarmkit reads {FORMAT!r}"
        )
    return out


def _session(path: Path, key: str, threads: int = 0) -> Any:
    _require_onnx()
    import onnxruntime as ort

    if not path.is_file():
        raise ConfigError(f"{key}={path}: no such file")
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.log_severity_level = 3
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own classes, one per failure
        raise ConfigError(f"{key}={path}: not a readable ONNX model ({_one_line(exc)})") from exc


# -- flying an exported file ---------------------------------------------------------


class OnnxPolicy:
    """An exported policy flown through onnxruntime: ``act(obs)`` for every agent at once.

    ``threads`` is onnxruntime's intra-op thread count (0: its own choice). One is the
    default: 256 agents through the quickstart's [128, 128] layers take about 0.4 ms on
    one thread, and a second one would spin against the simulator's Numba threads.
    """

    def __init__(self, path: Path, threads: int = 1, key: str = "policy") -> None:
        self.path = Path(path)
        self.session = _session(self.path, key, threads)
        self.interface = _interface_of(self.session, self.path, key)
        inp = self.session.get_inputs()[0]
        if inp.name != INPUT or len(inp.shape) != 2 or not isinstance(inp.shape[1], int):
            raise ConfigError(f"{key}={path}: the graph's input is {inp.name} {inp.shape}")
        self.obs_dim = int(inp.shape[1])
        self.act_dim = int(self.session.get_outputs()[0].shape[1])

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Actions (n, act_dim) for observations (n, obs_dim): one call for the whole batch."""
        x = np.ascontiguousarray(obs, dtype=np.float32)
        return self.session.run([OUTPUT], {INPUT: x})[0]

    def check_env(self, env: Any, key: str = "policy") -> None:
        """Refuse an env whose observations or actions are not those the file was made for."""
        got = int(env.observation_space.shape[0])
        if got != self.obs_dim:
            raise ConfigError(
                f"{key}={self.path}: the policy observes {self.obs_dim} values but this env "
                f"gives {got} (expected {self.obs_dim}, got {got}); "
                + (", ".join(self.differences(env)) or "the sensor's layout differs")
            )
        if int(env.action_space.shape[0]) != self.act_dim:
            raise ConfigError(
                f"{key}={self.path}: the policy gives {self.act_dim} action values but "
                f"dynamics={env.dynamics.plugin_name} takes {env.action_space.shape[0]}"
            )

    def differences(self, env: Any) -> list[str]:
        """What differs between the sensor and agent count of the file and of ``env``."""
        import dataclasses

        info = self.interface
        made = info.get("sensor", {})
        out = []
        if env.n_agents != info["n_agents"]:
            out.append(f"env.n_agents={env.n_agents} (made for {info['n_agents']})")
        history = info["observation"].get("history", {"count": 1, "every_steps": 1})
        frames, every = env.params.obs_frames, env.params.obs_frame_every
        if frames != history["count"]:
            out.append(f"env.obs_frames={frames} (made for {history['count']})")
        elif frames > 1 and every != history["every_steps"]:
            out.append(f"env.obs_frame_every={every} (made for {history['every_steps']})")
        name = env.sensor.plugin_name
        if name != info["observation"]["sensor"]:
            out.append(f"sensor={name} (made for {info['observation']['sensor']})")
        elif dataclasses.is_dataclass(env.sensor.params):
            now = dataclasses.asdict(env.sensor.params)
            for k, v in now.items():
                if k in made and made[k] != v:
                    out.append(f"sensor.{k}={v} (made for {made[k]})")
        return out


def onnx_actor(plain: Mapping[str, Any], env: Any) -> tuple[Callable, str, dict]:
    """``actor()`` for ``policy=onnx`` (a run's exported file) or ``policy=<file.onnx>``."""
    policy = str(plain["policy"])
    if policy == "onnx":
        from swarmkit.apps.runs import model_files

        run_dir = Path(str(plain["run"]))
        which = str(plain.get("checkpoint", "best"))
        path = run_export(run_dir, which)
        shown = path.relative_to(run_dir) if path.is_relative_to(run_dir) else path
        model = str(model_files(run_dir, which)[0])
        extra: dict[str, Any] = {"run": str(run_dir), "model": model}
    else:
        path = Path(policy).expanduser().resolve()
        shown = path
        extra = {}
    flyer = OnnxPolicy(path)
    flyer.check_env(env)
    # Where the file came from: its run and model, with their digests.
    extra.update(policy="onnx", onnx=str(path), source=flyer.interface["source"])
    return flyer.act, f"onnx policy {shown}", extra


def run_export(run_dir: Path, which: str) -> Path:
    """The run's exported file for checkpoint ``which``, exported first when missing or
    made from other model files than the run holds now."""
    from swarmkit.apps.runs import model_files

    model_path, stats_path = model_files(run_dir, which)
    out = default_out(model_path)
    if out.is_file():
        try:
            source = read_interface(out)["source"]
        except ConfigError:
            source = {}
        if source.get("model_sha256") == _sha256(model_path) and source.get("stats_sha256") == (
            _sha256(stats_path) if stats_path else None
        ):
            return out
    exported = export_run(run_dir, which, out)
    print(f"exported {exported.path} (max |onnx - sb3| {exported.parity['max_abs_diff']:.1e})")
    return exported.path


def expand_policy(args: list[str]) -> list[str]:
    """For ``policy=<file.onnx>``: put the overrides the file's run was made with first,
    so the composed config has the file's world (later overrides win, as with ``run=``)."""
    given = [a for a in args if a.startswith("policy=")]
    if not given:
        return args
    value = given[-1].split("=", 1)[1]
    if value == "onnx":
        return args
    if not value.endswith(".onnx"):
        raise ConfigError(
            f"policy={value}: expected onnx (with run=<run dir>: the run's exported file) "
            f"or the path of an exported .onnx file"
        )
    if any(a.startswith("run=") for a in args):
        return args  # check_actor refuses the pair with its own message
    path = Path(value).expanduser().resolve()
    info = read_interface(path)
    rest = [a for a in args if not a.startswith("policy=")]
    return [*info["overrides"], *rest, f"policy={path}"]


def policy_config(plain: dict[str, Any]) -> dict[str, Any]:
    """The config a flight of a trained policy uses: the world it trained in, then the overrides.

    The world (``WORLD_KEYS``) comes from what the policy trained with: for ``run=<dir>``
    the run's own ``config.yaml``, for ``policy=<file.onnx>`` the config embedded in the
    file. So a policy flies where it was trained even where today's config files say
    otherwise (an experiment edited since, a default changed); every override given on
    the command line (and the test flight's own, ``TEST_OVERRIDES``) is then taken from
    the composed config, key by key. ``+experiment=`` restates the whole config, so with
    it the composed config is used as it is. Where today's files would have flown the
    policy differently, one line on stderr names the settings.
    """
    from hydra.core.hydra_config import HydraConfig

    run, policy = plain.get("run"), plain.get("policy")
    if run is not None:
        trained = Trained.of_run(Path(str(run)))
    elif policy not in (None, "onnx"):
        info = read_interface(Path(str(policy)))
        source = f"policy={policy} flies the config embedded in the file"
        trained = Trained.of(info["config"], list(info["overrides"]), source)
    else:
        return plain
    return trained.fly(plain, list(HydraConfig.get().overrides.task))


@dataclass(frozen=True)
class Trained:
    """What a policy trained with: its resolved ``config``, the ``overrides`` that composed
    it, those overrides composed with today's config files (``today``), and where it
    comes from in words (``source``, for the note on what today's files would change)."""

    config: dict[str, Any]
    overrides: list[str]
    today: dict[str, Any]
    source: str

    @classmethod
    def of(cls, config: dict[str, Any], overrides: list[str], source: str) -> Trained:
        from swarmkit.core.config import compose
        from swarmkit.core.env import to_plain

        return cls(config, overrides, to_plain(compose(overrides)), source)

    @classmethod
    def of_run(cls, run_dir: Path, key: str = "run") -> Trained:
        """A run's: its ``config.yaml`` and ``.hydra/overrides.yaml``, for ``key=<run_dir>``
        (``run``: a flight of it; ``resume``: its training going on)."""
        config, overrides = run_config(run_dir, key)
        does = (
            "trains on with the config it started"
            if key == "resume"
            else "flies the config it trained"
        )
        return cls.of(config, overrides, f"{key}={run_dir} {does} with ({run_dir / 'config.yaml'})")

    def pin(
        self, composed: Mapping[str, Any], given: Sequence[str], keys: Sequence[str] = WORLD_KEYS
    ) -> dict[str, Any]:
        """``composed`` (from ``given``: these overrides, then the user's) with its ``keys``
        as trained, except what the user's overrides change."""
        n = len(self.overrides)
        typed = list(given[n:]) if list(given[:n]) == self.overrides else list(given)
        return flight_config(composed, self.config, typed, keys, self.today)

    def fly(
        self, composed: Mapping[str, Any], given: Sequence[str], keys: Sequence[str] = WORLD_KEYS
    ) -> dict[str, Any]:
        """:meth:`pin`, with the note on stderr where today's files would have differed."""
        out = self.pin(composed, given, keys)
        line = drift_line(self.source, composed, out, keys)
        if line:
            print(line, file=sys.stderr)
        return out


def drift_line(
    source: str,
    composed: Mapping[str, Any],
    flown: Mapping[str, Any],
    keys: Sequence[str] = WORLD_KEYS,
) -> str | None:
    """A line naming the settings under ``keys`` where ``flown`` (what the policy trained
    with) differs from ``composed`` (what today's config files give), or None where they
    agree."""
    changed = differences(
        {k: composed[k] for k in keys if k in composed},
        {k: flown[k] for k in keys if k in flown},
    )
    if not changed:
        return None
    shown = ", ".join(changed[:DRIFT_SHOWN]) + (
        f" and {len(changed) - DRIFT_SHOWN} more" if len(changed) > DRIFT_SHOWN else ""
    )
    return (
        f"note: {source}; today's config files differ on {shown}; give a setting as an "
        "override to use today's value"
    )


DRIFT_SHOWN = 6  # settings named in the drift line; the rest are counted


def differences(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[str]:
    """The dotted paths where config ``a`` differs from ``b`` (what a policy trained with),
    each with both values: ``'sensor.max_range (today 8.0, trained 6.0)'``."""
    out = []
    for path in diff_paths(a, b):
        now, then = _at(a, path), _at(b, path)
        name = ".".join(map(str, path))
        if then is _MISSING and _env_default(path) == now:
            continue  # an env setting newer than the run, whose default the run flies
        if then is _MISSING:
            out.append(f"{name} (today {now!r}, trained without it)")
        elif now is _MISSING:
            out.append(f"{name} (today without it, trained {then!r})")
        else:
            out.append(f"{name} (today {now!r}, trained {then!r})")
    return out


def _env_default(path: tuple) -> Any:
    """The default of an ``env`` setting at ``path``; ``_MISSING`` for any other path.

    The simulation reads a missing ``env`` key as its default, so a run whose config
    predates a setting flies that setting's default: no difference worth a note when
    today's files give the same value."""
    import dataclasses

    from swarmkit.core.simulation import EnvParams

    if len(path) != 2 or path[0] != "env":
        return _MISSING
    for f in dataclasses.fields(EnvParams):
        if f.name == path[1]:
            if f.default is not dataclasses.MISSING:
                return f.default
            return f.default_factory()  # type: ignore[misc]
    return _MISSING


def diff_paths(a: Any, b: Any, path: tuple = ()) -> list[tuple]:
    """The key paths where two plain configs differ, each down to its leaf or to the
    first key that one of them lacks."""
    if not (isinstance(a, Mapping) and isinstance(b, Mapping)):
        return [] if a == b else [path]
    out: list[tuple] = []
    for key in sorted(set(a) | set(b), key=str):
        if key in a and key in b:
            out.extend(diff_paths(a[key], b[key], (*path, key)))
        else:
            out.append((*path, key))
    return out


def flight_config(
    composed: Mapping[str, Any],
    embedded: Mapping[str, Any],
    overrides: Sequence[str],
    keys: Sequence[str] = WORLD_KEYS,
    baseline: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """``composed`` with its ``keys`` from ``embedded``, except what ``overrides`` (Hydra
    syntax) change: a key they set keeps the composed value, or stays deleted.

    ``baseline`` is the config composed without ``overrides``: a setting where it and
    ``composed`` differ changed through them (an interpolation that reads the key an
    override set, a group's default) and keeps the composed value too.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_overrides(list(overrides))
    if any(o.key_or_group == "experiment" for o in parsed):
        return dict(composed)
    out = copy.deepcopy(dict(composed))
    for key in keys:
        if key in embedded:
            out[key] = copy.deepcopy(embedded[key])
    changed = [o.key_or_group.split(".") for o in parsed]
    if baseline is not None:
        changed += [list(p) for p in diff_paths(composed, baseline)]
    for path in changed:
        if path[0] in keys:
            copy_at(composed, out, path)
    return out


def _at(tree: Any, path: Sequence[Any]) -> Any:
    """``tree[path[0]][path[1]]...``, or ``_MISSING``."""
    for k in path:
        if not isinstance(tree, Mapping) or k not in tree:
            return _MISSING
        tree = tree[k]
    return tree


def copy_at(src: Mapping[str, Any], dst: dict[str, Any], path: Sequence[Any]) -> None:
    """``dst[path] = src[path]``, or delete ``dst[path]`` where ``src`` has none."""
    node = _at(src, path)
    target = dst
    for k in path[:-1]:
        if not isinstance(target.get(k), dict):
            if node is _MISSING:
                return
            target[k] = {}
        target = target[k]
    if node is _MISSING:
        target.pop(path[-1], None)
    else:
        target[path[-1]] = copy.deepcopy(node)


_MISSING = object()


# -- exporting -----------------------------------------------------------------------


@dataclass
class Exported:
    path: Path
    json_path: Path
    info: dict[str, Any]
    parity: dict[str, Any]


def default_out(model_path: Path) -> Path:
    """Where a model's export goes unless ``out=`` says: beside it, ``<name>.onnx``."""
    return model_path.with_suffix(".onnx")


def run_config(run_dir: Path, key: str = "run") -> tuple[dict[str, Any], list[str]]:
    """A run's resolved config (``config.yaml``, what it trained with) and its overrides."""
    import yaml

    from swarmkit.apps.runs import run_overrides
    from swarmkit.core.config import compose
    from swarmkit.core.env import to_plain

    overrides = run_overrides(run_dir, key)
    resolved = run_dir / "config.yaml"
    if resolved.is_file():
        try:
            config = yaml.safe_load(resolved.read_text())
        except yaml.YAMLError as exc:
            raise ConfigError(f"{resolved}: not readable YAML ({_one_line(exc)})") from exc
        if not isinstance(config, dict):
            raise ConfigError(f"{resolved}: expected a mapping, got {type(config).__name__}")
    else:  # a run older than config.yaml: its overrides compose the same config
        config = to_plain(compose(overrides))
    return config, overrides


def recorded_observations(
    env: Any, act: Callable[[np.ndarray], np.ndarray], steps: int
) -> np.ndarray:
    """The observations ``env`` gives while ``act`` flies it for ``steps`` steps, stacked."""
    obs = env.reset()
    seen = [obs.copy()]
    for _ in range(steps - 1):
        obs, _, _ = env.step_arrays(act(obs))
        seen.append(obs.copy())
    return np.concatenate(seen)


def parity(
    flyer: OnnxPolicy, sb3_act: Callable[[np.ndarray], np.ndarray], obs: np.ndarray
) -> dict[str, Any]:
    """The largest difference between the file's and SB3's actions on ``obs``."""
    diff = np.abs(flyer.act(obs).astype(np.float64) - sb3_act(obs).astype(np.float64))
    return {
        "observations": int(len(obs)),
        "max_abs_diff": float(diff.max()),
        "tolerance": PARITY_TOLERANCE,
    }


def export_run(run_dir: Path, which: str = "best", out: Path | None = None) -> Exported:
    """Export checkpoint ``which`` of ``run_dir``; ``out`` defaults to beside the model.

    The file is checked against SB3 on observations of real flights in the run's world
    (and on far-out ones that hit the clipping) before it replaces anything at ``out``.
    """
    _require_onnx()
    import onnx

    from swarmkit.apps.evaluate import episodes_config
    from swarmkit.apps.runs import load_sb3, model_files, sb3_act
    from swarmkit.core.env import SwarmVecEnv

    run_dir = Path(run_dir)
    config, overrides = run_config(run_dir)
    model_path, stats_path = model_files(run_dir, which)
    out = default_out(model_path) if out is None else Path(out)
    if out.suffix != ".onnx":
        raise ConfigError(f"out={out}: an exported policy needs the suffix .onnx")
    model, norm = load_sb3(model_path, stats_path)
    flight = episodes_config(config, CHECK_WORLDS)
    flight["env"] = {**flight["env"], "collision_margin": 0.0}
    env = SwarmVecEnv(flight)
    want, got = model.observation_space.shape, env.observation_space.shape
    if want != got:
        raise ConfigError(
            f"{model_path}: the policy observes {want[0]} values but the run's config "
            f"({run_dir / 'config.yaml'}) gives {got[0]} (expected {want[0]}, got {got[0]})"
        )
    sources = {
        "run": str(run_dir),
        "model": str(
            model_path.relative_to(run_dir) if model_path.is_relative_to(run_dir) else model_path
        ),
        "model_sha256": _sha256(model_path),
        "stats": str(stats_path.relative_to(run_dir))
        if stats_path and stats_path.is_relative_to(run_dir)
        else (str(stats_path) if stats_path else None),
        "stats_sha256": _sha256(stats_path) if stats_path else None,
        "timesteps": int(model.num_timesteps),
    }
    graph = policy_graph(model, norm, model_path)
    info = interface(env, config, overrides, model, norm, sources)
    act = sb3_act(model, norm)
    obs = recorded_observations(env, act, CHECK_STEPS)
    # Far from anything flown: observations that the normalization clips at +-clip_obs
    # and actions that the graph clips at +-1.
    rng = np.random.default_rng(0)
    far = (rng.standard_normal((256, obs.shape[1])) * 1e3).astype(np.float32)
    obs = np.concatenate([obs, far])

    out.parent.mkdir(parents=True, exist_ok=True)
    json_path = out.with_suffix(".json")
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    tmp_json = json_path.with_name(f".{json_path.name}.{os.getpid()}.tmp")
    try:
        onnx.helper.set_model_props(graph, _metadata(info))
        onnx.checker.check_model(graph)
        onnx.save(graph, str(tmp))
        checked = parity(OnnxPolicy(tmp, threads=1, key="out"), act, obs)
        if not checked["max_abs_diff"] <= PARITY_TOLERANCE:
            raise ConfigError(
                f"{model_path}: the exported graph's actions differ from SB3's by up to "
                f"{checked['max_abs_diff']:.3g} on {checked['observations']} observations "
                f"(allowed {PARITY_TOLERANCE:g}); nothing written"
            )
        # The parity goes into the JSON only: the graph was checked as it is saved.
        tmp_json.write_text(json.dumps({**info, "parity": checked}, indent=2) + "\n")
        os.replace(tmp_json, json_path)
        os.replace(tmp, out)
    finally:
        for t in (tmp, tmp_json):
            t.unlink(missing_ok=True)
    return Exported(out, json_path, info, checked)


# -- latency -------------------------------------------------------------------------


def latency(
    path: Path, batches: Sequence[int] = (1, 256), calls: int = 20000, seconds: float = 2.0
) -> list[dict[str, Any]]:
    """Inference time of the file through onnxruntime on one thread, per batch size.

    Every call is timed on its own (after 200 untimed ones), up to ``calls`` calls or
    ``seconds`` per batch size, on random observations of the file's size.
    """
    import onnxruntime as ort

    flyer = OnnxPolicy(path, threads=1)
    rng = np.random.default_rng(0)
    rows = []
    for batch in batches:
        x = rng.standard_normal((batch, flyer.obs_dim)).astype(np.float32)
        run = flyer.session.run
        feed = {INPUT: x}
        for _ in range(200):
            run([OUTPUT], feed)
        times = []
        t_end = time.perf_counter_ns() + int(seconds * 1e9)
        for _ in range(calls):
            t0 = time.perf_counter_ns()
            run([OUTPUT], feed)
            times.append(time.perf_counter_ns() - t0)
            if t0 > t_end:
                break
        us = np.asarray(times, dtype=np.float64) * 1e-3
        rows.append(
            {
                "batch": batch,
                "calls": len(us),
                "median_us": float(np.median(us)),
                "p99_us": float(np.percentile(us, 99)),
                "mean_us": float(us.mean()),
                "per_agent_median_us": float(np.median(us) / batch),
                "threads": 1,
                "onnxruntime": ort.__version__,
            }
        )
    return rows


def print_latency(rows: Sequence[Mapping[str, Any]], path: Path) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from swarmkit.apps.bench import _cpu_model

    table = Table(title=escape(f"onnxruntime inference of {path.name}, 1 thread [us]"))
    for col in ("batch", "calls", "median", "p99", "median per agent"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(
            str(r["batch"]),
            str(r["calls"]),
            f"{r['median_us']:.1f}",
            f"{r['p99_us']:.1f}",
            f"{r['per_agent_median_us']:.2f}",
        )
    Console().print(table)
    print(f"on {_cpu_model()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")


# -- the command ---------------------------------------------------------------------

USAGE = "run=<run dir> [checkpoint=best] [out=<file.onnx>] [--bench] | policy=<file.onnx> --bench"


def parse_args(args: Sequence[str]) -> dict[str, Any]:
    """``key=value`` arguments and ``--bench``; anything else is refused."""
    keys = ("run", "checkpoint", "out", "policy")
    parsed: dict[str, Any] = {"bench": False}
    for a in args:
        if a == "--bench":
            parsed["bench"] = True
            continue
        key, sep, value = a.partition("=")
        if not sep or key not in keys or not value:
            raise ConfigError(f"export: unexpected argument {a!r}; usage: swarmkit export {USAGE}")
        parsed[key] = value
    if ("run" in parsed) == ("policy" in parsed):
        raise ConfigError(
            "export needs exactly one of run=<run dir> or policy=<file.onnx>; "
            f"usage: swarmkit export {USAGE}"
        )
    if "policy" in parsed and (not parsed["bench"] or {"checkpoint", "out"} & set(parsed)):
        raise ConfigError(
            "export policy=<file.onnx> times an exported file: give it with --bench alone"
        )
    return parsed


def export_command(args: list[str]) -> int:
    """``swarmkit export run=<run dir> [checkpoint=best] [out=<file.onnx>] [--bench]``."""
    parsed = parse_args(args)
    _require_onnx()
    if "policy" in parsed:
        path = Path(parsed["policy"]).expanduser().resolve()
        OnnxPolicy(path)  # a bad file fails here, in one line
    else:
        run_dir = Path(parsed["run"]).expanduser().resolve()
        out = Path(parsed["out"]).expanduser().resolve() if "out" in parsed else None
        done = export_run(run_dir, parsed.get("checkpoint", "best"), out)
        info = done.info
        blocks = ", ".join(f"{b['name']} {b['size']}" for b in info["observation"]["blocks"])
        print(f"wrote {done.path} and {done.json_path.name} beside it")
        print(
            f"  input {INPUT} (batch, {info['input']['shape'][1]}) float32, raw: {blocks}; "
            f"output {OUTPUT} (batch, {info['output']['shape'][1]}) in [-1, 1]"
        )
        print(
            f"  checked against SB3 on {done.parity['observations']} observations: "
            f"max |onnx - sb3| = {done.parity['max_abs_diff']:.2e} "
            f"(allowed {PARITY_TOLERANCE:g})"
        )
        print(f"fly it with: swarmkit eval policy={done.path}")
        path = done.path
    if parsed["bench"]:
        rows = latency(path)
        print_latency(rows, path)
        json_path = path.with_suffix(".json")
        if json_path.is_file():
            from swarmkit.apps.bench import machine

            data = json.loads(json_path.read_text())
            data["latency"] = {"rows": rows, "machine": machine()}
            tmp = json_path.with_name(f".{json_path.name}.{os.getpid()}.tmp")
            tmp.write_text(json.dumps(data, indent=2) + "\n")
            os.replace(tmp, json_path)
            print(f"wrote the timings into {json_path}")
    return 0
