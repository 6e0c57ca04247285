"""``train.imitation``: a controller teaches the policy before PPO goes on from it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from swarmkit.apps.train import ImitationParams
from swarmkit.core.env import make_env
from tests.apps.test_train import TINY, _run_dir
from tests.cli import swarmkit

# The tiny quickstart run (8 worlds x 2 agents: 16 samples a step, 512 a rollout), first
# 8192 steps of imitating the waypoint controller, then 4096 of PPO with the actor frozen.
IMITATE = [
    *(a for a in TINY if not a.startswith("train.total_timesteps")),
    "train.total_timesteps=12288",
    "train.eval_every=4096",
    "train.imitation={teacher:waypoint,steps:8192,critic_warmup:8192,batch_size:256,"
    "buffer:4096,updates:16,learning_rate:0.003}",
]


def test_the_teachers_share_of_worlds_falls_linearly_over_its_span():
    p = ImitationParams(teacher="boids", steps=1000, teacher_share_span=0.5)
    # Span 500 steps: 1 at the start, 0.5 at 250, 0 from 500 on.
    assert [p.teacher_share(n) for n in (0, 250, 500, 900)] == [1.0, 0.5, 0.0, 0.0]
    assert ImitationParams(teacher="boids", teacher_share_span=0.0).teacher_share(0) == 0.0


def test_the_regressions_step_size_falls_linearly_over_the_phase():
    p = ImitationParams(teacher="boids", steps=1000, learning_rate=1e-3, learning_rate_final=1e-4)
    # 1e-3 at the start, halfway 5.5e-4, 1e-4 at the phase's end and after it.
    rates = [p.regression_rate(n) for n in (0, 500, 1000, 2000)]
    assert rates == pytest.approx([1e-3, 5.5e-4, 1e-4, 1e-4], rel=1e-12)
    assert ImitationParams(teacher="boids").regression_rate(5_000_000) == 1e-3  # constant


def test_flown_actions_mix_teacher_and_policy_and_add_the_noise_to_both():
    from swarmkit.apps.imitation import flown_actions

    rng = np.random.default_rng(0)
    labels = np.full((20000, 4), 0.5, dtype=np.float32)
    own = np.full((20000, 4), -0.2, dtype=np.float32)
    by_teacher = np.arange(20000) % 2 == 0  # every other agent flown by the teacher
    clean = flown_actions(labels, own, by_teacher, 0.0, rng)
    assert np.all(clean[0::2] == 0.5) and np.all(clean[1::2] == -0.2)
    noisy = flown_actions(labels, own, by_teacher, 0.1, rng)
    # Noise of std 0.1 around each source's action (4 sigma from the bounds: no clipping
    # to speak of), over 40000 values each: the sample std within 2% of it.
    for rows, centre in ((slice(0, None, 2), 0.5), (slice(1, None, 2), -0.2)):
        deviation = noisy[rows] - centre
        assert abs(deviation.mean()) < 0.003
        assert abs(deviation.std() - 0.1) < 0.002
    wide = flown_actions(labels, own, by_teacher, 2.0, rng)
    assert wide.min() == -1.0 and wide.max() == 1.0  # clipped to the action bounds
    assert np.all(labels == 0.5)  # the labels themselves stay clean


def test_prioritized_samples_are_drawn_in_proportion_to_their_weights():
    from swarmkit.apps.imitation import Samples

    rng = np.random.default_rng(0)
    buf = Samples(capacity=4, obs_dim=1, action_dim=1, priority=1.0, floor=1e-3)
    obs = np.arange(4, dtype=np.float32)[:, None]
    # Squared errors 0.009, 0.019, 0.039, 0.079: weights (error + 0.001) ** 1 of 0.01,
    # 0.02, 0.04, 0.08, so probabilities 1, 2, 4, 8 in 15.
    buf.add(obs, obs, np.array([0.009, 0.019, 0.039, 0.079]))
    freq = np.bincount(buf.draw(rng, 300_000), minlength=4) / 300_000
    assert freq == pytest.approx(np.array([1, 2, 4, 8]) / 15, abs=0.004)
    # Redrawn samples take the errors they have now: sample 3 learnt (0), sample 0 not
    # (0.079): weights 0.08, 0.02, 0.04, 0.001, probabilities 80, 20, 40, 1 in 141.
    buf.reweigh(np.array([0, 3]), np.array([0.079, 0.0]))
    freq = np.bincount(buf.draw(rng, 300_000), minlength=4) / 300_000
    assert freq == pytest.approx(np.array([80, 20, 40, 1]) / 141, abs=0.004)
    # A sample added without an error takes the largest weight given so far, at least 1
    # (a new sample is drawn soon), here in the ring's oldest place (sample 0's).
    buf.add(obs[:1], obs[:1])
    assert buf.weight.tolist() == pytest.approx([1.0, 0.02, 0.04, 0.001])
    buf.reweigh(np.array([1]), np.array([2.999]))
    buf.add(obs[:1], obs[:1])  # into sample 1's place: 3.0, the largest since
    assert buf.weight.tolist() == pytest.approx([1.0, 3.0, 0.04, 0.001])
    # Exponent 0.5: square roots of the weights, 0.1, 0.1414, 0.2 for errors 0.009,
    # 0.019, 0.039; exponent 0 keeps no weights and draws uniformly.
    half = Samples(capacity=3, obs_dim=1, action_dim=1, priority=0.5, floor=1e-3)
    half.add(obs[:3], obs[:3], np.array([0.009, 0.019, 0.039]))
    assert half.weight.tolist() == pytest.approx([0.1, 0.02**0.5, 0.2])
    uniform = Samples(capacity=3, obs_dim=1, action_dim=1)
    uniform.add(obs[:3], obs[:3], np.array([0.0, 0.0, 1.0]))
    assert uniform.weight is None
    freq = np.bincount(uniform.draw(rng, 300_000), minlength=3) / 300_000
    assert freq == pytest.approx(np.full(3, 1 / 3), abs=0.004)


def test_a_prioritized_fit_reweighs_the_samples_it_drew_by_their_new_errors():
    from stable_baselines3 import PPO

    from swarmkit.apps.imitation import Regression

    env = make_env(["env.n_worlds=2"])
    model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, device="cpu", seed=0)
    params = ImitationParams(
        teacher="waypoint", batch_size=64, buffer=256, priority=1.0, learning_rate=1e-2
    )
    fit = Regression(model.policy, params, None, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(256, env.observation_space.shape[0])).astype(np.float32)
    labels = np.full((256, env.action_space.shape[0]), 0.5, dtype=np.float32)
    fit.samples.add(obs, labels, np.ones(256))  # every sample at weight 1.001
    fit.fit(updates=4)
    # 4 x 64 draws: the samples drawn carry the error of the step that drew them,
    # below 1 (an untrained policy's mean actions lie near 0, the labels at 0.5); the
    # others kept 1.001.
    drawn = fit.samples.weight < 1.0
    assert 100 < drawn.sum() <= 256 and (fit.samples.weight[~drawn] == 1.001).all()
    assert (fit.samples.weight[drawn] > 1e-3).all()


@pytest.mark.parametrize(
    "head, loss, want", [("gaussian", "mse", 0.24), ("gaussian", "l1", 0.6), ("binned", "mse", 0.6)]
)
def test_labels_split_two_ways_fit_to_their_mean_or_to_one_of_them(head, loss, want):
    from stable_baselines3 import PPO

    from swarmkit.apps.imitation import Regression
    from swarmkit.apps.policies import BinnedPolicy

    env = make_env(["env.n_worlds=2"])
    policy, kwargs = ("MlpPolicy", {}) if head == "gaussian" else (BinnedPolicy, {"bins": 21})
    model = PPO(policy, env, policy_kwargs={"net_arch": [8], **kwargs}, device="cpu", seed=0)
    params = ImitationParams(
        teacher="waypoint", batch_size=256, buffer=1000, learning_rate=1e-2, loss=loss
    )
    fit = Regression(model.policy, params, None, np.random.default_rng(0))
    D, A = env.observation_space.shape[0], env.action_space.shape[0]
    # One observation, labelled +0.6 in 700 samples and -0.6 in 300: the mean is
    # 0.7 * 0.6 - 0.3 * 0.6 = 0.24; the median, and the histogram's mode, +0.6.
    labels = np.where(np.arange(1000) < 700, 0.6, -0.6).astype(np.float32)
    fit.samples.add(np.zeros((1000, D), np.float32), np.repeat(labels[:, None], A, axis=1))
    fit.fit(updates=400)
    action = model.predict(np.zeros((1, D), np.float32), deterministic=True)[0]
    assert action == pytest.approx(np.full((1, A), want), abs=0.03)


def test_the_fit_normalizes_as_vecnormalize_does_in_float32():
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from swarmkit.apps.imitation import Regression

    env = make_env(["env.n_worlds=2"])
    norm = VecNormalize(env, clip_obs=10.0)
    rng = np.random.default_rng(2)
    D = env.observation_space.shape[0]
    # Statistics of a spread of scales, one dimension nearly constant (var 1e-12).
    norm.obs_rms.mean = rng.normal(0.0, 5.0, D)
    norm.obs_rms.var = 10.0 ** rng.uniform(-3.0, 3.0, D)
    norm.obs_rms.var[0] = 1e-12
    model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, device="cpu", seed=0)
    fit = Regression(model.policy, ImitationParams(teacher="waypoint"), norm, rng)
    obs = (norm.obs_rms.mean + rng.normal(0.0, 30.0, (512, D))).astype(np.float32)
    want = norm.normalize_obs(obs)
    got = fit._normalizer()(torch.as_tensor(obs)).numpy()
    assert np.abs(want).max() == 10.0  # some values clipped, to +-10 in both
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-4)
    norm.norm_obs = False  # normalizing rewards alone: observations pass unchanged
    assert fit._normalizer()(torch.as_tensor(obs)).numpy() is not None
    np.testing.assert_array_equal(fit._normalizer()(torch.as_tensor(obs)).numpy(), obs)


@pytest.fixture(scope="module")
def imitated_run(tmp_path_factory):
    out = swarmkit("train", *IMITATE, cwd=tmp_path_factory.mktemp("imitate"))
    assert out.returncode == 0, out.stderr[-3000:]
    return _run_dir(out)


def _policy(folder):
    from stable_baselines3 import PPO

    return PPO.load(str(folder / "model.zip"), device="cpu").policy


def _error_on_teacher_flights(folder) -> tuple[float, float]:
    """The policy in ``folder``'s mean squared error to the waypoint controller's actions
    on 200 steps of that controller's flights, and the mean square of those actions."""
    import pickle

    from swarmkit.controllers.waypoint import WaypointController
    from swarmkit.core.env import make_env

    env = make_env(IMITATE[:3])  # the quickstart at the tiny run's 8 worlds of 2 agents
    teacher = WaypointController(WaypointController.Params(), env=env)
    policy = _policy(folder)
    with open(folder / "vecnormalize.pkl", "rb") as f:
        stats = pickle.load(f)
    obs = env.reset()
    labels, own = [], []
    for _ in range(200):
        action = np.clip(teacher.act(obs), -1, 1)
        with torch.no_grad():
            mean = policy.predict(stats.normalize_obs(obs), deterministic=True)[0]
        labels.append(action)
        own.append(mean)
        obs, _, _ = env.step_arrays(action)
    labels, own = np.concatenate(labels), np.concatenate(own)
    return float(np.mean((own - labels) ** 2)), float(np.mean(labels**2))


