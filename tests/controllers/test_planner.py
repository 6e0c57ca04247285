"""The privileged planner: its cost-to-go fields, and flights through dense columns."""

from __future__ import annotations

import math

import numpy as np
import pytest

import swarmkit
from swarmkit.apps.evaluate import rollout
from swarmkit.controllers.planner import BLOCKED_COST, cost_to_go
from swarmkit.core.episode import END_REASONS, SUCCESS
from swarmkit.core.errors import ConfigError
from swarmkit.core.registry import CONTROLLERS

H = 0.1  # m, spacing of the fields below


def _field(clearance, goal, goal_r=0.0, pref=0.0, narrow=0.0, radius=0.0, disk=None):
    """The cost-to-go over the 10 x 10 m box of ``clearance`` (101, 101), origin (0, 0),
    to a point ``goal``, or to the diameter along y of a waypoint's ``disk`` (x, y,
    radius) moved to x = goal[0], with the wall beside that disk."""
    out = np.zeros_like(clearance)
    wx, wy, wall = disk if disk is not None else (0.0, 0.0, 0.0)
    cost_to_go(
        clearance, H, 0.0, 0.0, 10.0, 10.0, H, *goal, 0.0, 1.0, wall, goal_r, wx, wy, wall,
        radius, pref, narrow, out,
    )  # fmt: skip
    return out


def test_in_the_open_the_field_is_the_octile_distance_to_the_goal():
    field = _field(np.full((101, 101), 100.0), goal=(2.0, 3.0))
    # Along an axis: 6 m; along the diagonal: 4 * sqrt(2) m; a knight's-move-like
    # direction (5, 2) m: 3 straight and 2 diagonal metres, 3 + 2 sqrt(2).
    assert field[80, 30] == pytest.approx(6.0, abs=1e-9)
    assert field[60, 70] == pytest.approx(4.0 * math.sqrt(2.0), abs=1e-9)
    assert field[70, 50] == pytest.approx(3.0 + 2.0 * math.sqrt(2.0), abs=1e-9)
    # Never shorter than the straight line, at most 8.3% longer (octile / Euclid).
    i, k = np.meshgrid(np.arange(101), np.arange(101), indexing="ij")
    euclid = np.hypot(i * H - 2.0, k * H - 3.0)
    assert (field >= euclid - 1e-9).all()
    assert (field <= 1.0824 * euclid + 1e-9).all()


def test_a_wall_sends_the_path_through_its_gap():
    clearance = np.full((101, 101), 100.0)
    clearance[45:56, :] = 0.0  # a wall 1 m thick from x = 4.5 to 5.5 m ...
    clearance[45:56, 80:91] = 100.0  # ... open from y = 8 to 9 m
    field = _field(clearance, goal=(8.0, 2.0))
    # From (2, 2): up to the gap near (4.5, 8), through it, and down to the goal, about
    # hypot(2.5, 6) + 1 + hypot(2.5, 6) = 14.0 m, where the straight line is 6 m and
    # through the wall (BLOCKED_COST per metre) 55 m.
    assert 14.0 <= field[20, 20] <= 14.0 * 1.0824
    # Beside the goal the wall is not in the way: 1 m.
    assert field[70, 20] == pytest.approx(1.0, abs=1e-9)


def test_a_waypoint_field_leads_through_its_disk_from_beside_it():
    # Disk of half-width 1 m (inset) at (5, 5), normal +x; the goal is its diameter moved
    # 1 m past it (x = 6, y 4 to 6). From (4.5, 8), 3 m beside the disk's centre, the
    # path must cross the plane x = 5 within 1 m of y = 5: to (5, 6) first, then on,
    # hypot(0.5, 2) + 1 = 3.06 m, where straight to the goal's nearest point (6, 6) would
    # be 2.5 m.
    field = _field(np.full((101, 101), 100.0), goal=(6.0, 5.0), disk=(5.0, 5.0, 1.0))
    assert 3.06 <= field[45, 80] <= 3.06 * 1.0824
    # On the axis, 2 m before the plane: 3 m straight through.
    assert field[30, 50] == pytest.approx(3.0, abs=1e-9)
    # Past the plane beside the disk the goal is near: from (7, 8) to (6, 6),
    # hypot(1, 2) = 2.24 m, no wall in between.
    assert 2.24 <= field[70, 80] <= 2.24 * 1.0824


