"""``swarmkit train``: PPO over the swarm env, one policy shared by every agent.

Read top to bottom: build the env, wrap it in observation/reward normalization, build
PPO from the ``algo`` config, attach the callbacks (metrics, evaluation with the best
checkpoint kept, periodic checkpoints, path plots, progress bar), learn, save.
The run directory is Hydra's output folder: ``runs/train/<date_time>``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarmkit.core.errors import ConfigError, require
from swarmkit.core.procedural import HELD_OUT_START
from swarmkit.core.registry import make_params

# The regression losses of train.imitation.loss.
LOSSES = ("mse", "l1")


@dataclass
class AlgoParams:
    """The ``algo`` config group: PPO's settings (Stable-Baselines3 names)."""

    name: str = "ppo"  # label of the settings
    policy_net: list[int] = field(default_factory=lambda: [128, 128])  # actor hidden layers
    value_net: list[int] = field(default_factory=lambda: [128, 128])  # critic hidden layers
    activation: str = "relu"  # relu | tanh
    n_steps: int = 64  # steps per env (agent) per rollout; rollout = n_steps * n_agents_total
    batch_size: int = 4096  # minibatch size, samples
    n_epochs: int = 5  # passes over each rollout
    learning_rate: float = 3e-4  # initial learning rate
    learning_rate_final: float | None = 3e-5  # linear decay to this value; null: constant
    gamma: float = 0.98  # discount
    gae_lambda: float = 0.95  # GAE lambda
    clip_range: float = 0.2  # PPO clip epsilon (eq. 4.3)
    ent_coef: float = 0.0  # entropy bonus
    vf_coef: float = 0.5  # value loss weight
    max_grad_norm: float = 0.5  # gradient clipping
    target_kl: float | None = None  # stop an update's epochs early past this KL
    log_std_init: float = -1.0  # initial log std of the Gaussian policy
    # Each action entry a histogram over this many bins, centred from -1 to 1, instead of
    # a Gaussian (swarmkit.apps.policies); null: the Gaussian.
    action_bins: int | None = None
    normalize_obs: bool = True  # running mean/std normalization of observations
    normalize_reward: bool = True  # running normalization of returns
    device: str = "cpu"  # torch device

    def __post_init__(self) -> None:
        require(self.activation in ("relu", "tanh"), "activation", self.activation, "relu or tanh")
        require(
            all(n > 0 for n in self.policy_net),
            "policy_net",
            self.policy_net,
            "positive layer sizes",
        )
        require(
            all(n > 0 for n in self.value_net), "value_net", self.value_net, "positive layer sizes"
        )
        require(self.n_steps >= 1, "n_steps", self.n_steps, "must be at least 1")
        require(self.batch_size >= 2, "batch_size", self.batch_size, "must be at least 2")
        require(self.n_epochs >= 1, "n_epochs", self.n_epochs, "must be at least 1")
        require(self.learning_rate > 0, "learning_rate", self.learning_rate, "must be positive")
        require(0 < self.gamma <= 1, "gamma", self.gamma, "must lie in (0, 1]")
        require(0 <= self.gae_lambda <= 1, "gae_lambda", self.gae_lambda, "must lie in [0, 1]")
        bins = self.action_bins
        require(bins is None or bins >= 2, "action_bins", bins, "at least 2, or null (Gaussian)")


@dataclass
class CurriculumParams:
    """``train.curriculum``: a world generator parameter that moves on as training succeeds."""

    # A field the world draws its layouts with (n_columns, column_radius, clearance of
    # random_columns; n_trees, trunk_radius ... of forest) or random_track.<field>.
    param: str
    # The parameter's value at each stage, in its own unit: one value or [low, high].
    stages: list[Any]
    promote_at: float = 0.8  # -, success rate over the window that moves to the next stage
    window: int = 200  # count, the last finished training episodes (worlds) it is taken over

    def __post_init__(self) -> None:
        require(len(self.stages) >= 1, "stages", self.stages, "needs at least one stage")
        require(
            0.0 <= self.promote_at <= 1.0,
            "promote_at",
            self.promote_at,
            "a success rate in [0, 1]",
        )
        require(self.window >= 1, "window", self.window, "at least 1 episode")