def test_the_imitated_policy_acts_as_its_teacher(imitated_run):
    """On the teacher's own flights the policy's actions lie close to the teacher's."""
    error, untrained = _error_on_teacher_flights(imitated_run / "imitated")
    # An untrained policy's mean is ~0: its error is the labels' mean square (a few
    # 1e-3: the line flight needs little more than thrust). The imitated one must leave
    # under a tenth of it (a run gave 8e-5 against 2.5e-3).
    assert untrained > 1e-3
    assert error < 0.1 * untrained, (error, untrained)


def test_ppo_after_imitation_trains_the_critic_with_the_actor_frozen(imitated_run):
    """Within critic_warmup the actor PPO ends with is the imitated one, to the bit.

    (Its actions still move: the observation statistics go on updating.)
    """
    from swarmkit.apps.imitation import actor_parameters

    imitated, final = _policy(imitated_run / "imitated"), _policy(imitated_run / "final")
    for a, b in zip(actor_parameters(imitated), actor_parameters(final), strict=True):
        assert torch.equal(a, b)
    critic = zip(imitated.value_net.parameters(), final.value_net.parameters(), strict=True)
    assert any(not torch.equal(a, b) for a, b in critic)
    # Both phases counted in one step count, evaluated in one history.
    from stable_baselines3 import PPO

    assert PPO.load(str(imitated_run / "final" / "model.zip")).num_timesteps == 12288
    steps = [line for line in (imitated_run / "eval_history.jsonl").read_text().splitlines()]
    assert len(steps) == 3  # train.eval_every=4096 over 12288 steps