def test_narrow_gaps_cost_more_per_metre_and_blocked_cells_cost_the_most():
    # A gap of 0.15 m between body and obstacle everywhere, preferred 0.6 m, narrow 2:
    # each metre costs 1 + 2 * (1 - 0.15 / 0.6) = 2.5; with no gap at all, BLOCKED_COST.
    field = _field(np.full((101, 101), 0.45), goal=(0.0, 0.0), pref=0.6, narrow=2.0, radius=0.3)
    assert field[40, 0] == pytest.approx(4.0 * 2.5, abs=1e-9)
    field = _field(np.full((101, 101), 0.2), goal=(0.0, 0.0), radius=0.3)
    assert field[40, 0] == pytest.approx(4.0 * BLOCKED_COST, abs=1e-6)


# The world frame: boids reads its yaw from the observation's rotation block.
DENSE = [
    "+experiment=generalize", "world.layout_seed=0", "env.n_worlds=16", "seed=0",
    "train.imitation=null", "sensor.frame=world",
]  # fmt: skip


def _episodes(controller: str, params: dict | None = None):
    env = swarmkit.make_env(DENSE)
    return rollout(env, CONTROLLERS.build(controller, params or {}, "controller", env=env).act)


def test_the_planner_flies_dense_random_columns_where_boids_mostly_fails():
    # 16 layouts of 80 to 120 columns of 0.15 to 0.25 m in 20 x 20 m, random tracks of 1
    # to 4 waypoints, 4 agents. Measured: the planner 16 of 16, boids 10 of 16.
    planner = _episodes("planner")
    counts = np.bincount(planner.reason, minlength=len(END_REASONS))
    assert counts[SUCCESS] >= 15, dict(zip(END_REASONS, counts))
    boids = _episodes("boids")
    assert (boids.reason == SUCCESS).sum() <= 11
    # Faster than boids where both succeed (10 episodes: 8.10 s against 8.85 s measured).
    both = (planner.reason == SUCCESS) & (boids.reason == SUCCESS)
    assert planner.length[both].mean() < boids.length[both].mean()


def test_a_bad_parameter_is_refused_at_construction_with_its_name():
    env = swarmkit.make_env(["env.n_worlds=1"])
    with pytest.raises(ConfigError, match="headings"):
        CONTROLLERS.build("planner", {"headings": 2}, "controller", env=env)
    with pytest.raises(ConfigError, match="obstacle_margin"):
        CONTROLLERS.build("planner", {"obstacle_margin": -0.1}, "controller", env=env)
    with pytest.raises(ConfigError, match=r"yaw.*expected one of \('hold', 'velocity'\)"):
        CONTROLLERS.build("planner", {"yaw": "waypoint"}, "controller", env=env)


def _bearing_errors(yaw_mode: str) -> np.ndarray:
    """|bearing of the velocity - yaw| (rad) of every agent faster than 0.8 m/s, steps 50
    to 300 of the planner's flight through 4 dense layouts."""
    from swarmkit.core.dynamics import yaw_of

    env = swarmkit.make_env([*DENSE, "env.n_worlds=4"])
    planner = CONTROLLERS.build("planner", {"yaw": yaw_mode}, "controller", env=env)
    obs, errors = env.reset(), []
    for step in range(300):
        obs, _, _ = env.step_arrays(np.clip(planner.act(obs), -1.0, 1.0))
        s = env.state
        bearing = np.arctan2(s[..., 4], s[..., 3])
        yaw = yaw_of(s[..., 6], s[..., 7], s[..., 8], s[..., 9])
        fast = np.hypot(s[..., 3], s[..., 4]) > 0.8
        if step >= 50:
            errors.append(np.abs(np.angle(np.exp(1j * (bearing - yaw))))[fast])
    return np.concatenate(errors)


