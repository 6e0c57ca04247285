"""Imitation before PPO: a scripted controller teaches the policy, DAgger-style.

``train.imitation={teacher: boids, steps: ...}`` starts a training with a phase in which
the policy learns to act as a controller plugin does, from the same observations:

- the env is flown by a mix of the two: at each rollout of ``algo.n_steps`` steps, every
  world is flown by the teacher with probability ``beta`` and by the policy otherwise,
  ``beta`` falling linearly from 1 to 0 over the first ``teacher_share_span`` of the
  phase (Ross et al. 2011, DAgger: the policy is taught in the states its own mistakes
  lead to, not only on the teacher's paths);
- with ``action_noise``, every action flown is perturbed by Gaussian noise while the
  labels stay clean (Laskey et al. 2017, DART): the policy is taught to recover from the
  drift that PPO's exploration noise will cause, not only from its own mistakes;
- the teacher sees every observation of every world whoever flies it (its memory --
  odometry, neighbour velocity estimates -- stays its own), and its action for every
  agent is the label; once it flies no world, a stateless teacher (the planner) is asked
  only every ``label_every``-th step;
- after each rollout the policy's mean action is regressed onto the labels (mean squared
  error, or with ``loss: l1`` mean absolute error) over a buffer of the most recent
  samples, observations normalized by the training's running statistics. Where the
  labels of one observation split two ways (round a column left or right), the squared
  error's fit tends to their mean, which may fly between the two; the absolute error's
  tends to each entry's median, which lies with the larger share;
- with ``priority`` > 0 the minibatches favour the samples the policy gets most wrong
  (prioritized replay, Schaul et al. 2016, here for a regression): each is drawn with
  probability proportional to (its squared error + ``priority_floor``) ** ``priority``,
  the error measured when the sample is taken (the policy's own action against the
  label) and again each time it is drawn. The rare states where the teacher swerves
  hardest weigh as much as the common ones it cruises through; no importance weights
  undo that, it is the point.

The phase drives the training's callbacks as PPO does (evaluations, checkpoints, the
wall-clock limit, the progress bar), so its evaluations compete for ``best/`` with
PPO's. PPO then goes on from the imitated policy; for the first ``critic_warmup``
agent-steps the actor is frozen (:class:`FrozenActor`) so that the value function,
untrained so far, learns the imitated policy's values before the policy gradient moves
the actor.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

if TYPE_CHECKING:
    from swarmkit.apps.train import ImitationParams


def build_teacher(params: ImitationParams, env: Any) -> Any:
    """The teacher controller on the raw (unnormalized) training env."""
    from swarmkit.core.errors import ConfigError
    from swarmkit.core.registry import CONTROLLERS

    try:
        CONTROLLERS.get(params.teacher)
    except ConfigError as exc:
        raise ConfigError(f"train.imitation.teacher={params.teacher}: {exc}") from None
    teacher = CONTROLLERS.build(
        params.teacher, params.teacher_params, "train.imitation.teacher_params", env=env
    )
    if params.label_every > 1 and not teacher.stateless:
        raise ConfigError(
            f"train.imitation.label_every={params.label_every}: teacher {params.teacher} "
            f"keeps memory from every observation (odometry, neighbour tracks) and must see "
            f"every step; label_every > 1 needs a teacher that plans from the state alone "
            f"(planner)"
        )
    return teacher


def actor_parameters(policy: Any) -> list:
    """The parameters of the actor alone: its hidden layers, mean head and log std."""
    params = list(policy.mlp_extractor.policy_net.parameters())
    params += list(policy.action_net.parameters())
    if hasattr(policy, "log_std"):
        params.append(policy.log_std)
    return params


class Samples:
    """A ring buffer of raw observations and the teacher's actions for them, each with a
    sampling weight when ``priority`` > 0 (else drawn uniformly)."""

    def __init__(
        self, capacity: int, obs_dim: int, action_dim: int, priority: float = 0.0,
        floor: float = 1e-3,
    ) -> None:  # fmt: skip
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros((capacity, action_dim), dtype=np.float32)
        self.priority, self.floor = float(priority), float(floor)
        # (squared error + floor) ** priority of each sample
        self.weight = np.zeros(capacity, dtype=np.float64) if priority > 0 else None
        self.top = 1.0  # the largest weight given so far, for samples added without errors
        self.capacity = capacity
        self.size = 0
        self.next = 0

    def add(self, obs: np.ndarray, actions: np.ndarray, errors: np.ndarray | None = None) -> None:
        """Append samples; ``errors`` (squared error per sample) sets their weights, the
        largest weight given so far (at least 1) when not given: new samples are drawn
        soon."""
        n = len(obs)
        idx = (self.next + np.arange(n)) % self.capacity
        self.obs[idx] = obs
        self.actions[idx] = actions
        if self.weight is not None:
            self.weight[idx] = self.top if errors is None else self.weights_of(errors)
        self.next = int((self.next + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def weights_of(self, errors: np.ndarray) -> np.ndarray:
        weights = (np.asarray(errors, dtype=np.float64) + self.floor) ** self.priority
        if len(weights):
            self.top = max(self.top, float(weights.max()))
        return weights

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Indices of ``n`` samples, uniform or by weight (with replacement)."""
        if self.weight is None:
            return rng.integers(0, self.size, size=n)
        cdf = np.cumsum(self.weight[: self.size])
        # Sorted points walk the cumulative sum in order (several times faster than
        # scattered look-ups in a buffer of millions); shuffled after, for the batches.
        points = np.sort(rng.random(n)) * cdf[-1]
        idx = np.minimum(np.searchsorted(cdf, points, side="right"), self.size - 1)
        return rng.permutation(idx)

    def reweigh(self, idx: np.ndarray, errors: np.ndarray) -> None:
        """New weights for samples ``idx`` from their latest squared errors."""
        if self.weight is not None:
            self.weight[idx] = self.weights_of(errors)