def test_the_anchor_keeps_ppo_near_the_teacher(tmp_path):
    """PPO after imitation at a large step size, with and without anchor_updates.

    Without the anchor PPO takes the policy far from the teacher (a run: error 1.0e-2,
    4.2 times the labels' mean square of 2.5e-3); with 16 regression steps per rollout
    on the teacher's labels it stays near (7.4e-4).
    """
    tiny = [a for a in IMITATE if not a.startswith(("train.imitation", "train.total"))]
    errors = []
    for anchor in (0, 16):
        out = swarmkit(
            "train",
            *tiny,
            "train.total_timesteps=24576",
            "algo.learning_rate=0.003",
            "train.imitation={teacher:waypoint,steps:8192,critic_warmup:0,batch_size:256,"
            f"buffer:4096,updates:16,learning_rate:0.003,anchor_updates:{anchor}}}",
            cwd=tmp_path,
        )
        assert out.returncode == 0, out.stderr[-3000:]
        errors.append(_error_on_teacher_flights(_run_dir(out) / "final"))
    (drifted, labels), (anchored, _) = errors
    assert drifted > labels, errors
    assert anchored < 0.4 * labels, errors


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (
            "train.imitation={teacher:nobody,steps:1024}",
            "train.imitation.teacher=nobody: unknown controller plugin 'nobody'",
        ),
        (
            "train.imitation={teacher:boids,steps:100000}",
            "train.imitation.steps=100000: its steps must fit in total_timesteps=2048",
        ),
        (
            "train.imitation={teacher:boids,steps:1024,action_nois:0.1}",
            "train.imitation.action_nois: unknown parameter; allowed: teacher,",
        ),
        (
            "train.imitation={teacher:boids,steps:1024,teacher_params:{cruise_speed:-1}}",
            "train.imitation.teacher_params.cruise_speed=-1",
        ),
        (
            "train.imitation={teacher:boids,steps:1024,label_every:4}",
            "train.imitation.label_every=4: teacher boids keeps memory",
        ),
        (
            "train.imitation={teacher:planner,steps:1024,label_every:0}",
            "train.imitation.label_every=0: must be at least 1",
        ),
        (
            "train.imitation={teacher:waypoint,steps:1024,learning_rate_final:0}",
            "train.imitation.learning_rate_final=0.0: must be > 0, or null",
        ),
        (
            "train.imitation={teacher:waypoint,steps:1024,priority:-1}",
            "train.imitation.priority=-1.0: an exponent >= 0 (0: uniform)",
        ),
        (
            "train.imitation={teacher:waypoint,steps:1024,loss:huber}",
            "train.imitation.loss='huber': one of mse, l1",
        ),
        ("algo.action_bins=1", "algo.action_bins=1: at least 2, or null (Gaussian)"),
        (
            "algo.action_bins=21 train.imitation={teacher:waypoint,steps:1024,loss:l1}",
            "train.imitation.loss=l1: a policy of binned actions (algo.action_bins=21) fits",
        ),
        (
            "train.imitation={teacher:planner,steps:1024,swarms:[{n_agents:0}]}",
            "train.imitation.swarms[0].n_agents=0: must be at least 1",
        ),
        (
            "train.imitation={teacher:planner,steps:1024,swarms:[{n_agent:8}]}",
            "train.imitation.swarms[0].n_agent: unknown parameter; allowed: n_agents, n_worlds",
        ),
        (
            # Each agent observes all others (3 values each): 2 more with 4 agents than 2.
            "train.imitation={teacher:planner,steps:1024,swarms:[{n_agents:4}]}",
            "train.imitation.swarms[0]: 4 agents observe 30 values, the training env's 2 "
            "observe 24; one policy flies both only with observations of one size: set "
            "sensor.n_neighbours",
        ),
        (
            # The training env's uninformed agent 1 is not in a swarm of one.
            "env.uninformed=[1] sensor.n_neighbours=1 train.imitation={teacher:planner,steps:1024,"
            "swarms:[{n_agents:1,n_worlds:2}]}",
            "train.imitation.swarms[0]: env.uninformed=[1]: agent indices must lie in 0..0",
        ),
    ],
)
def test_a_bad_imitation_is_refused_in_one_line(tmp_path, override, message):
    out = swarmkit("train", *TINY, *override.split(" "), cwd=tmp_path)
    assert out.returncode == 2, out.stderr[-2000:]
    assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_a_run_stopped_while_imitating_resumes_the_phase_then_ppo(tmp_path):
    # Stopped by the first evaluation (1024 steps, checkpointed), resumed without the
    # stopping rule: the phase goes on to 4096 steps, then PPO to 6144.
    tiny = [a for a in TINY if not a.startswith("train.total_timesteps")]
    budget = [
        "train.total_timesteps=6144",
        "train.imitation={teacher:waypoint,steps:4096,critic_warmup:1024,batch_size:256,"
        "buffer:4096}",
    ]
    out = swarmkit("train", *tiny, *budget, "train.stop_success=0", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "stopping at 1024 steps: evaluation success" in out.stdout
    run = _run_dir(out)
    assert not (run / "imitated").exists()
    out = swarmkit("train", f"resume={run}", "train.stop_success=null", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    from stable_baselines3 import PPO

    assert PPO.load(str(run / "imitated" / "model.zip")).num_timesteps == 4096
    assert PPO.load(str(run / "final" / "model.zip")).num_timesteps == 6144


def _tensorboard_scalars(out):
    """A reader of the finished run's TensorBoard scalars: tag -> its values in order."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(next((_run_dir(out) / "tb").iterdir())))
    acc.Reload()
    return lambda tag: [e.value for e in acc.Scalars(tag)]

def test_a_stateless_teacher_labels_every_few_steps_once_it_flies_no_world(tmp_path):
    # 2048 agent-steps of 16 agents: 128 env steps. With no world flown by the teacher
    # (share span 0) and label_every 4, the planner labels steps 0, 4, ..., 124: 32 of
    # them, 16 samples each, 512 in the buffer at the end (not 2048). The regression's
    # step size falls from 1e-3 to 1e-4 over the 2048 steps of the phase.
    out = swarmkit(
        "train", *(a for a in TINY if not a.startswith("train.total_timesteps")),
        "train.total_timesteps=2048",
        "train.imitation={teacher:planner,steps:2048,label_every:4,teacher_share_span:0,"
        "batch_size:256,buffer:4096,updates:2,learning_rate:0.001,learning_rate_final:0.0001}",
        cwd=tmp_path,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    scalars = _tensorboard_scalars(out)
    samples = scalars("imitation/samples")
    # One dump per rollout of 32 steps, 8 labelled: 128, 256, 384, 512.
    assert samples == [128.0, 256.0, 384.0, 512.0]
    # Each rollout's fit at the step size of the steps done by then, 512 to 2048 of 2048:
    # 1e-3 - 9e-4 * (0.25, 0.5, 0.75, 1).
    rates = scalars("imitation/learning_rate")
    assert rates == pytest.approx([7.75e-4, 5.5e-4, 3.25e-4, 1e-4], rel=1e-6)


def test_side_swarms_of_other_sizes_are_flown_and_labelled_beside_the_training_env(tmp_path):
    # The run above, each agent observing its nearest other, with a side swarm of 2
    # worlds of 5 agents: at each of the 32
    # labelled steps the buffer takes 16 + 10 samples, 208 a rollout; the side swarm's
    # steps are not counted (the phase still ends at 2048 steps, after 4 rollouts).
    out = swarmkit(
        "train", *(a for a in TINY if not a.startswith("train.total_timesteps")),
        "train.total_timesteps=2048", "sensor.n_neighbours=1",
        "train.imitation={teacher:planner,steps:2048,label_every:4,teacher_share_span:0,"
        "batch_size:256,buffer:4096,updates:2,swarms:[{n_agents:5,n_worlds:2}]}",
        cwd=tmp_path,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    scalars = _tensorboard_scalars(out)
    assert scalars("imitation/samples") == [208.0, 416.0, 624.0, 832.0]
    # The policy's disagreement with the teacher in the side swarm, one per rollout.
    side = scalars("imitation/disagreement_5_agents")
    assert len(side) == 4 and all(v > 0 for v in side), side


def test_a_policy_of_binned_actions_imitates_its_teacher_and_goes_on_with_ppo(tmp_path):
    """The tiny imitation run with 21 bins per action entry: imitated as closely as the
    Gaussian policy is (under a tenth of the labels' mean square), and PPO's updates
    after it run on the histograms' log-probabilities."""
    out = swarmkit("train", *IMITATE, "algo.action_bins=21", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    run_dir = _run_dir(out)
    error, untrained = _error_on_teacher_flights(run_dir / "imitated")
    assert untrained > 1e-3
    assert error < 0.1 * untrained, (error, untrained)
    policy = _policy(run_dir / "final")
    assert type(policy).__name__ == "BinnedPolicy" and policy.bins == 21
    assert policy.action_net.out_features == 4 * 21 and not hasattr(policy, "log_std")