@dataclass
class SwarmParams:
    """One entry of ``train.imitation.swarms``: worlds of another swarm size, flown beside
    the training env in the imitation phase (:class:`swarmkit.apps.imitation.SideSwarm`)."""

    n_agents: int  # agents per world
    n_worlds: int = 8  # worlds simulated in parallel

    def __post_init__(self) -> None:
        require(self.n_agents >= 1, "n_agents", self.n_agents, "must be at least 1")
        require(self.n_worlds >= 1, "n_worlds", self.n_worlds, "must be at least 1")


@dataclass
class ImitationParams:
    """``train.imitation``: the teacher and the phase's budget."""

    teacher: str  # a controller plugin (conf/controller/): boids, pacnav, waypoint
    teacher_params: dict[str, Any] = field(default_factory=dict)  # its parameters (else defaults)
    # Agent-steps of the imitation phase, counted in train.total_timesteps (0: none, for
    # a policy loaded by train.init_from that PPO fine-tunes under the anchor below).
    steps: int = 10_000_000
    # Fraction of the phase over which the teacher's share of worlds falls from 1 to 0.
    teacher_share_span: float = 0.5
    learning_rate: float = 1e-3  # Adam step size of the regression at the phase's start
    # Linear decay over the phase to this step size; null: learning_rate throughout.
    learning_rate_final: float | None = None
    batch_size: int = 4096  # samples per gradient step
    updates: int = 8  # gradient steps after each rollout of algo.n_steps steps
    buffer: int = 2_000_000  # most recent samples kept for the regression
    critic_warmup: int = 2_000_000  # agent-steps of PPO after the phase with the actor frozen
    # Std of Gaussian noise on every action flown during the phase, teacher's or policy's
    # (action units: 1 is a full command); the labels stay the teacher's clean actions.
    action_noise: float = 0.0
    # Once no world is flown by the teacher, it labels every label_every-th step only (a
    # stateless teacher, the planner): consecutive steps' states differ little, and the
    # steps left out cost the env's step alone.
    label_every: int = 1
    # Regression steps on the teacher's labels after each PPO rollout once the critic's
    # warm-up is over (0: none): the labels keep PPO's policy near the teacher's.
    anchor_updates: int = 0
    # Prioritized minibatches: each sample drawn with probability proportional to (its
    # squared error + priority_floor) ** priority; 0: uniformly.
    priority: float = 0.0
    priority_floor: float = 1e-3
    # The regression's loss on each action entry: mse (squared error: the labels' mean
    # given the observation) or l1 (absolute error: their median).
    loss: str = "mse"
    # Worlds of other swarm sizes that the policy flies and the teacher labels beside the
    # training env, in the imitation phase only (their steps are not counted in
    # train.total_timesteps): the policy learns crowds it would otherwise never meet.
    swarms: list[SwarmParams] = field(default_factory=list)

    def __post_init__(self) -> None:
        require(self.steps >= 0, "steps", self.steps, "must be >= 0 (0: no phase)")
        require(
            0.0 <= self.teacher_share_span <= 1.0,
            "teacher_share_span",
            self.teacher_share_span,
            "a fraction of the phase in [0, 1]",
        )
        require(self.learning_rate > 0, "learning_rate", self.learning_rate, "must be positive")
        final = self.learning_rate_final
        require(final is None or final > 0, "learning_rate_final", final, "must be > 0, or null")
        require(self.batch_size >= 1, "batch_size", self.batch_size, "must be at least 1")
        require(self.updates >= 1, "updates", self.updates, "must be at least 1")
        require(
            self.buffer >= self.batch_size,
            "buffer",
            self.buffer,
            f"must hold at least one batch (batch_size={self.batch_size})",
        )
        require(self.critic_warmup >= 0, "critic_warmup", self.critic_warmup, "must be >= 0")
        require(self.action_noise >= 0, "action_noise", self.action_noise, "a std >= 0")
        require(self.label_every >= 1, "label_every", self.label_every, "must be at least 1")
        require(self.anchor_updates >= 0, "anchor_updates", self.anchor_updates, "must be >= 0")
        require(self.priority >= 0, "priority", self.priority, "an exponent >= 0 (0: uniform)")
        require(self.priority_floor > 0, "priority_floor", self.priority_floor, "must be positive")
        require(self.loss in LOSSES, "loss", self.loss, f"one of {', '.join(LOSSES)}")

    def regression_rate(self, done: int) -> float:
        """The regression's step size ``done`` agent-steps into the phase."""
        if self.learning_rate_final is None or self.steps <= 0:
            return self.learning_rate
        progress = min(1.0, done / self.steps)
        return self.learning_rate + (self.learning_rate_final - self.learning_rate) * progress

    def teacher_share(self, done: int) -> float:
        """The probability that a world is flown by the teacher, ``done`` steps into training."""
        span = self.teacher_share_span * self.steps
        if span <= 0:
            return 0.0
        return float(max(0.0, 1.0 - done / span))


