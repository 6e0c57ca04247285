"""The LiDAR sensor: ranges against analytic ray-cylinder hits, sectors, layout, noise."""

from __future__ import annotations

import numpy as np
import pytest

from swarmkit.core.errors import ConfigError
from swarmkit.core.registry import SENSORS, WORLDS
from swarmkit.sensors.lidar import Lidar, _ray_grid, cast_rays
from swarmkit.worlds.base import Esdf, Track, Waypoint, World, column_sdf

SPACING = 0.1  # m
TOL = 0.02  # m, accuracy target of the ranges
FULL = {"full_scan": True}  # trace every ray to its return, so `scan` holds true ranges


def column_world(columns, lo=(-11.0, -11.0, 0.0), hi=(11.0, 11.0, 3.0)) -> World:
    """A world of vertical columns whose ESDF is the exact column distance at the nodes."""
    columns = np.asarray(columns, dtype=np.float64).reshape(-1, 5)
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    shape = np.round((hi - lo) / SPACING).astype(int) + 1
    axes = [lo[i] + SPACING * np.arange(shape[i]) for i in range(3)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    values = np.empty(len(nodes))
    column_sdf(columns, nodes, values)
    track = Track(
        "t",
        [Waypoint(np.array([5.0, 0.0, 1.5]), np.array([1.0, 0.0, 0.0]), 1.0)],
        starts=np.zeros((4, 3)),
    )
    return World(
        name="columns",
        bounds_lo=lo,
        bounds_hi=hi,
        esdf=Esdf(lo, SPACING, values.reshape(shape)),
        tracks={"t": track},
        track=track,
        columns=columns,
    )


def column(x: float, y: float, r: float = 0.2, top: float = 4.0) -> list[float]:
    # Through floor and ceiling by default, so the ESDF does not depend on z.
    return [x, y, r, -1.0, top]


def quat_yaw(yaw) -> np.ndarray:
    yaw = np.asarray(yaw, dtype=np.float64)
    q = np.zeros((*yaw.shape, 4))
    q[..., 0] = np.cos(yaw / 2)
    q[..., 3] = np.sin(yaw / 2)
    return q


def make_state(positions, yaw, velocity=None) -> np.ndarray:
    """State (W, A, 17): p, v, q(yaw), omega = 0, four rotor speeds that sensors ignore."""
    positions = np.asarray(positions, dtype=np.float64)
    state = np.zeros((*positions.shape[:2], 17))
    state[..., :3] = positions
    if velocity is not None:
        state[..., 3:6] = velocity
    state[..., 6:10] = quat_yaw(np.broadcast_to(yaw, positions.shape[:2]))
    state[..., 13:] = 400.0
    return state


def observe(sensor, state, waypoint=None, informed=None, rng=None) -> np.ndarray:
    w, a = state.shape[:2]
    waypoint = np.zeros((w, a, 3)) if waypoint is None else waypoint
    informed = np.ones((w, a), dtype=bool) if informed is None else informed
    out = sensor.empty(w)
    sensor.observe(state, waypoint, informed, out, rng=rng)
    return out


def analytic_ranges(columns, origins, headings, max_range, dr=0.0) -> np.ndarray:
    """First intersection of 2D rays with circles of radius r + dr, m."""
    out = np.full(len(origins), max_range)
    dx, dy = np.cos(headings), np.sin(headings)
    for cx, cy, r, _, _ in columns:
        ox, oy = origins[:, 0] - cx, origins[:, 1] - cy
        b = ox * dx + oy * dy
        disc = b * b - (ox * ox + oy * oy - (r + dr) ** 2)
        t = -b - np.sqrt(np.maximum(disc, 0.0))
        out = np.where((disc >= 0) & (t >= 0), np.minimum(out, t), out)
    return out


@pytest.fixture(scope="module")
def one_column() -> World:
    return column_world([column(3.0, 0.0)])


def forest_world(top: float) -> World:
    """100 columns of radius 0.2 m in a 20 x 20 m area, at least 0.8 m apart."""
    rng = np.random.default_rng(0)
    centres: list[np.ndarray] = []
    while len(centres) < 100:
        c = rng.uniform(-10.0, 10.0, 2)
        if all(np.hypot(*(c - o)) > 0.8 for o in centres):
            centres.append(c)
    return column_world([column(x, y, top=top) for x, y in centres])


@pytest.fixture(scope="module")
def forest() -> World:
    return forest_world(top=4.0)


@pytest.fixture(scope="module")
def capped_forest() -> World:
    """The same columns ending at z = 2.6 m, inside the grid: the ESDF depends on z."""
    return forest_world(top=2.6)


def test_known_ray_hits_known_column(one_column):
    # Agent at the origin facing +x, column at x = 3 of radius 0.2: the hit is at 2.8 m.
    sensor = SENSORS.build("lidar", FULL, "sensor", world=one_column, n_agents=1)
    state = make_state([[[0.0, 0.0, 1.5]]], 0.0)
    obs = observe(sensor, state)
    assert sensor.scan[0, 0, 0] == pytest.approx(2.8, abs=TOL)
    # Rays 6 degrees off the axis pass 3 tan(6 deg) = 0.32 m from the centre: no hit.
    assert sensor.scan[0, 0, 1] == 10.0 and sensor.scan[0, 0, 59] == 10.0
    assert sensor.sector_ranges[0, 0].tolist()[1:] == [10.0] * 5
    assert sensor.sector_ranges[0, 0, 0] == pytest.approx(2.8, abs=TOL)
    np.testing.assert_allclose(sensor.sector_points[0, 0, 0], [2.8, 0.0, 0.0], atol=TOL)
    assert obs[0, 0, sensor.layout["sectors"]][0] == pytest.approx(2.8, abs=TOL)
    np.testing.assert_allclose(
        sensor.ranges(one_column, [[0.0, 0.0, 1.5]], [0.0]), sensor.scan[0], atol=1e-6
    )
    np.testing.assert_allclose(
        cast_rays(one_column, [[0.0, 0.0, 1.5]], [0.0], 60, 10.0), sensor.scan[0], atol=1e-6
    )


@pytest.mark.parametrize(
    ("yaw_deg", "ray", "sector"),
    [(0.0, 0, 0), (90.0, 45, 4), (30.0, 55, 5), (-90.0, 15, 1), (180.0, 30, 3)],
)
def test_yaw_moves_the_hit_to_its_sector(one_column, yaw_deg, ray, sector):
    # The column sits at world heading 0; relative to the body it is at -yaw, which is
    # ray (-yaw / 6 deg) mod 60 and sector ray // 10.
    sensor = SENSORS.build("lidar", FULL, "sensor", world=one_column, n_agents=1)
    observe(sensor, make_state([[[0.0, 0.0, 1.5]]], np.radians(yaw_deg)))
    scan = sensor.scan[0, 0]
    assert int(np.argmin(scan)) == ray
    assert scan[ray] == pytest.approx(2.8, abs=TOL)
    assert int(np.argmin(sensor.sector_ranges[0, 0])) == sector
    # The closest point is reported in the world frame, so it does not turn with yaw.
    np.testing.assert_allclose(sensor.sector_points[0, 0, sector], [2.8, 0.0, 0.0], atol=TOL)


def random_rays(world):
    """About 160k rays from 2670 free points of ``world`` at random headings."""
    rng = np.random.default_rng(1)
    p = rng.uniform([-10.0, -10.0, 0.5], [10.0, 10.0, 2.5], size=(3000, 3))
    p = p[world.sdf(p) > 0.1]
    yaw = rng.uniform(-np.pi, np.pi, len(p))
    origins = np.repeat(p, 60, axis=0)
    headings = (yaw[:, None] + 2 * np.pi * np.arange(60) / 60).reshape(-1)
    return p, yaw, origins, headings


@pytest.mark.parametrize("kind", ["extruded", "capped"])
def test_column_tracer_is_exact(forest, capped_forest, kind):
    # Capped columns end at z = 2.6 m: points above that see nothing of them.
    world = forest if kind == "extruded" else capped_forest
    p, yaw, origins, headings = random_rays(world)
    got = cast_rays(world, p, yaw, 60, 10.0, tracer="columns").reshape(-1)
    want = analytic_ranges(world.columns, origins, headings, 10.0)
    if kind == "capped":
        want[origins[:, 2] > 2.6] = 10.0
    assert got.size > 150_000 and (got < 10.0).mean() > 0.3  # 49% of the rays hit
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    # On column worlds "auto" takes this tracer.
    np.testing.assert_array_equal(
        cast_rays(world, p[:50], yaw[:50]), got[: 50 * 60].reshape(50, 60)
    )


@pytest.mark.parametrize("kind", ["extruded", "capped"])
def test_random_rays_match_ray_cylinder_intersection(forest, capped_forest, kind):
    # Extruded worlds are cast through one ESDF layer, capped ones through the full grid.
    forest = forest if kind == "extruded" else capped_forest
    assert (_ray_grid(forest.esdf.values).shape[2] == 1) == (kind == "extruded")
    p, yaw, origins, headings = random_rays(forest)
    got = cast_rays(forest, p, yaw, 60, 10.0, tracer="esdf").reshape(-1)
    want = analytic_ranges(forest.columns, origins, headings, 10.0)
    # A ray passing within 1 cm of a column's silhouette is ill-conditioned for any
    # grid-based caster: a sub-centimetre change of the surface moves its range by metres.
    # There, the range must lie between those of columns 1 cm thicker and thinner.
    thick = analytic_ranges(forest.columns, origins, headings, 10.0, dr=0.01)
    thin = analytic_ranges(forest.columns, origins, headings, 10.0, dr=-0.01)
    grazing = _near_silhouette(forest.columns, origins, headings, want, 0.01)
    err = np.abs(got - want)[~grazing]
    print(
        f"\nLiDAR vs analytic ({kind}): {err.size} rays, max error {err.max() * 100:.2f} cm, "
        f"mean {err.mean() * 1000:.2f} mm; {grazing.mean():.1%} grazing rays bracketed"
    )
    assert err.size > 100_000
    assert err.max() < TOL
    assert np.all(got[grazing] >= thick[grazing] - TOL)
    assert np.all(got[grazing] <= thin[grazing] + TOL)


def _near_silhouette(columns, origins, headings, hit, tol) -> np.ndarray:
    near = np.zeros(len(origins), dtype=bool)
    dx, dy = np.cos(headings), np.sin(headings)
    for cx, cy, r, _, _ in columns:
        ox, oy = cx - origins[:, 0], cy - origins[:, 1]
        along = ox * dx + oy * dy
        perp = np.abs(ox * dy - oy * dx)
        near |= (np.abs(perp - r) < tol) & (along > 0) & (along - r < hit + tol)
    return near


def _two_nearest_surfaces(columns, points) -> tuple[np.ndarray, np.ndarray]:
    """Distances (n,) from 2D ``points`` (n, 2) to the nearest and second-nearest column
    surface, m (negative inside)."""
    d = np.linalg.norm(points[:, None, :] - columns[None, :, :2], axis=-1) - columns[:, 2]
    d.partition(1, axis=1)
    return d[:, 0], d[:, 1]


def test_esdf_hits_lie_on_the_columns_from_random_poses():
    # A layout no other test flies (world.seed=41): 100 columns of 0.2 m, some nearly
    # touching or overlapping. 1000 random poses at least an agent radius (0.3 m) from
    # every column, 60 rays each, traced through the 0.1 m ESDF as in a full scan.
    world = WORLDS.build("random_columns", {"seed": 41}, "world", agent_radius=0.3, n_agents=4)
    rng = np.random.default_rng(5)
    p = rng.uniform([-3.0, -13.0, 0.5], [23.0, 13.0, 3.5], size=(8000, 3))
    p = p[world.sdf(p) > 0.3][:1000]
    yaw = rng.uniform(-np.pi, np.pi, len(p))
    got = cast_rays(world, p, yaw, 60, 10.0, tracer="esdf").reshape(-1)
    origins = np.repeat(p, 60, axis=0)
    headings = (yaw[:, None] + 2 * np.pi * np.arange(60) / 60).reshape(-1)
    cols = world.columns
    want = analytic_ranges(cols, origins, headings, 10.0)
    thick = analytic_ranges(cols, origins, headings, 10.0, dr=0.01)
    thin = analytic_ranges(cols, origins, headings, 10.0, dr=-0.01)
    ray = np.stack([np.cos(headings), np.sin(headings)], axis=1)
    surface, second = _two_nearest_surfaces(cols, origins[:, :2] + got[:, None] * ray)
    exact_gap = np.add(*_two_nearest_surfaces(cols, origins[:, :2] + want[:, None] * ray))
    hit = got < 10.0
    # A hit in a gap narrower than one grid cell between two columns (the distances to
    # both add up to less than 0.1 m) cannot be told from a surface by the grid's nodes.
    gap = (hit & (surface + second < 0.1)) | ((want < 10.0) & (exact_gap < 0.1))
    bracketed = (got >= thick - 1e-9) & (got <= thin + 1e-9)
    err = np.abs(surface[hit & ~gap])
    print(
        f"\nESDF hits from random poses: {got.size} rays, {hit.sum()} hits, "
        f"{err.max() * 100:.2f} cm farthest from a column outside gaps; {gap.sum()} rays "
        f"at gaps, there up to {np.abs(surface[hit & gap]).max() * 100:.2f} cm, "
        f"{(~bracketed).sum()} outside the 1 cm bracket"
    )
    assert p.shape[0] == 1000 and hit.sum() > 15_000  # measured: 19990 hits
    # Everywhere but at such gaps: the hit point lies within 1 cm of a column's surface
    # (measured: 0.80 cm) and the range between those of columns 1 cm thicker and thinner,
    # so no ray stops in free space or passes through a column.
    assert err.max() <= 0.01
    assert np.all(bracketed | gap)
    # At the gaps (0.7% of the rays), measured: 16 rays outside the bracket and hits within
    # 2.0 cm of a column; with the bilinear field alone there, 82 and 3.5 cm.
    assert gap.mean() < 0.02
    assert (~bracketed).mean() < 0.001
    assert np.abs(surface[hit]).max() <= 0.03


@pytest.mark.parametrize("tracer", ["esdf", "columns"])
def test_rays_are_horizontal_at_the_agent_height(tracer):
    # A column ending at z = 2 m blocks rays at 1.5 m but not at 2.3 m, 0.3 m above its top.
    world = column_world([column(3.0, 0.0, top=2.0)])
    scan = cast_rays(world, [[0.0, 0.0, 1.5], [0.0, 0.0, 2.3]], [0.0, 0.0], tracer=tracer)
    assert scan[0, 0] == pytest.approx(2.8, abs=TOL)
    assert np.all(scan[1] == 10.0)


def test_both_tracers_give_the_same_observation_within_2_cm(forest):
    rng = np.random.default_rng(3)
    p = rng.uniform([-9.0, -9.0, 1.0], [9.0, 9.0, 2.0], size=(4000, 3))
    p = p[forest.sdf(p) > 0.1][:2000].reshape(500, 4, 3)
    state = make_state(p, rng.uniform(-np.pi, np.pi, (500, 4)))
    obs = {}
    for tracer in ("esdf", "columns"):
        sensor = SENSORS.build("lidar", {"tracer": tracer}, "sensor", world=forest, n_agents=4)
        obs[tracer] = observe(sensor, state)
    sectors = sensor.layout["sectors"]
    err = np.abs(obs["esdf"][..., sectors] - obs["columns"][..., sectors])
    # A ray grazing a trunk within 1 cm may hit for one tracer and miss for the other
    # (see the bracket above); such a ray can be its sector's minimum.
    assert np.median(err) < 0.005 and (err < TOL).mean() > 0.99  # measured: 82 of 12000 off
    other = np.ones(sensor.obs_dim, dtype=bool)
    other[sectors] = False
    np.testing.assert_array_equal(obs["esdf"][..., other], obs["columns"][..., other])


def test_column_tracer_needs_columns(one_column):
    import dataclasses

    mesh_only = dataclasses.replace(one_column, columns=None)
    with pytest.raises(ConfigError, match=r"sensor\.tracer=columns"):
        SENSORS.build("lidar", {"tracer": "columns"}, "sensor", world=mesh_only, n_agents=2)
    auto = SENSORS.build("lidar", {}, "sensor", world=mesh_only, n_agents=2)
    assert auto._columns is None  # auto falls back to the ESDF trace
    with pytest.raises(ConfigError, match=r"sensor\.tracer"):
        SENSORS.build("lidar", {"tracer": "mesh"}, "sensor", world=one_column, n_agents=2)


def test_no_hit_returns_max_range(one_column):
    # From (0, 5) the column at (3, 0) is 5.8 m away: beyond a 4 m range, every ray misses.
    sensor = SENSORS.build(
        "lidar", {**FULL, "max_range": 4.0}, "sensor", world=one_column, n_agents=1
    )
    obs = observe(sensor, make_state([[[0.0, 5.0, 1.5]]], 0.3))
    assert np.all(sensor.scan == 4.0)
    assert np.all(sensor.sector_ranges == 4.0)
    np.testing.assert_array_equal(obs[0, 0, sensor.layout["sectors"]], np.full(6, 4.0))
    # A sector without a return reports the point at max_range along its first ray.
    first = 0.3 + 2 * np.pi * np.arange(0, 60, 10) / 60
    np.testing.assert_allclose(
        sensor.sector_points[0, 0, :, :2],
        4.0 * np.stack([np.cos(first), np.sin(first)], axis=1),
        atol=1e-9,
    )


@pytest.mark.parametrize("full_scan", [True, False])
def test_sectors_are_the_scan_minima(forest, full_scan):
    rng = np.random.default_rng(2)
    p = rng.uniform([-8.0, -8.0, 1.0], [8.0, 8.0, 2.0], size=(200, 3))
    p = p[forest.sdf(p) > 0.3][:48].reshape(12, 4, 3)
    state = make_state(p, rng.uniform(-np.pi, np.pi, (12, 4)))
    sensor = SENSORS.build("lidar", {"full_scan": full_scan}, "sensor", world=forest, n_agents=4)
    obs = observe(sensor, state)
    blocks = sensor.scan.reshape(12, 4, 6, 10)
    np.testing.assert_array_equal(sensor.sector_ranges, blocks.min(axis=-1))
    np.testing.assert_allclose(
        # float32 points: within 1e-6 m at 10 m.
        np.linalg.norm(sensor.sector_points, axis=-1),
        sensor.sector_ranges,
        atol=2e-6,
    )
    np.testing.assert_array_equal(
        obs[..., sensor.layout["sectors"]], sensor.sector_ranges.astype(np.float32)
    )
    # The closest point of sector s lies on the ray that returned it.
    ray = 10 * np.arange(6) + blocks.argmin(axis=-1)
    heading = np.arctan2(state[..., 9], state[..., 6])[..., None] * 2 + 2 * np.pi * ray / 60
    np.testing.assert_allclose(
        sensor.sector_points[..., 0], sensor.sector_ranges * np.cos(heading), atol=2e-6
    )
    np.testing.assert_allclose(
        sensor.sector_points[..., 1], sensor.sector_ranges * np.sin(heading), atol=2e-6
    )
    # Every closest point is an obstacle surface (within the accuracy) or max range.
    hits = sensor.sector_ranges < 10.0
    surface = forest.sdf(
        sensor.sector_points[hits] + np.repeat(state[..., None, :3], 6, axis=2)[hits]
    )
    assert np.all(np.abs(surface) < TOL)
    if not full_scan:  # stopped rays hold lower bounds that never undercut their sector
        assert np.all(blocks >= sensor.sector_ranges[..., None])


def test_full_scan_off_keeps_the_observation(forest):
    rng = np.random.default_rng(3)
    p = rng.uniform([-8.0, -8.0, 1.0], [8.0, 8.0, 2.0], size=(200, 3))
    p = p[forest.sdf(p) > 0.3][:32].reshape(8, 4, 3)
    state = make_state(p, rng.uniform(-np.pi, np.pi, (8, 4)))
    full = SENSORS.build("lidar", FULL, "sensor", world=forest, n_agents=4)
    fast = SENSORS.build("lidar", {"full_scan": False}, "sensor", world=forest, n_agents=4)
    np.testing.assert_array_equal(observe(full, state), observe(fast, state))
    np.testing.assert_array_equal(full.sector_points, fast.sector_points)


def test_layout_components_and_frames(one_column):
    # Two worlds, three agents; agent 1 of world 0 has yawed 90 degrees.
    p = np.array(
        [
            [[0.0, 5.0, 1.0], [1.0, 5.0, 1.5], [0.0, 7.0, 2.0]],
            [[-5.0, -5.0, 1.0], [-5.0, -3.0, 1.0], [-4.0, -5.0, 1.0]],
        ]
    )
    yaw = np.array([[0.0, np.pi / 2, 0.0], [0.0, 0.0, 0.0]])
    v = np.array(
        [
            [[1.0, 2.0, 3.0], [0.5, 0.0, 0.0], [0.0, 0.0, 0.0]],
            [[0.0, -1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
        ]
    )
    state = make_state(p, yaw, v)
    wp = np.broadcast_to([4.0, 5.0, 1.5], (2, 3, 3)).copy()
    informed = np.array([[True, True, True], [True, True, False]])
    sensor = SENSORS.build("lidar", {}, "sensor", world=one_column, n_agents=3)
    assert sensor.obs_dim == 15 + 3 * 2 + 6
    obs = observe(sensor, state, wp, informed)
    assert obs.dtype == np.float32 and obs.shape == (2, 3, 27)
    lay = sensor.layout
    np.testing.assert_array_equal(obs[0, 0, lay["velocity"]], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(obs[0, 0, lay["rotation"]], np.eye(3).reshape(-1), atol=1e-7)
    np.testing.assert_allclose(obs[0, 1, lay["rotation"]], [0, -1, 0, 1, 0, 0, 0, 0, 1], atol=1e-7)
    np.testing.assert_array_equal(obs[0, 0, lay["waypoint"]], [4.0, 0.0, 0.5])
    np.testing.assert_array_equal(obs[1, 2, lay["waypoint"]], [0.0, 0.0, 0.0])  # uninformed
    # Others of world 0 agent 0, nearest first: agent 1 at (1, 0, 0.5), agent 2 at (0, 2, 1).
    np.testing.assert_array_equal(obs[0, 0, lay["neighbours"]], [1.0, 0.0, 0.5, 0.0, 2.0, 1.0])
    # World 1 agent 0: agent 2 at (1, 0, 0) is nearer than agent 1 at (0, 2, 0).
    np.testing.assert_array_equal(obs[1, 0, lay["neighbours"]], [1.0, 0.0, 0.0, 0.0, 2.0, 0.0])
    by_index = SENSORS.build(
        "lidar", {"neighbour_order": "index"}, "sensor", world=one_column, n_agents=3
    )
    obs_i = observe(by_index, state, wp, informed)
    np.testing.assert_array_equal(obs_i[1, 0, lay["neighbours"]], [0.0, 2.0, 0.0, 1.0, 0.0, 0.0])
    assert [c.frame for c in sensor.components] == ["world", "body->world", "world", "world", "-"]


@pytest.mark.parametrize(("n_agents", "n_rays", "n_sectors"), [(1, 60, 6), (4, 60, 6), (7, 36, 4)])
def test_obs_dim_formula(one_column, n_agents, n_rays, n_sectors):
    sensor = SENSORS.build(
        "lidar",
        {"n_rays": n_rays, "n_sectors": n_sectors},
        "sensor",
        world=one_column,
        n_agents=n_agents,
    )
    assert sensor.obs_dim == 15 + 3 * (n_agents - 1) + n_sectors
    state = make_state(
        np.tile([0.0, 5.0, 1.5], (2, n_agents, 1))
        + np.arange(n_agents)[None, :, None] * [0.5, 0.0, 0.0],
        0.0,
    )
    obs = observe(sensor, state)
    assert obs.shape == (2, n_agents, sensor.obs_dim) and obs.dtype == np.float32
    assert sensor.scan.shape == (2, n_agents, n_rays)
    assert sensor.sector_points.shape == (2, n_agents, n_sectors, 3)


def test_point_sectors_give_where_the_return_is(one_column):
    # The column at (3, 0) seen from the origin at yaw 90 degrees falls in sector 4
    # (rays 40-49, body headings 240-294 degrees); its closest return is at (2.8, 0) in
    # the world frame. Sectors without a return read the point 10 m along their first
    # ray: sector 0 starts at the body's x axis, world heading 90 degrees, so (0, 10).
    sensor = SENSORS.build("lidar", {"sector_obs": "point"}, "sensor", world=one_column, n_agents=2)
    assert sensor.obs_dim == 15 + 3 * 1 + 2 * 6 == 30
    assert "sectors" not in sensor.layout
    assert [c.name for c in sensor.components][-1] == "sector_points"
    state = make_state([[[0.0, 0.0, 1.5], [-2.0, 0.0, 1.5]]], np.pi / 2)
    obs = observe(sensor, state)
    xy = obs[0, 0, sensor.layout["sector_points"]].reshape(6, 2)
    np.testing.assert_allclose(xy[4], [2.8, 0.0], atol=TOL)
    np.testing.assert_allclose(xy[0], [0.0, 10.0], atol=1e-5)
    # The points are the sensor's own sector_points, and their norms its sector ranges.
    np.testing.assert_array_equal(
        obs[..., sensor.layout["sector_points"]].reshape(1, 2, 6, 2),
        sensor.sector_points[..., :2],
    )
    np.testing.assert_allclose(np.linalg.norm(xy, axis=-1), sensor.sector_ranges[0, 0], rtol=1e-6)
    # The rest of the observation is the range form's.
    ranged = SENSORS.build("lidar", {}, "sensor", world=one_column, n_agents=2)
    obs_r = observe(ranged, state)
    head = ranged.layout["sectors"].start
    np.testing.assert_array_equal(obs[..., :head], obs_r[..., :head])
    np.testing.assert_array_equal(obs_r[..., ranged.layout["sectors"]], ranged.sector_ranges)
    with pytest.raises(ConfigError, match=r"sensor\.sector_obs='bearing'.*'range', 'point'"):
        SENSORS.build("lidar", {"sector_obs": "bearing"}, "sensor", world=one_column, n_agents=2)


def test_bad_params_name_the_key(one_column):
    with pytest.raises(ConfigError, match=r"sensor\.n_rays=61"):
        SENSORS.build("lidar", {"n_rays": 61}, "sensor", world=one_column, n_agents=4)
    with pytest.raises(ConfigError, match=r"sensor\.max_range"):
        SENSORS.build("lidar", {"max_range": -1.0}, "sensor", world=one_column, n_agents=4)
    with pytest.raises(ConfigError, match=r"sensor\.neighbour_order"):
        SENSORS.build(
            "lidar", {"neighbour_order": "random"}, "sensor", world=one_column, n_agents=4
        )


def test_noise_is_off_by_default_and_reproducible(one_column):
    p = np.array([[[0.0, 0.0, 1.5], [0.0, 1.0, 1.5], [-1.5, -1.5, 1.5]]])  # 1, 2.1, 2.9 m apart
    state = make_state(p, 0.0)
    clean = SENSORS.build("lidar", FULL, "sensor", world=one_column, n_agents=3)
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state
    base = observe(clean, state, rng=rng)
    assert rng.bit_generator.state == before  # no draws when the noise is off
    np.testing.assert_array_equal(observe(clean, state), base)

    noisy = SENSORS.build(
        "lidar",
        {"range_noise_std": 0.05, "neighbour_noise_std": 0.1},
        "sensor",
        world=one_column,
        n_agents=3,
    )
    a = observe(noisy, state, rng=np.random.default_rng(7))
    scan_a = noisy.scan.copy()
    b = observe(noisy, state, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(noisy.scan, scan_a)
    c = observe(noisy, state, rng=np.random.default_rng(8))
    assert not np.array_equal(a, c)
    # Only rays with a return get noise: rays that miss still read max_range.
    misses = clean.scan == 10.0
    assert misses.sum() > 100 and not misses.all()
    np.testing.assert_array_equal(scan_a[misses], 10.0)
    assert np.abs(scan_a[~misses] - clean.scan[~misses]).max() > 0.0
    nb = noisy.layout["neighbours"]
    diff = (a[..., nb] - base[..., nb]).astype(np.float64)
    assert 0.0 < np.abs(diff).max() < 0.6
    # Range noise needs every true range, so it traces every ray even without full_scan.
    assert noisy.params.full_scan is False
    traced = SENSORS.build(
        "lidar",
        {**FULL, "range_noise_std": 0.05, "neighbour_noise_std": 0.1},
        "sensor",
        world=one_column,
        n_agents=3,
    )
    np.testing.assert_array_equal(observe(traced, state, rng=np.random.default_rng(7)), a)
    np.testing.assert_array_equal(traced.scan, scan_a)


def test_config_yaml_lists_every_param_with_its_default():
    import yaml

    from swarmkit.core.config import conf_dir

    cfg = yaml.safe_load((conf_dir() / "sensor" / "lidar.yaml").read_text())
    assert cfg.pop("name") == "lidar"
    assert cfg == vars(Lidar.Params())


@pytest.mark.parametrize("name", SENSORS.names())
def test_every_sensor_fills_its_contract(forest, name):
    """Any registered sensor: layout, dtype, finite values, zeros for uninformed agents."""
    rng = np.random.default_rng(4)
    p = rng.uniform([-8.0, -8.0, 1.0], [8.0, 8.0, 2.0], size=(200, 3))
    p = p[forest.sdf(p) > 0.3][:15].reshape(3, 5, 3)
    state = make_state(p, rng.uniform(-np.pi, np.pi, (3, 5)), rng.normal(size=(3, 5, 3)))
    waypoint = rng.uniform(-5.0, 5.0, (3, 5, 3))
    informed = rng.random((3, 5)) < 0.5
    sensor = SENSORS.build(name, {}, "sensor", world=forest, n_agents=5)
    assert sensor.obs_dim == sum(c.size for c in sensor.components)
    assert all(c.frame in ("world", "body", "body->world", "-") for c in sensor.components)
    obs = observe(sensor, state, waypoint, informed)
    assert obs.shape == (3, 5, sensor.obs_dim) and obs.dtype == np.float32
    assert np.isfinite(obs).all()
    wp = obs[..., sensor.layout["waypoint"]]
    np.testing.assert_array_equal(wp[~informed], 0.0)
    np.testing.assert_allclose(wp[informed], (waypoint - p)[informed], atol=1e-5)
    with pytest.raises(ValueError, match="float32"):
        sensor.observe(state, waypoint, informed, np.zeros((3, 5, sensor.obs_dim)))


@pytest.mark.parametrize("tracer", ["esdf", "columns"])
def test_diverged_positions_do_not_hang_a_ray(one_column, tracer):
    # NaN reads NaN; a position at infinity sees nothing.
    scan = cast_rays(one_column, [[np.nan, 0, 1.5], [0, 0, np.inf]], [0.0, 0.0], tracer=tracer)
    assert np.isnan(scan[0]).all()
    np.testing.assert_array_equal(scan[1], 10.0)


def _turned(points: np.ndarray, angle: float) -> np.ndarray:
    """``points`` (..., 3 or more) turned by ``angle`` about the vertical through the origin."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.array(points, dtype=np.float64)
    out[..., 0] = c * points[..., 0] - s * points[..., 1]
    out[..., 1] = s * points[..., 0] + c * points[..., 1]
    return out


def test_heading_frame_reads_the_world_as_the_body_faces_it(one_column):
    # Agent 0 at the origin faces +y (yaw 90 deg) and flies +y at 1 m/s; its waypoint
    # lies 4 m along +y and agent 1 2 m along -x. In its heading frame (x forward, y
    # left): 1 m/s forward, the waypoint 4 m ahead, agent 1 2 m to the left, (0, 2).
    params = {"frame": "heading", "sector_obs": "point", "neighbour_velocity": True}
    sensor = SENSORS.build("lidar", params, "sensor", world=one_column, n_agents=2)
    state = make_state([[[0.0, 0.0, 1.5], [-2.0, 0.0, 1.5]]], np.pi / 2, [[[0, 1, 0], [0, 0, 0]]])
    wp = np.array([[[0.0, 4.0, 1.5], [0.0, 4.0, 1.5]]])
    obs = observe(sensor, state, wp)
    lay = sensor.layout
    np.testing.assert_allclose(obs[0, 0, lay["velocity"]], [1.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(obs[0, 0, lay["rotation"]], np.eye(3).reshape(-1), atol=1e-6)
    np.testing.assert_allclose(obs[0, 0, lay["waypoint"]], [4.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(obs[0, 0, lay["neighbours"]], [0.0, 2.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(obs[0, 0, lay["neighbour_velocities"]], [-1.0, 0.0, 0.0], atol=1e-6)
    # The column at (3, 0), world frame, is 2.8 m to the agent's right: (0, -2.8).
    xy = obs[0, 0, lay["sector_points"]].reshape(6, 2)
    np.testing.assert_allclose(xy[4], [0.0, -2.8], atol=TOL)
    # The reward's points stay in the world frame.
    np.testing.assert_allclose(sensor.sector_points[0, 0, 4, :2], [2.8, 0.0], atol=TOL)
    assert [c.frame for c in sensor.components] == [
        "heading", "body->heading", "heading", "heading", "heading", "heading",
    ]  # fmt: skip
    with pytest.raises(ConfigError, match=r"sensor\.frame='body': expected one of 'world', 'h"):
        SENSORS.build("lidar", {"frame": "body"}, "sensor", world=one_column, n_agents=2)


def test_heading_frame_is_the_same_however_the_world_is_turned():
    # A swarm of three among four columns, and the same swarm and columns turned 0.7 rad
    # about the vertical: the world-frame observations differ, the heading-frame ones
    # agree to float32 precision.
    columns = np.array([column(2.0, 0.5), column(-1.0, 3.0), column(0.5, -2.5), column(4.0, 4.0)])
    p = np.array([[[0.0, 0.0, 1.5], [1.0, -1.0, 1.4], [-1.5, 0.5, 1.6]]])
    v = np.array([[[0.8, 0.3, 0.1], [0.0, 1.0, 0.0], [-0.5, 0.2, 0.0]]])
    yaw = np.array([[0.2, -1.0, 2.5]])
    wp = np.broadcast_to([3.0, 3.0, 1.5], (1, 3, 3)).copy()
    angle = 0.7
    turned_columns = columns.copy()
    turned_columns[:, :2] = _turned(columns[:, :3], angle)[:, :2]
    worlds = [column_world(columns), column_world(turned_columns)]
    states = [make_state(p, yaw, v), make_state(_turned(p, angle), yaw + angle, _turned(v, angle))]
    wps = [wp, _turned(wp, angle)]
    obs = {}
    for frame in ("world", "heading"):
        for k in range(2):
            params = {"frame": frame, "sector_obs": "point", "neighbour_velocity": True,
                      "n_sectors": 12, "tracer": "columns"}  # fmt: skip
            sensor = SENSORS.build("lidar", params, "sensor", world=worlds[k], n_agents=3)
            obs[frame, k] = observe(sensor, states[k], wps[k])
    assert np.abs(obs["world", 0] - obs["world", 1]).max() > 0.5
    np.testing.assert_allclose(obs["heading", 0], obs["heading", 1], atol=2e-5)