def test_yaw_velocity_turns_each_agent_toward_where_it_flies():
    # Holding its yaw, an agent flies a random track's later segments and its detours
    # sideways. Measured over about 3400 agent-steps each: held, median 6.7 deg, 90th
    # percentile 16.1 deg, 99th 42.1 deg; steered to its velocity, 0.9, 3.2 and 7.3 deg.
    held, turned = np.degrees(_bearing_errors("hold")), np.degrees(_bearing_errors("velocity"))
    assert len(held) > 3000 and len(turned) > 3000
    assert np.median(turned) < 0.5 * np.median(held)
    assert np.quantile(turned, 0.9) < 8.0 < np.quantile(held, 0.9)
    assert np.quantile(turned, 0.99) < 20.0 < np.quantile(held, 0.99)


def test_asked_every_fourth_step_the_planner_acts_as_when_asked_at_each():
    # Episodes of 30 steps in 4 per-world layouts: worlds start new layouts and tracks at
    # steps 30, 60 and 90, between two of the sparse planner's calls (steps 0, 4, 8, ...),
    # which must notice them from the episode counter and rebuild its grids and fields.
    overrides = [*DENSE[:-2], "env.n_worlds=4", "env.max_steps=30", "train.imitation=null"]
    dense_env, sparse_env = swarmkit.make_env(overrides), swarmkit.make_env(overrides)
    dense = CONTROLLERS.build("planner", {}, "controller", env=dense_env)
    sparse = CONTROLLERS.build("planner", {}, "controller", env=sparse_env)
    assert dense.stateless
    obs_dense, obs_sparse = dense_env.reset(), sparse_env.reset()
    compared = 0
    for step in range(120):
        action = dense.act(obs_dense)
        if step % 4 == 0:
            np.testing.assert_array_equal(sparse.act(obs_sparse), action)
            compared += 1
        obs_dense, _, _ = dense_env.step_arrays(action)
        obs_sparse, _, _ = sparse_env.step_arrays(action)
    assert compared == 30
    assert (dense_env.episode_count >= 4).all()  # the first episode and the three after it


def test_a_teacher_with_memory_cannot_label_every_few_steps():
    from swarmkit.apps.imitation import build_teacher
    from swarmkit.apps.train import ImitationParams

    env = swarmkit.make_env(["env.n_worlds=1"])
    with pytest.raises(ConfigError, match=r"label_every=4: teacher boids keeps memory"):
        build_teacher(ImitationParams(teacher="boids", label_every=4), env)
    assert build_teacher(ImitationParams(teacher="planner", label_every=4), env).stateless


def test_a_planner_blind_to_the_map_routes_its_fields_through_the_columns():
    # One world of the dense layouts: the fields of a planner with field_obstacles=false
    # ignore the columns (only its rollouts meet them), those of the default route round.
    overrides = [*DENSE[:-2], "env.n_worlds=1", "train.imitation=null"]
    fields = {}
    for blind in (False, True):
        env = swarmkit.make_env(overrides)
        planner = CONTROLLERS.build(
            "planner", {"field_obstacles": not blind}, "controller", env=env
        )
        planner.act(env.reset())
        slot = int(np.flatnonzero(planner.slot_key[0] >= 0)[0])
        fields[blind] = planner.fields[0, slot].astype(np.float64)
    batch, h = env.worlds, planner.params.grid_spacing
    lo = batch.bounds_lo[0]
    # At each column's centre node against the cheaper node 0.6 m beside it (3 cells
    # along x): blind, the field rises by at most the 0.6 m between them (at most 1 per
    # metre in the open); mapped, the centre lies inside the column, where a metre costs
    # BLOCKED_COST, and is dearer by far.
    rises = {False: [], True: []}
    for cx, cy in batch.columns[0, : batch.n_columns[0], :2]:
        i, k = int(round((cx - lo[0]) / h)), int(round((cy - lo[1]) / h))
        if not (3 <= i < fields[True].shape[0] - 3 and 0 <= k < fields[True].shape[1]):
            continue
        for blind in (False, True):
            f = fields[blind]
            rises[blind].append(f[i, k] - min(f[i - 3, k], f[i + 3, k]))
    assert len(rises[True]) >= 50
    # Measured: 91 of the 92 blind rises at most 0.6 m (the other, 4.4, is a node by the
    # wall the field keeps beside its waypoint's disk); the mapped ones 6.6 m and more.
    blind, mapped = np.array(rises[True]), np.array(rises[False])
    assert len(blind) >= 50
    assert (blind <= 0.6 + 1e-5).mean() >= 0.95
    assert mapped.min() > 5.0