@dataclass
class InitParams:
    """``train.init_from``: a trained policy the training starts from, not a random one."""

    run: str  # the run directory that holds it
    checkpoint: str = "best"  # best, final, latest or the path of a model .zip in the run
    # Agent-steps of PPO at the start with the actor frozen, while the critic learns
    # the loaded policy's values under this training's reward.
    critic_warmup: int = 0

    def __post_init__(self) -> None:
        require(self.critic_warmup >= 0, "critic_warmup", self.critic_warmup, "must be >= 0")


@dataclass
class TrainParams:
    """The ``train`` config group: budget and what a run writes."""

    total_timesteps: int = 20_000_000  # agent-steps of experience
    eval_every: int = 1_000_000  # agent-steps between evaluations (0: never)
    eval_episodes: int = 32  # seeded episodes per evaluation
    checkpoint_every: int = 2_000_000  # agent-steps between checkpoints (0: never)
    plot_every: int = 1  # path plot at every n-th evaluation (0: never)
    threads: int = 2  # torch and Numba threads for this job
    progress: bool = True  # show a progress bar
    record_every: int = 50  # policy updates between recorded evaluation flights (0: never)
    stop_success: float | None = None  # stop once an evaluation reaches this success (null: never)
    max_minutes: float | None = None  # stop after this much wall-clock time (null: never)
    select_top: int = 3  # best evaluations whose models are flown again at the end (0: none)
    select_episodes: int = 100  # episodes each of them (and the final model) flies then
    # The collision margin at the end of its span (null: env.collision_margin throughout),
    # m; it moves linearly from env.collision_margin over the span's fractions of
    # total_timesteps. Evaluations and the selection fly at this final margin.
    collision_margin_final: float | None = None
    collision_margin_span: list[float] = field(default_factory=lambda: [0.0, 1.0])
    # Moves a world generator parameter through stages as the training success rises
    # (null: the configured world throughout); evaluations fly the configured world.
    curriculum: CurriculumParams | None = None
    # A controller plugin the policy imitates before PPO (null: PPO from scratch);
    # swarmkit/apps/imitation.py.
    imitation: ImitationParams | None = None
    # A trained policy to start from: its actor and critic weights and its observation
    # statistics (null: a random policy). The optimizer, the reward statistics, the
    # exploration noise (algo.log_std_init) and the step count start afresh.
    init_from: InitParams | None = None

    def __post_init__(self) -> None:
        require(
            self.total_timesteps >= 1, "total_timesteps", self.total_timesteps, "must be at least 1"
        )
        require(self.eval_episodes >= 1, "eval_episodes", self.eval_episodes, "must be at least 1")
        require(self.threads >= 1, "threads", self.threads, "must be at least 1")
        require(self.select_top >= 0, "select_top", self.select_top, "must be 0 (off) or more")
        require(
            1 <= self.select_episodes <= 4096,
            "select_episodes",
            self.select_episodes,
            "an integer from 1 to 4096",
        )
        require(
            self.stop_success is None or 0.0 <= self.stop_success <= 1.0,
            "stop_success",
            self.stop_success,
            "a success rate in [0, 1] or null",
        )
        require(
            self.stop_success is None or self.eval_every > 0,
            "stop_success",
            self.stop_success,
            "needs evaluations: train.eval_every > 0",
        )
        require(
            self.max_minutes is None or self.max_minutes > 0,
            "max_minutes",
            self.max_minutes,
            "a positive number of minutes or null",
        )
        require(
            self.collision_margin_final is None or self.collision_margin_final >= 0,
            "collision_margin_final",
            self.collision_margin_final,
            "a margin >= 0 (m) or null (keep env.collision_margin)",
        )
        span = list(self.collision_margin_span)
        require(
            len(span) == 2 and 0.0 <= span[0] <= span[1] <= 1.0,
            "collision_margin_span",
            span,
            "[begin, end]: fractions of total_timesteps with 0 <= begin <= end <= 1",
        )
        if self.imitation is not None:
            require(
                self.imitation.steps <= self.total_timesteps,
                "imitation.steps",
                self.imitation.steps,
                f"its steps must fit in total_timesteps={self.total_timesteps}",
            )
        if self.imitation is not None and self.init_from is not None:
            require(
                self.init_from.critic_warmup == 0,
                "init_from.critic_warmup",
                self.init_from.critic_warmup,
                "must be 0 with train.imitation, whose phase trains the actor first "
                "(its own critic_warmup follows the phase)",
            )


