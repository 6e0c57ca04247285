"""Track helpers, the empty world and the contract every registered world keeps."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from swarmkit.core.errors import ConfigError, ParamError
from swarmkit.core.registry import WORLDS
from swarmkit.worlds.base import World
from swarmkit.worlds.esdf import FAR
from swarmkit.worlds.tracks import (
    footprint_distance,
    formation,
    make_track,
    parse_track,
    path_normals,
    place_columns,
    track_footprints,
)


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SWARMKIT_CACHE_DIR", str(tmp_path / "cache"))


def test_formation_rows_centre_out():
    f = formation((0.0, 0.0, 1.5), heading=0.0)
    assert f.shape == (8, 3) and np.all(f[:, 2] == 1.5)
    # 2 rows (x = +-0.75) of 4 (y = +-0.75, +-2.25); the first four are the centre block
    assert sorted(set(np.round(f[:, 0], 6))) == [-0.75, 0.75]
    assert sorted(set(np.round(f[:, 1], 6))) == [-2.25, -0.75, 0.75, 2.25]
    np.testing.assert_allclose(f[:4].mean(axis=0), [0, 0, 1.5], atol=1e-12)
    assert np.all(np.abs(f[:4, 1]) == 0.75) and np.all(f[:2, 0] == 0.75)  # front row first
    turned = formation((0.0, 0.0, 1.5), heading=np.pi / 2)
    np.testing.assert_allclose(turned[:, 0], -f[:, 1], atol=1e-12)  # rows now across y


def test_path_normals_follow_the_path():
    n = path_normals((0, 0, 0), [(10, 0, 0), (10, 10, 0)])
    np.testing.assert_allclose(n[0], [np.sqrt(0.5), np.sqrt(0.5), 0])  # bisector at the turn
    np.testing.assert_allclose(n[1], [0, 1, 0])  # last: the incoming direction
    t = make_track("t", (0, 0, 1), [(3, 4, 1)], 1.5)
    assert t.start_yaw == pytest.approx(np.arctan2(4, 3))
    assert t.length == pytest.approx(5.0)


def test_parse_track_defaults_and_errors():
    t = parse_track(
        "t",
        {
            "waypoints": [
                {"position": [5, 0, 1]},
                {"position": [5, 5, 1], "radius": 2, "normal": [0, 3, 0]},
            ],
            "starts": [[0, 0, 1], [0, 1, 1]],
        },
        1.5,
    )
    assert t.radii.tolist() == [1.5, 2.0]
    np.testing.assert_allclose(t.normals[1], [0, 1, 0])
    assert t.start_yaw == pytest.approx(np.arctan2(-0.5, 5))
    with pytest.raises(ParamError, match=r"tracks\.t\.waypoints\[0\]\.colour"):
        parse_track(
            "t", {"waypoints": [{"position": [1, 0, 0], "colour": 1}], "starts": [[0, 0, 0]]}, 1.5
        )
    with pytest.raises(ParamError, match=r"tracks\.t\.waypoints\[0\]\.normal=\[0, 0, 0\]"):
        parse_track(
            "t",
            {"waypoints": [{"position": [1, 0, 0], "normal": [0, 0, 0]}], "starts": [[0, 0, 0]]},
            1.5,
        )
    with pytest.raises(ParamError, match=r"tracks\.t\.starts\[1\]=\[0, 0\]"):
        parse_track(
            "t", {"waypoints": [{"position": [1, 0, 0]}], "starts": [[0, 0, 0], [0, 0]]}, 1.5
        )
    with pytest.raises(ParamError, match=r"tracks\.t\.waypoints="):
        parse_track("t", {"waypoints": [], "starts": [[0, 0, 0]]}, 1.5)


def test_footprints_of_a_vertical_disk():
    # disk of radius 1.5 at the origin facing +x: its footprint is the segment y in [-1.5, 1.5]
    t = make_track("t", (-5, 0, 1), [(0, 0, 1)], 1.5)
    fp = track_footprints([t])
    d = footprint_distance(
        np.array([[1.0, 0.0], [0.0, 2.5], [0.0, -1.0]]), (fp[0][:1], fp[1][:1], fp[2][:1])
    )
    np.testing.assert_allclose(d, [1.0, 1.0, 0.0])


def test_place_columns_is_seeded_and_refuses_overfull_areas():
    t = make_track("t", (-5, 0, 1), [(5, 0, 1)], 1.5)
    cols = place_columns(
        np.random.default_rng(0), 50, (0, -5), (10, 5), 0.2, (-1, 5), [t], 0.5, min_spacing=0.5
    )
    again = place_columns(
        np.random.default_rng(0), 50, (0, -5), (10, 5), 0.2, (-1, 5), [t], 0.5, min_spacing=0.5
    )
    np.testing.assert_array_equal(cols, again)
    assert np.all(footprint_distance(cols[:, :2], track_footprints([t])) >= 0.7 - 1e-12)
    with pytest.raises(ParamError, match=r"n_columns=500: only \d+ columns fit"):
        place_columns(
            np.random.default_rng(0), 500, (0, 0), (5, 5), 0.2, (-1, 5), [], 0.0, min_spacing=1.0
        )


# -- the empty world -------------------------------------------------------------------


def test_empty_world_has_the_column_tracks_and_no_obstacles():
    e = WORLDS.build("empty", {}, "world", agent_radius=0.3, n_agents=4)
    r = WORLDS.build("random_columns", {}, "world", agent_radius=0.3, n_agents=4)
    assert e.track.name == "line" and len(e.track.waypoints) == 1
    assert e.track.length == pytest.approx(10.0)
    for name in "1234":
        np.testing.assert_array_equal(e.tracks[name].positions, r.tracks[name].positions)
        np.testing.assert_array_equal(e.tracks[name].starts, r.tracks[name].starts)
    pts = np.random.default_rng(0).uniform(e.bounds_lo, e.bounds_hi, (100, 3))
    np.testing.assert_allclose(e.sdf(pts), FAR)
    assert not e.has_primitives and e.columns.shape == (0, 5)
    small = WORLDS.build(
        "empty",
        {"bounds_lo": [-5, -5, 0], "bounds_hi": [10, 5, 3]},
        "world",
        agent_radius=0.3,
        n_agents=8,
    )
    assert small.bounds_hi.tolist() == [10, 5, 3]
    with pytest.raises(ConfigError, match=r"world\.bounds_hi"):
        WORLDS.build("empty", {"bounds_hi": [1, 1, -1]}, "world", agent_radius=0.3, n_agents=4)
    with pytest.raises(ConfigError, match=r"waypoint 0 of track '1' .* outside the bounds"):
        WORLDS.build(
            "empty", {"track": "1", "bounds_hi": [10, 5, 3]}, "world", agent_radius=0.3, n_agents=4
        )


# -- every registered world --------------------------------------------------------------


@pytest.fixture
def world_params(tmp_path):
    box = trimesh.creation.box((1, 1, 2))
    box.apply_translation((3, 0, 1))
    path = tmp_path / "box.obj"
    box.export(path)
    track = {"waypoints": [{"position": [5, 0, 1]}], "starts": [[0.5, -1, 1], [0.5, 1, 1]]}
    return {
        "mesh": {"path": str(path), "padding": 3.0, "tracks": {"a": track}},
        "mesh_bank": {
            "paths": [str(path)], "padding": 3.0, "track": "own", "tracks": {"box": track},
        },  # fmt: skip
    }


@pytest.mark.parametrize("name", WORLDS.names())
def test_world_contract(name, world_params):
    w = WORLDS.build(name, world_params.get(name, {}), "world", agent_radius=0.3, n_agents=2)
    assert isinstance(w, World) and w.name == name
    assert np.all(w.bounds_hi > w.bounds_lo)
    assert np.all(w.esdf.origin <= w.bounds_lo + 1e-9) and np.all(
        w.esdf.upper >= w.bounds_hi - 1e-9
    )
    if name == "mesh_bank":  # its named tracks are its maps', one per file
        assert w.tracks == {} and [t.name for t in w.map_tracks] == ["box"]
        assert w.track is w.map_tracks[0]
    else:
        assert w.track is w.tracks[w.track.name]
    for t in w.tracks.values():
        w.validate_track(t, 0.3, 2, "world.track")
    if w.columns is not None and len(w.columns):
        assert w.columns.shape[1] == 5
        assert np.all(w.columns[:, 3] < w.bounds_lo[2]) and np.all(w.columns[:, 4] > w.bounds_hi[2])


@pytest.mark.parametrize("name", WORLDS.names())
def test_config_file_lists_every_param_with_its_default(name):
    import dataclasses
    from pathlib import Path

    from omegaconf import OmegaConf

    path = Path(__file__).resolve().parents[2] / "conf" / "world" / f"{name}.yaml"
    cfg = OmegaConf.to_container(OmegaConf.load(path))
    assert cfg.pop("name") == name
    params = WORLDS.get(name).Params
    fields = {f.name: f for f in dataclasses.fields(params)}
    assert list(cfg) == list(fields)
    for key, value in cfg.items():
        f = fields[key]
        default = f.default_factory() if f.default is dataclasses.MISSING else f.default
        assert (list(default) if isinstance(default, tuple) else default) == value, key
    comments = [ln for ln in path.read_text().splitlines() if ln and not ln.startswith("#")]
    assert all("#" in ln for ln in comments[1:]), "every field has a comment"
