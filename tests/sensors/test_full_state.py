"""The full-state sensor: every observation block on a hand-made two-world swarm."""

from __future__ import annotations

import numpy as np
import pytest

from swarmkit.core.errors import ConfigError
from swarmkit.core.registry import SENSORS
from swarmkit.sensors.full_state import FullState
from swarmkit.worlds.base import Esdf, Track, Waypoint, World, column_sdf

SPACING = 0.1  # m


def column_world(columns, lo=(-3.0, -5.0, 0.0), hi=(8.0, 7.0, 3.0)) -> World:
    """A world of vertical columns; ``columns=None`` gives a world without primitives."""
    cols = None if columns is None else np.asarray(columns, dtype=np.float64).reshape(-1, 5)
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    shape = np.round((hi - lo) / SPACING).astype(int) + 1
    axes = [lo[i] + SPACING * np.arange(shape[i]) for i in range(3)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    values = np.full(len(nodes), 10.0)
    if cols is not None:
        column_sdf(cols, nodes, values)
    track = Track(
        "t",
        [Waypoint(np.array([5.0, 1.0, 1.5]), np.array([1.0, 0.0, 0.0]), 1.0)],
        starts=np.zeros((4, 3)),
    )
    return World(
        name="columns" if cols is not None else "mesh only",
        bounds_lo=lo,
        bounds_hi=hi,
        esdf=Esdf(lo, SPACING, values.reshape(shape)),
        tracks={"t": track},
        track=track,
        columns=cols,
    )


def column(x: float, y: float, r: float = 0.2) -> list[float]:
    return [x, y, r, -1.0, 4.0]


# Centre distances from (1, 1): 1, 2, 2.83, 3, 4, 5, 5.66 m.
COLUMNS = [
    column(6.0, 1.0),
    column(1.0, 0.0),
    column(5.0, 5.0),
    column(-1.0, 1.0),
    column(1.0, -3.0),
    column(3.0, 3.0),
    column(1.0, 4.0),
]


@pytest.fixture(scope="module")
def world() -> World:
    return column_world(COLUMNS)


def quat_yaw(yaw) -> np.ndarray:
    yaw = np.asarray(yaw, dtype=np.float64)
    return np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=-1)


def swarm():
    """Two worlds of three agents: state (2, 3, 17), waypoint (2, 3, 3), informed (2, 3)."""
    p = np.array(
        [
            [[1.0, 1.0, 1.5], [3.0, 1.0, 1.5], [1.0, 2.0, 1.0]],
            [[4.0, -1.0, 1.0], [4.0, 2.0, 1.0], [2.0, -1.0, 2.0]],
        ]
    )
    v = np.array(
        [
            [[0.5, 0.0, 0.0], [0.0, 0.5, 0.1], [0.0, 0.0, 0.0]],
            [[1.0, 1.0, 0.0], [0.0, 0.0, 0.0], [-0.2, 0.0, 0.3]],
        ]
    )
    yaw = np.array([[0.0, np.pi / 2, 0.0], [np.pi, 0.0, -np.pi / 2]])
    state = np.zeros((2, 3, 17))
    state[..., :3], state[..., 3:6], state[..., 6:10] = p, v, quat_yaw(yaw)
    state[..., 10:13] = 0.3  # body rates, not observed
    state[..., 13:] = 500.0  # rotor speeds, model specific, ignored
    waypoint = np.broadcast_to([5.0, 1.0, 1.5], (2, 3, 3)).copy()
    informed = np.array([[True, True, True], [True, True, False]])
    return state, waypoint, informed


def observe(sensor, state, waypoint, informed, rng=None) -> np.ndarray:
    out = sensor.empty(state.shape[0])
    sensor.observe(state, waypoint, informed, out, rng=rng)
    return out


def nearest_columns_reference(columns, p, m) -> np.ndarray:
    surface = np.hypot(columns[:, 0] - p[0], columns[:, 1] - p[1]) - columns[:, 2]
    order = np.argsort(surface, kind="stable")[:m]
    return (columns[order, :2] - p[:2]).reshape(-1)