def _ppo_kwargs(algo: AlgoParams, n_envs: int) -> dict[str, Any]:
    import torch.nn as nn

    rollout = algo.n_steps * n_envs
    if algo.batch_size > rollout:
        raise ConfigError(
            f"algo.batch_size={algo.batch_size}: larger than the rollout of n_steps x agents "
            f"= {algo.n_steps} x {n_envs} = {rollout}; lower it or raise algo.n_steps"
        )
    lr0, lr1 = algo.learning_rate, algo.learning_rate_final
    learning_rate = lr0 if lr1 is None else (lambda remaining: lr1 + (lr0 - lr1) * remaining)
    policy_kwargs: dict[str, Any] = dict(
        net_arch=dict(pi=list(algo.policy_net), vf=list(algo.value_net)),
        activation_fn=nn.ReLU if algo.activation == "relu" else nn.Tanh,
        log_std_init=algo.log_std_init,
    )
    policy: Any = "MlpPolicy"
    if algo.action_bins is not None:
        from swarmkit.apps.policies import BinnedPolicy

        policy, policy_kwargs["bins"] = BinnedPolicy, algo.action_bins
    return dict(
        policy=policy,
        n_steps=algo.n_steps,
        batch_size=algo.batch_size,
        n_epochs=algo.n_epochs,
        learning_rate=learning_rate,
        gamma=algo.gamma,
        gae_lambda=algo.gae_lambda,
        clip_range=algo.clip_range,
        ent_coef=algo.ent_coef,
        vf_coef=algo.vf_coef,
        max_grad_norm=algo.max_grad_norm,
        target_kl=algo.target_kl,
        device=algo.device,
        policy_kwargs=policy_kwargs,
    )