class Regression:
    """The policy's mean action regressed onto the teacher's labels (``params.loss``: mean
    squared or absolute error; for a :class:`BinnedPolicy` its histograms' cross-entropy
    onto the two-hot labels; Adam on the actor) over a buffer of the most recent raw
    observations and labels, normalized by ``norm``'s running statistics when the
    training normalizes."""

    def __init__(
        self, policy: Any, params: ImitationParams, norm: Any | None, rng: np.random.Generator
    ) -> None:
        import torch

        from swarmkit.apps.policies import BinnedPolicy

        self.policy, self.norm, self.rng = policy, norm, rng
        self.batch_size = params.batch_size
        self.absolute = params.loss == "l1"
        self.binned = isinstance(policy, BinnedPolicy)
        self.optimizer = torch.optim.Adam(actor_parameters(policy), lr=params.learning_rate)
        obs_dim = policy.observation_space.shape[0]
        self.samples = Samples(
            params.buffer, obs_dim, policy.action_space.shape[0], params.priority,
            params.priority_floor,
        )  # fmt: skip

    def _normalizer(self) -> Any:
        """The running normalization of the observations as a float32 torch function,
        with the statistics of now (the env updates them between fits, not during one).

        VecNormalize's own ``normalize_obs`` works in float64 and cost a tenth of a fit
        on observations of a few hundred values; the regression needs no more than the
        float32 the policy computes in."""
        import torch

        if self.norm is None or not self.norm.norm_obs:
            return lambda obs: obs
        rms, device = self.norm.obs_rms, self.policy.device
        shift = torch.as_tensor(rms.mean, dtype=torch.float32, device=device)
        scale = torch.as_tensor(
            1.0 / np.sqrt(rms.var + self.norm.epsilon), dtype=torch.float32, device=device
        )
        clip = float(self.norm.clip_obs)
        return lambda obs: ((obs - shift) * scale).clamp_(-clip, clip)

    def fit(self, updates: int, learning_rate: float | None = None) -> float:
        """``updates`` gradient steps on minibatches from the buffer, at ``learning_rate``
        when given; their mean loss."""
        import torch

        if learning_rate is not None:
            for group in self.optimizer.param_groups:
                group["lr"] = learning_rate
        losses = []
        normalize = self._normalizer()
        self.policy.set_training_mode(True)
        # The weights' cumulative sum is taken once for all of this fit's draws; the
        # errors of the drawn samples update the weights for the next fit.
        draws = self.samples.draw(self.rng, updates * min(self.batch_size, self.samples.size))
        for idx in np.split(draws, updates):
            device = self.policy.device
            obs_t = normalize(torch.as_tensor(self.samples.obs[idx], device=device))
            target = torch.as_tensor(self.samples.actions[idx], device=device)
            dist = self.policy.get_distribution(obs_t)
            if self.binned:
                # Cross-entropy onto the two-hot labels; the error of the refined mode
                # (the action flown) weighs the samples.
                loss = dist.cross_entropy(target).mean()
                squared = None
                if self.samples.weight is not None:
                    with torch.no_grad():
                        squared = ((dist.mode() - target) ** 2).mean(dim=1)
            else:
                error = dist.distribution.mean - target
                squared = (error**2).mean(dim=1)  # per sample; the priorities' measure
                loss = error.abs().mean() if self.absolute else squared.mean()
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            losses.append(loss.item())
            if squared is not None:
                self.samples.reweigh(idx, squared.detach().cpu().numpy())
        self.policy.set_training_mode(False)
        return float(np.mean(losses))