def test_layout_block_by_block(world):
    sensor = SENSORS.build("full_state", {}, "sensor", world=world, n_agents=3)
    assert sensor.obs_dim == 18 + 3 * 2 + 2 * 5 == 34
    state, waypoint, informed = swarm()
    obs = observe(sensor, state, waypoint, informed)
    assert obs.dtype == np.float32 and obs.shape == (2, 3, 34)
    lay = sensor.layout
    assert [(c.name, c.frame) for c in sensor.components] == [
        ("position", "world"),
        ("velocity", "world"),
        ("rotation", "body->world"),
        ("waypoint", "world"),
        ("neighbours", "world"),
        ("columns", "world"),
    ]
    o = obs[0, 0]
    np.testing.assert_array_equal(o[lay["position"]], [1.0, 1.0, 1.5])
    np.testing.assert_array_equal(o[lay["velocity"]], [0.5, 0.0, 0.0])
    np.testing.assert_allclose(o[lay["rotation"]], np.eye(3).reshape(-1), atol=1e-7)
    # A 90 degree yaw maps body x to world y: R = [[0, -1, 0], [1, 0, 0], [0, 0, 1]].
    np.testing.assert_allclose(obs[0, 1, lay["rotation"]], [0, -1, 0, 1, 0, 0, 0, 0, 1], atol=1e-7)
    np.testing.assert_array_equal(o[lay["waypoint"]], [4.0, 0.0, 0.0])
    np.testing.assert_array_equal(obs[0, 1, lay["waypoint"]], [2.0, 0.0, 0.0])
    # Agent 2 at (1, 2, 1) is 1.1 m away, agent 1 at (3, 1, 1.5) 2 m: agent 2 comes first.
    np.testing.assert_array_equal(o[lay["neighbours"]], [0.0, 1.0, -0.5, 2.0, 0.0, 0.0])
    # The five nearest columns, nearest first: centres at 1, 2, 2.83, 3 and 4 m.
    np.testing.assert_array_equal(o[lay["columns"]], [0, -1, -2, 0, 2, 2, 0, 3, 0, -4])
    for w in range(2):
        for a in range(3):
            np.testing.assert_allclose(
                obs[w, a, lay["columns"]],
                nearest_columns_reference(world.columns, state[w, a, :3], 5),
                atol=1e-6,
            )
            np.testing.assert_allclose(obs[w, a, lay["position"]], state[w, a, :3])
            np.testing.assert_allclose(obs[w, a, lay["velocity"]], state[w, a, 3:6])


def test_heading_frame_turns_every_relative_vector_with_the_yaw(world):
    # Agent 1 of world 0 faces +y (yaw 90 deg): what lies along world +x is on its right,
    # (x, y) -> (y, -x); agent 0 faces +x and reads the world frame itself. The absolute
    # position stays in the world frame.
    state, waypoint, informed = swarm()
    plain = observe(SENSORS.build("full_state", {}, "sensor", world=world, n_agents=3),
                    state, waypoint, informed)  # fmt: skip
    sensor = SENSORS.build("full_state", {"frame": "heading"}, "sensor", world=world, n_agents=3)
    obs = observe(sensor, state, waypoint, informed)
    lay = sensor.layout
    np.testing.assert_array_equal(obs[0, 0], plain[0, 0])
    o, w = obs[0, 1], plain[0, 1]
    np.testing.assert_array_equal(o[lay["position"]], [3.0, 1.0, 1.5])
    np.testing.assert_allclose(o[lay["velocity"]], [0.5, 0.0, 0.1], atol=1e-7)
    np.testing.assert_allclose(o[lay["waypoint"]], [0.0, -2.0, 0.0], atol=1e-7)
    np.testing.assert_allclose(o[lay["rotation"]], np.eye(3).reshape(-1), atol=1e-7)
    for name, size in (("neighbours", 3), ("columns", 2)):
        turned = w[lay[name]].reshape(-1, size).copy()
        turned[:, [0, 1]] = turned[:, [1, 0]] * [1.0, -1.0]
        np.testing.assert_allclose(o[lay[name]], turned.reshape(-1), atol=1e-6)
    assert [(c.name, c.frame) for c in sensor.components][:3] == [
        ("position", "world"), ("velocity", "heading"), ("rotation", "body->heading"),
    ]  # fmt: skip