def side_swarms(
    params: ImitationParams, plain: dict[str, Any], shape: tuple[int, ...]
) -> list[Any]:
    """The side swarms of ``train.imitation.swarms``: the training config with each entry's
    ``n_agents`` and ``n_worlds``, seeded apart from the training env, each with its own
    teacher. ``shape`` is the training env's observation shape, which theirs must match."""
    from swarmkit.apps.imitation import SWARM_SEED_OFFSET, SideSwarm, build_teacher
    from swarmkit.core.env import SwarmVecEnv

    swarms = []
    for i, swarm in enumerate(params.swarms):
        seed = int(plain.get("seed", 0)) + SWARM_SEED_OFFSET + 1000 * i
        env_cfg = {**plain.get("env", {}), "n_agents": swarm.n_agents, "n_worlds": swarm.n_worlds}
        where = f"train.imitation.swarms[{i}]"
        try:
            env = SwarmVecEnv({**plain, "env": env_cfg, "seed": seed})
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if env.observation_space.shape != shape:
            raise ConfigError(
                f"{where}: {swarm.n_agents} agents observe {env.observation_space.shape[0]} "
                f"values, the training env's {plain.get('env', {}).get('n_agents', 4)} observe "
                f"{shape[0]}; one policy flies both only with observations of one size: "
                f"set sensor.n_neighbours to a count both swarms have"
            )
        swarms.append(SideSwarm(env, build_teacher(params, env), seed))
    return swarms


def with_margin(plain: dict[str, Any], margin: float) -> dict[str, Any]:
    """``plain`` with ``env.collision_margin`` set to ``margin``."""
    return {**plain, "env": {**plain.get("env", {}), "collision_margin": margin}}


def set_threads(n: int) -> None:
    """Limit torch and Numba to ``n`` threads so parallel jobs do not oversubscribe."""
    import numba
    import torch

    torch.set_num_threads(n)
    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))


def refuse_held_out(plain: dict) -> None:
    """Training never sees the layouts and tracks reserved for evaluation."""
    seed = (plain.get("world") or {}).get("layout_seed")
    if seed is not None and int(seed) >= HELD_OUT_START:
        raise ConfigError(
            f"world.layout_seed={seed}: seeds from {HELD_OUT_START} on are held out for "
            f"evaluation; train with world.layout_seed=null (the training stream) or a seed "
            f"below {HELD_OUT_START}"
        )


def start_from(model: Any, venv: Any, init: InitParams, log_std: float) -> Path:
    """Load ``init``'s policy into ``model`` and its observation statistics into ``venv``.

    Returns the model file loaded. The loaded network must observe and act with this
    training's sizes and have its layers; one that does not is refused in one line.
    """
    import torch

    from swarmkit.apps.runs import load_model, load_stats, model_files

    where = f"train.init_from.run={init.run}"
    run_dir = Path(init.run).expanduser()
    if not run_dir.is_dir():
        raise ConfigError(f"{where}: not a directory; give the run directory of a training")
    try:
        model_path, stats_path = model_files(run_dir, init.checkpoint)
    except ConfigError as exc:
        raise ConfigError(f"train.init_from: {exc}") from None
    source = load_model(model_path, where, device=model.device)
    for what, theirs, ours in (
        ("observes", source.observation_space, model.observation_space),
        ("acts with", source.action_space, model.action_space),
    ):
        if theirs.shape != ours.shape:
            raise ConfigError(
                f"{where}: its policy {what} {theirs.shape[0]} values but this training's "
                f"env has {ours.shape[0]}; keep the run's sensor, env.n_agents and "
                "sensor.n_neighbours"
            )
    try:
        model.policy.load_state_dict(source.policy.state_dict())
    except RuntimeError:
        raise ConfigError(
            f"{where}: its networks differ from algo.policy_net, algo.value_net and "
            "algo.action_bins; give the run's"
        ) from None
    if hasattr(model.policy, "log_std"):
        with torch.no_grad():
            model.policy.log_std.fill_(log_std)
    normalizes = hasattr(venv, "obs_rms") and venv.norm_obs
    stats = load_stats(stats_path, venv.venv, where) if stats_path is not None else None
    if normalizes != (stats is not None and stats.norm_obs):
        trained = "with" if not normalizes else "without"
        raise ConfigError(
            f"{where}: {model_path} was trained {trained} observation normalization; set "
            f"algo.normalize_obs={str(not normalizes).lower()}"
        )
    if normalizes:
        venv.obs_rms = stats.obs_rms.copy()
    return model_path