def flown_actions(
    labels: np.ndarray,
    own: np.ndarray,
    by_teacher: np.ndarray,
    noise: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """The actions the env flies: the teacher's ``labels`` for the agents of worlds it
    flies (``by_teacher``), the policy's ``own`` elsewhere, plus Gaussian ``noise`` (std,
    clipped to the action bounds [-1, 1])."""
    actions = np.where(by_teacher[:, None], labels, own)
    if noise > 0:
        actions = np.clip(actions + rng.normal(0.0, noise, actions.shape), -1.0, 1.0)
    return actions.astype(np.float32)


# Side swarms' seeds: the run's seed + this + 1000 * their index, apart from the
# evaluations' and the selection's (swarmkit.apps.selection).
SWARM_SEED_OFFSET = 30_000


class SideSwarm:
    """Worlds of another swarm size beside the training env (``train.imitation.swarms``).

    The training env's worlds all hold ``env.n_agents`` agents; a policy taught there
    alone meets no crowd of 8 or 16. A side swarm is a simulation of the same config with
    its own ``n_agents`` and ``n_worlds``, stepped with the training env through the
    imitation phase: DAgger's mix (the teacher flies a world with the same share), its own
    teacher (a controller on this simulation) labelling its observations into the same
    buffer. Its observations are normalized by the training env's statistics and do not
    move them; its steps are not counted in the training's. Episodes end and restart in
    it as in the training env.
    """

    def __init__(self, env: Any, teacher: Any, seed: int) -> None:
        self.env, self.teacher = env, teacher
        self.name = f"{env.n_agents}_agents"
        env.seed(seed)
        self.obs = env.reset()
        self.by_teacher = np.zeros(env.num_envs, dtype=bool)
        self.flies = False

    def start_rollout(self, share: float, rng: np.random.Generator) -> None:
        """Draw which worlds the teacher flies this rollout, each with probability ``share``."""
        self.by_teacher = np.repeat(rng.random(self.env.n_worlds) < share, self.env.n_agents)
        self.flies = bool(self.by_teacher.any())

    def step(
        self,
        predict: Any,
        label: bool,
        samples: Samples,
        noise: float,
        rng: np.random.Generator,
    ) -> float | None:
        """One step: the policy's actions by ``predict(raw obs)``, the teacher's labels into
        ``samples`` when ``label`` (or while it flies a world); the mean disagreement of
        the two when labelled, else None."""
        own = predict(self.obs)
        error = None
        if label or self.flies:
            labels = np.clip(self.teacher.act(self.obs), -1.0, 1.0)
            errors = np.mean((own - labels) ** 2, axis=1)
            samples.add(self.obs, labels, errors)
            error = float(errors.mean())
        else:
            labels = own
        actions = flown_actions(labels, own, self.by_teacher, noise, rng)
        self.obs = self.env.step(actions)[0]
        return error


def imitate(
    model: Any,
    params: ImitationParams,
    teacher: Any,
    n_steps: int,
    callback: Any,
    seed: int,
    swarms: Sequence[SideSwarm] = (),
) -> bool:
    """Run the imitation phase on ``model`` (set up by ``model._setup_learn``).

    ``teacher`` is :func:`build_teacher`'s controller on the training env, ``callback``
    the training's callback list, already started, ``swarms`` the side swarms flown
    beside it. Returns False when a callback stopped training (the wall-clock limit,
    ``stop_success``).
    """
    from swarmkit.apps.callbacks import swarm_env

    venv = model.get_env()
    env = swarm_env(venv)
    policy = model.policy
    rng = np.random.default_rng(seed)
    W, A = env.n_worlds, env.n_agents
    normalizes = hasattr(venv, "normalize_obs")
    raw = venv.get_original_obs() if normalizes else model._last_obs
    obs = model._last_obs
    dones = np.zeros(env.num_envs, dtype=bool)
    regression = Regression(policy, params, venv if normalizes else None, rng)

    def predict_raw(raw_obs: np.ndarray) -> np.ndarray:
        # A side swarm's observations, seen through the training env's statistics.
        seen = venv.normalize_obs(raw_obs) if normalizes else raw_obs
        return model.predict(seen, deterministic=True)[0]

    step = 0
    disagreement: list[float] = []
    side_disagreement: dict[str, list[float]] = {swarm.name: [] for swarm in swarms}
    while model.num_timesteps < params.steps:
        share = params.teacher_share(model.num_timesteps)
        by_teacher = np.repeat(rng.random(W) < share, A)
        flies = bool(by_teacher.any())
        for swarm in swarms:
            swarm.start_rollout(share, rng)
        callback.on_rollout_start()
        for _ in range(n_steps):
            label = step % params.label_every == 0
            for swarm in swarms:
                error = swarm.step(
                    predict_raw, label, regression.samples, params.action_noise, rng
                )
                if error is not None:
                    side_disagreement[swarm.name].append(error)
            own = model.predict(obs, deterministic=True)[0]
            if flies or label:
                labels = np.clip(teacher.act(raw), -1.0, 1.0)
                errors = np.mean((own - labels) ** 2, axis=1)
                regression.samples.add(raw, labels, errors)
                disagreement.append(float(errors.mean()))
            else:
                labels = own
            actions = flown_actions(labels, own, by_teacher, params.action_noise, rng)
            step += 1
            obs, _, dones, infos = venv.step(actions)
            raw = venv.get_original_obs() if normalizes else obs
            model.num_timesteps += env.num_envs
            model._update_info_buffer(infos, dones)
            callback.update_locals(locals())
            if not callback.on_step():
                return False
        callback.on_rollout_end()
        rate = params.regression_rate(model.num_timesteps)
        model.logger.record("imitation/loss", regression.fit(params.updates, rate))
        model.logger.record("imitation/learning_rate", rate)
        model.logger.record("imitation/teacher_share", share)
        model.logger.record("imitation/samples", regression.samples.size)
        # The policy's own actions against the labels, at the states of this rollout,
        # before the fit: how far it is from its teacher where it flies.
        if disagreement:
            model.logger.record("imitation/disagreement", float(np.mean(disagreement)))
        disagreement.clear()
        for name, errors in side_disagreement.items():
            if errors:
                model.logger.record(f"imitation/disagreement_{name}", float(np.mean(errors)))
            errors.clear()
        model.logger.dump(step=model.num_timesteps)
    # PPO's first rollout goes on from here.
    model._last_obs = obs
    model._last_episode_starts = dones
    if normalizes:
        model._last_original_obs = raw
    return True


class FrozenActor(BaseCallback):
    """Keeps the actor's parameters out of PPO's updates from ``since`` to ``until`` agent-steps.

    The imitated actor is good and the value function knows nothing yet: policy
    gradients from its advantages would first undo what was imitated. The imitation
    phase before ``since`` trains the actor itself and is left alone.
    """

    def __init__(self, since: int, until: int) -> None:
        super().__init__()
        self.since, self.until = int(since), int(until)
        self.trainable = True

    def _on_training_start(self) -> None:
        self._set(not (self.since <= self.num_timesteps < self.until))

    def _set(self, trainable: bool) -> None:
        self.trainable = trainable
        for p in actor_parameters(self.model.policy):
            p.requires_grad_(trainable)

    def _on_step(self) -> bool:
        if not self.trainable and self.num_timesteps >= self.until:
            self._set(True)
        return True

    def _on_rollout_end(self) -> None:
        self.logger.record("imitation/actor_frozen", float(not self.trainable))


class TeacherAnchor(BaseCallback):
    """After the imitation phase and the critic's warm-up, the teacher goes on labelling
    PPO's observations and the policy takes ``anchor_updates`` regression steps on those
    labels after each rollout, before PPO's update of it: PPO improves on the imitated
    policy from nearby instead of drifting from it (a behaviour-cloning term beside PPO's
    loss, taken in turns)."""

    def __init__(self, params: ImitationParams, teacher: Any, seed: int) -> None:
        super().__init__()
        self.params, self.teacher, self.seed = params, teacher, seed
        self.since = params.steps + params.critic_warmup
        self.regression: Regression | None = None

    def _on_training_start(self) -> None:
        venv = self.model.get_env()
        self.venv = venv if hasattr(venv, "normalize_obs") else None
        rng = np.random.default_rng(self.seed + 1)
        self.regression = Regression(self.model.policy, self.params, self.venv, rng)

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.since:
            raw = self.venv.get_original_obs() if self.venv else self.locals["new_obs"]
            labels = np.clip(self.teacher.act(raw), -1.0, 1.0)
            self.regression.samples.add(raw, labels)
        return True

    def _on_rollout_end(self) -> None:
        if self.num_timesteps >= self.since and self.regression.samples.size > 0:
            loss = self.regression.fit(self.params.anchor_updates)
            self.logger.record("imitation/anchor_loss", loss)