def test_rotation_matrix_follows_the_quaternion(world):
    state, waypoint, informed = swarm()
    obs = observe(FullState(FullState.Params(), world=world, n_agents=3), state, waypoint, informed)
    rot = obs[..., 6:15].reshape(2, 3, 3, 3).astype(np.float64)
    yaw = np.array([[0.0, np.pi / 2, 0.0], [np.pi, 0.0, -np.pi / 2]])
    c, s = np.cos(yaw), np.sin(yaw)
    want = np.zeros((2, 3, 3, 3))
    want[..., 0, 0], want[..., 0, 1], want[..., 1, 0], want[..., 1, 1] = c, -s, s, c
    want[..., 2, 2] = 1.0
    np.testing.assert_allclose(rot, want, atol=1e-6)


def test_neighbour_order(world):
    state, waypoint, informed = swarm()
    nearest = SENSORS.build("full_state", {}, "sensor", world=world, n_agents=3)
    by_index = SENSORS.build(
        "full_state", {"neighbour_order": "index"}, "sensor", world=world, n_agents=3
    )
    nb = nearest.layout["neighbours"]
    a = observe(nearest, state, waypoint, informed)[..., nb]
    b = observe(by_index, state, waypoint, informed)[..., nb]
    # World 1, agent 0 at (4, -1, 1): agent 1 is 3 m away, agent 2 at 2.24 m.
    np.testing.assert_array_equal(b[1, 0], [0.0, 3.0, 0.0, -2.0, 0.0, 1.0])
    np.testing.assert_array_equal(a[1, 0], [-2.0, 0.0, 1.0, 0.0, 3.0, 0.0])
    # Either way the blocks are the relative positions p_j - p_i of the others.
    for w in range(2):
        for i in range(3):
            others = [j for j in range(3) if j != i]
            rel = state[w, others, :3] - state[w, i, :3]
            np.testing.assert_allclose(b[w, i].reshape(2, 3), rel, atol=1e-6)
            dist = np.linalg.norm(a[w, i].reshape(2, 3), axis=1)
            assert dist[0] <= dist[1]