def train(cfg: Any, run_dir: Path, resume: bool = False) -> Path:
    """Train PPO as ``cfg`` says, writing everything into ``run_dir``; returns the final model."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.vec_env import VecNormalize

    from swarmkit.apps.callbacks import (
        Checkpoints,
        Curriculum,
        Evaluator,
        MarginSchedule,
        ProgressBar,
        SwarmMetrics,
        WallClockLimit,
        save_pair,
    )
    from swarmkit.apps.evaluate import episodes_config
    from swarmkit.apps.runs import (
        latest_checkpoint,
        load_model,
        load_stats,
        save_model,
        save_stats,
    )
    from swarmkit.apps.selection import EVAL_SEED_OFFSET, restore_best
    from swarmkit.core.env import SwarmVecEnv, to_plain

    plain = to_plain(cfg)
    algo: AlgoParams = make_params(AlgoParams, plain.get("algo", {}), "algo")
    tp: TrainParams = make_params(TrainParams, plain.get("train", {}), "train")
    refuse_held_out(plain)
    if algo.action_bins is not None and tp.imitation is not None and tp.imitation.loss != "mse":
        raise ConfigError(
            f"train.imitation.loss={tp.imitation.loss}: a policy of binned actions "
            f"(algo.action_bins={algo.action_bins}) fits its histograms by cross-entropy; "
            "the loss applies to the Gaussian policy (algo.action_bins=null)"
        )
    set_threads(tp.threads)

    start_margin = float(plain.get("env", {}).get("collision_margin", 0))
    final_margin = start_margin if tp.collision_margin_final is None else tp.collision_margin_final
    # The env checks its world and starts at the widest margin it will fly; evaluations
    # and the selection fly at the final one.
    env = SwarmVecEnv(with_margin(plain, max(start_margin, final_margin)))
    plain = with_margin(plain, final_margin)
    venv = VecNormalize(
        env, norm_obs=algo.normalize_obs, norm_reward=algo.normalize_reward, gamma=algo.gamma
    )
    kwargs = _ppo_kwargs(algo, env.num_envs)
    done_steps = 0
    restore_best(run_dir)
    if resume:
        found = latest_checkpoint(run_dir)
        if found is None:
            raise ConfigError(
                f"resume={run_dir}: no checkpoints/model_<steps>_steps.zip to resume from"
            )
        model_path, stats_path = found
        where = f"resume={run_dir}"
        if stats_path is not None:
            venv = load_stats(stats_path, env, where)
        model = load_model(
            model_path,
            where,
            env=venv,
            device=algo.device,
            custom_objects={"learning_rate": kwargs["learning_rate"]},
        )
        done_steps = model.num_timesteps
        print(f"resuming {run_dir} from {model_path.name} at {done_steps} steps")
    else:
        model = PPO(
            env=venv,
            seed=int(plain.get("seed", 0)),
            verbose=0,
            tensorboard_log=str(run_dir / "tb"),
            **kwargs,
        )
        if tp.init_from is not None:
            loaded = start_from(model, venv, tp.init_from, algo.log_std_init)
            print(f"starting from {loaded}")

    eval_cfg = episodes_config(plain, tp.eval_episodes, EVAL_SEED_OFFSET)
    callbacks: list[Any] = [SwarmMetrics()]
    if tp.curriculum is not None:
        # Only the training env moves through the stages; the evaluation, selection and
        # recording envs are built from the config and fly the configured world.
        curriculum = Curriculum(tp.curriculum, env, run_dir, done_steps)
        callbacks.append(curriculum)
        if resume:
            print(f"curriculum: {curriculum.describe()}")
    if start_margin != final_margin:
        callbacks.append(
            MarginSchedule(start_margin, final_margin, tp.collision_margin_span, tp.total_timesteps)
        )
    if tp.eval_every > 0:
        callbacks.append(
            Evaluator(
                SwarmVecEnv(eval_cfg),
                run_dir,
                tp.eval_every,
                tp.plot_every,
                stop_success=tp.stop_success,
                keep_top=tp.select_top,
            )
        )
    if tp.max_minutes is not None:
        callbacks.append(WallClockLimit(tp.max_minutes))
    if tp.record_every > 0:
        from swarmkit.apps.recording import RecordingCallback, recording_config

        callbacks.append(
            RecordingCallback(SwarmVecEnv(recording_config(eval_cfg)), run_dir, tp.record_every)
        )
    if tp.checkpoint_every > 0:
        callbacks.append(
            Checkpoints(run_dir / "checkpoints", max(tp.checkpoint_every // env.num_envs, 1))
        )
    if tp.progress:
        callbacks.append(ProgressBar(tp.total_timesteps))
    from swarmkit.apps.imitation import FrozenActor

    if tp.init_from is not None and tp.init_from.critic_warmup > 0:
        callbacks.append(FrozenActor(0, tp.init_from.critic_warmup))
    imitation = tp.imitation
    if imitation is not None:
        from swarmkit.apps.imitation import build_teacher

        teacher = build_teacher(imitation, env)  # a wrong teacher fails before any step
        # and so does a side swarm the config cannot build
        swarms = (
            side_swarms(
                imitation,
                with_margin(plain, max(start_margin, final_margin)),
                env.observation_space.shape,
            )
            if done_steps < imitation.steps
            else []
        )
        callbacks.append(FrozenActor(imitation.steps, imitation.steps + imitation.critic_warmup))
        if imitation.anchor_updates > 0:
            from swarmkit.apps.imitation import TeacherAnchor

            callbacks.append(TeacherAnchor(imitation, teacher, int(plain.get("seed", 0))))
    callback = CallbackList(callbacks)
    go_on = True
    if imitation is not None and done_steps < imitation.steps:
        from swarmkit.apps.imitation import imitate

        # The phase sets up what PPO's learn() would (logger, callbacks, the env's first
        # observation); learn() below then goes on from the same step count.
        _, callback = model._setup_learn(
            tp.total_timesteps - done_steps, callback, not resume, "ppo"
        )
        callback.on_training_start(locals(), globals())
        seed = int(plain.get("seed", 0))
        go_on = imitate(model, imitation, teacher, algo.n_steps, callback, seed, swarms)
        if go_on:
            # The policy as imitation left it, beside what PPO makes of it.
            imitated = run_dir / "imitated"
            save_pair(model, imitated / "model.zip", imitated / "vecnormalize.pkl")
        else:
            callback.on_training_end()
    if go_on and model.num_timesteps < tp.total_timesteps:
        model.learn(
            total_timesteps=tp.total_timesteps - model.num_timesteps,
            callback=callback,
            tb_log_name="ppo",
            reset_num_timesteps=not resume and imitation is None,
        )
    final = run_dir / "final"
    final.mkdir(parents=True, exist_ok=True)
    # The statistics first: a model.zip beside older statistics would fly them.
    save_stats(venv, final / "vecnormalize.pkl")
    save_model(model, final / "model.zip")
    if tp.eval_every > 0 and tp.select_top > 0:
        from swarmkit.apps.selection import select

        select(run_dir, plain, tp.select_episodes, final)
    return final / "model.zip"


# -- the command -------------------------------------------------------------------


def train_command(args: list[str]) -> int:
    """``swarmkit train [+experiment=NAME] [overrides]`` and ``swarmkit train resume=<run dir>``."""
    import time

    from swarmkit.apps.cli import run_hydra_app
    from swarmkit.apps.overrides import Rule, refuse_algo_changes, refuse_unhonoured
    from swarmkit.apps.runs import expand_run, run_overrides

    typed = [a for a in args if not a.startswith("resume=")]
    resuming = len(typed) < len(args)
    refuse_unhonoured(
        "train",
        typed,
        [Rule("hydra.run.dir", "a resumed run goes on in its own directory")] if resuming else [],
    )
    run_dir, args = expand_run(args, "resume")
    if run_dir is not None:
        check_free(run_dir)
        refuse_algo_changes(
            run_overrides(run_dir, "resume"), [a for a in typed if not a.startswith("-")], run_dir
        )
        stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
        # Continue in the run's folder; Hydra's record of the first launch stays as it was.
        args += [f"hydra.run.dir={run_dir}", f"hydra.output_subdir=.hydra-resume-{stamp}"]
    else:
        given = [a.split("=", 1)[1] for a in typed if a.startswith("hydra.run.dir=")]
        if given and "$" not in given[-1]:
            # Checked before Hydra writes its record of this launch into the folder.
            check_free(Path(given[-1]).expanduser().resolve())
    return run_hydra_app("train", _train_task, args, folder_under=Path("runs") / "train")


def as_started(cfg: Any, run_dir: Path) -> dict[str, Any]:
    """A resumed run's config: the one it started with (its ``config.yaml``), with the
    settings typed at the resume (``train.max_minutes=...``) on top.

    Today's config files may differ from the run's first launch (an experiment edited
    since); a resume trains on with what the run started with, and one line on stderr
    names what today's files would have changed.
    """
    from hydra.core.hydra_config import HydraConfig

    from swarmkit.apps.export import Trained
    from swarmkit.core.env import to_plain

    composed = to_plain(cfg)
    started = Trained.of_run(run_dir, "resume")
    keys = sorted(set(started.config) | set(composed))
    return started.fly(composed, list(HydraConfig.get().overrides.task), keys)


LOCK = "train.lock"  # in a run directory while a training writes to it; holds its pid


def _in_use(run_dir: Path, pid: int | None) -> ConfigError:
    by = f"the training of pid {pid}" if pid else "another training"
    return ConfigError(
        f"run directory {run_dir} is in use by {by} ({LOCK}); wait for it to end or stop it"
    )


def check_free(run_dir: Path) -> None:
    """Refuse a run directory that a live training holds."""
    from swarmkit.core.files import LockHeld, check_unlocked

    try:
        check_unlocked(run_dir / LOCK)
    except LockHeld as exc:
        raise _in_use(run_dir, exc.pid) from None


def _train_task(cfg: Any) -> None:
    import shutil

    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    from swarmkit.core.files import LockHeld, pid_lock, write_text

    hydra_cfg = HydraConfig.get()
    run_dir = Path(hydra_cfg.runtime.output_dir)
    try:
        with pid_lock(run_dir / LOCK):
            resolved = run_dir / "config.yaml"
            if not resolved.exists():
                # Hydra's .hydra/config.yaml keeps interpolations (an experiment's
                # per-track settings); this is what the run trained with, written once
                # by its first launch.
                write_text(resolved, OmegaConf.to_yaml(cfg, resolve=True))
            resume = cfg.get("resume") is not None
            final = train(as_started(cfg, run_dir) if resume else cfg, run_dir, resume)
    except LockHeld as exc:
        # Another training took the folder after the check before Hydra started: this
        # launch's record goes, the other's files stay.
        subdir = hydra_cfg.output_subdir
        if subdir and str(subdir).startswith(".hydra-resume-"):
            shutil.rmtree(run_dir / str(subdir), ignore_errors=True)
        raise _in_use(run_dir, exc.pid) from None
    best = run_dir / "best" / "model.zip"
    print(f"run directory: {run_dir}")
    print(f"  final model: {final}")
    if best.exists():
        print(f"  best model:  {best} ({(run_dir / 'best' / 'metrics.json').name} beside it)")
    print(f"  tensorboard: tensorboard --logdir {run_dir / 'tb'}")
    print(f"evaluate with: swarmkit eval run={run_dir}")