def test_uninformed_agents_get_zero_waypoint(world):
    sensor = SENSORS.build("full_state", {}, "sensor", world=world, n_agents=3)
    state, waypoint, informed = swarm()
    obs = observe(sensor, state, waypoint, informed)
    wp = sensor.layout["waypoint"]
    np.testing.assert_array_equal(obs[1, 2, wp], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(obs[1, 1, wp], [1.0, -1.0, 0.5])
    informed[:] = False
    obs = observe(sensor, state, waypoint, informed)
    np.testing.assert_array_equal(obs[..., wp], 0.0)


def test_columns_ranked_by_surface_distance():
    # A 1 m column 2.5 m away (surface at 1.5 m) beats a 0.2 m column 2 m away (1.8 m).
    world = column_world([column(1.0, 3.0), column(3.5, 1.0, 1.0)])
    sensor = SENSORS.build("full_state", {"n_columns": 2}, "sensor", world=world, n_agents=1)
    state, waypoint, informed = swarm()
    obs = observe(sensor, state[:, :1], waypoint[:, :1], informed[:, :1])
    np.testing.assert_array_equal(obs[0, 0, sensor.layout["columns"]], [2.5, 0.0, 0.0, 2.0])


def test_missing_columns_are_padded_straight_ahead():
    world = column_world([column(1.0, 0.0), column(-1.0, 1.0)])
    sensor = SENSORS.build("full_state", {"pad_distance": 50.0}, "sensor", world=world, n_agents=3)
    state, waypoint, informed = swarm()
    obs = observe(sensor, state, waypoint, informed)
    cols = obs[..., sensor.layout["columns"]].reshape(2, 3, 5, 2)
    np.testing.assert_array_equal(cols[0, 0, :2], [[0.0, -1.0], [-2.0, 0.0]])
    # Slots 3-5 hold a point 50 m along the heading: +x for yaw 0, +y for agent 1 (90 deg).
    np.testing.assert_allclose(cols[0, 0, 2:], np.tile([50.0, 0.0], (3, 1)), atol=1e-5)
    np.testing.assert_allclose(cols[0, 1, 2:], np.tile([0.0, 50.0], (3, 1)), atol=1e-5)
    np.testing.assert_allclose(cols[1, 0, 2:], np.tile([-50.0, 0.0], (3, 1)), atol=1e-5)


@pytest.mark.parametrize(("n_agents", "m"), [(1, 5), (3, 5), (6, 2), (2, 0)])
def test_obs_dim_formula(world, n_agents, m):
    sensor = SENSORS.build("full_state", {"n_columns": m}, "sensor", world=world, n_agents=n_agents)
    assert sensor.obs_dim == 18 + 3 * (n_agents - 1) + 2 * m
    state = np.zeros((2, n_agents, 13))
    state[..., 0] = np.arange(n_agents)
    state[..., 6] = 1.0
    obs = observe(sensor, state, np.zeros((2, n_agents, 3)), np.ones((2, n_agents), bool))
    assert obs.shape == (2, n_agents, sensor.obs_dim) and obs.dtype == np.float32


def test_refuses_a_world_without_primitives():
    with pytest.raises(ConfigError, match="sensor=lidar"):
        SENSORS.build("full_state", {}, "sensor", world=column_world(None), n_agents=3)
    # The lidar serves the same world.
    SENSORS.build("lidar", {}, "sensor", world=column_world(None), n_agents=3)


def test_bad_params_name_the_key(world):
    with pytest.raises(ConfigError, match=r"sensor\.n_columns=-1"):
        SENSORS.build("full_state", {"n_columns": -1}, "sensor", world=world, n_agents=3)
    with pytest.raises(ConfigError, match=r"sensor\.neighbour_order"):
        SENSORS.build("full_state", {"neighbour_order": "far"}, "sensor", world=world, n_agents=3)
    with pytest.raises(ConfigError, match=r"sensor\.pad_distanc"):
        SENSORS.build("full_state", {"pad_distanc": 3.0}, "sensor", world=world, n_agents=3)


def test_neighbour_noise_off_by_default_and_reproducible(world):
    state, waypoint, informed = swarm()
    clean = SENSORS.build("full_state", {}, "sensor", world=world, n_agents=3)
    rng = np.random.default_rng(0)
    before = rng.bit_generator.state
    base = observe(clean, state, waypoint, informed, rng)
    assert rng.bit_generator.state == before
    noisy = SENSORS.build(
        "full_state",
        {"neighbour_noise_std": 0.05, "neighbour_order": "index"},
        "sensor",
        world=world,
        n_agents=3,
    )
    a = observe(noisy, state, waypoint, informed, np.random.default_rng(3))
    b = observe(noisy, state, waypoint, informed, np.random.default_rng(3))
    c = observe(noisy, state, waypoint, informed, np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    nb = noisy.layout["neighbours"]
    rest = np.ones(noisy.obs_dim, dtype=bool)
    rest[nb] = False
    np.testing.assert_array_equal(a[..., rest], base[..., rest])  # only neighbours are noisy
    by_index = observe(
        SENSORS.build(
            "full_state", {"neighbour_order": "index"}, "sensor", world=world, n_agents=3
        ),
        state,
        waypoint,
        informed,
    )
    err = (a[..., nb] - by_index[..., nb]).astype(np.float64)
    assert 0.0 < np.abs(err).max() < 0.3


def test_config_yaml_lists_every_param_with_its_default():
    import yaml

    from swarmkit.core.config import conf_dir

    cfg = yaml.safe_load((conf_dir() / "sensor" / "full_state.yaml").read_text())
    assert cfg.pop("name") == "full_state"
    assert cfg == vars(FullState.Params())


@pytest.mark.parametrize("m", [1, 5, 12])
def test_candidate_grid_gives_the_full_scan_ranking(m):
    """The per-cell candidate lists rank exactly as the scan of every column does.

    300 columns of radius 0.05 to 0.6 m in 11 x 12 m; agents uniform over the bounds and
    2 m beyond (where every column is scanned), plus agents exactly on cell corners.
    """
    rng = np.random.default_rng(7)
    k = 300
    cols = np.column_stack(
        [
            rng.uniform(-3.0, 8.0, k),
            rng.uniform(-5.0, 7.0, k),
            rng.uniform(0.05, 0.6, k),
            np.full(k, -1.0),
            np.full(k, 4.0),
        ]
    )
    world = column_world(cols)
    sensor = SENSORS.build("full_state", {"n_columns": m}, "sensor", world=world, n_agents=1)
    grid = sensor._grid
    assert grid.cell == 0.25 and grid.shape == (44, 48)  # the smallest cell: 11 x 12 m
    candidates = np.diff(grid.offsets)
    assert m <= candidates.min() and candidates.max() < k
    n = 4000
    p = rng.uniform([-5.0, -7.0], [10.0, 9.0], (n, 2))
    corners = grid.lo + grid.cell * rng.integers(0, 49, (500, 2))
    p = np.vstack([p, corners])
    state = np.zeros((len(p), 1, 13))
    state[:, 0, :2] = p
    state[:, 0, 2] = 1.5
    state[:, 0, 6] = 1.0
    waypoint = np.zeros((len(p), 1, 3))
    obs = observe(sensor, state, waypoint, np.ones((len(p), 1), dtype=bool))
    got = obs[:, 0, sensor.layout["columns"]]
    want = np.array([nearest_columns_reference(cols, q, m) for q in p], dtype=np.float32)
    np.testing.assert_array_equal(got, want)


def test_no_grid_when_every_column_is_observed(world):
    sensor = SENSORS.build("full_state", {"n_columns": 7}, "sensor", world=world, n_agents=1)
    assert sensor._grid.shape == (0, 0)  # 7 columns, all observed: nothing to cull


@pytest.mark.parametrize("kind", ["full_state", "lidar"])
def test_a_far_waypoint_is_observed_at_the_waypoint_range_along_its_direction(world, kind):
    # From (1, 1, 1.5) to (5, 1, 1.5): 4 m, under a 3 m range: (3, 0, 0); the agent at
    # (4, 2, 1) is at (1, -1, 0.5), 1.5 m, inside it: unchanged; the uninformed one: zeros.
    sensor = SENSORS.build(kind, {"waypoint_range": 3.0}, "sensor", world=world, n_agents=3)
    state, waypoint, informed = swarm()
    obs = observe(sensor, state, waypoint, informed)
    seen = obs[..., sensor.layout["waypoint"]]
    np.testing.assert_allclose(seen[0, 0], [3.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(seen[1, 1], [1.0, -1.0, 0.5], atol=1e-6)
    np.testing.assert_array_equal(seen[1, 2], [0.0, 0.0, 0.0])
    # Shortened, never lengthened: every observed vector at most 3 m long.
    assert np.linalg.norm(seen, axis=-1).max() <= 3.0 + 1e-6
    with pytest.raises(ConfigError, match=r"sensor\.waypoint_range=0"):
        SENSORS.build(kind, {"waypoint_range": 0.0}, "sensor", world=world, n_agents=3)
