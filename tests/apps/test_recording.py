"""Rerun flight recordings, read back with Rerun's own reader and checked by `rerun rrd verify`."""

from __future__ import annotations

import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from swarmkit.apps import recording
from swarmkit.apps.recording import (
    RecordingCallback,
    record_flights,
    recording_config,
    view_command,
)
from swarmkit.core.config import compose
from swarmkit.core.env import SwarmVecEnv, make_env, to_plain
from swarmkit.core.episode import BOUNDS, SUCCESS, TIMEOUT
from swarmkit.core.errors import ConfigError
from swarmkit.core.registry import CONTROLLERS
from tests.cli import swarmkit

LIDAR = ["sensor=lidar", "reward.obstacle_avoidance.variant=lidar"]
EMPTY_LINE = ["world=empty", "world.track=line", "reset=start"]


def verify(*paths: Path) -> subprocess.CompletedProcess:
    """``rerun rrd verify`` of the rerun-sdk that wrote the files."""
    return subprocess.run(
        [*recording.viewer_binary(), "rrd", "verify", *map(str, paths)],
        capture_output=True,
        text=True,
        timeout=120,
    )


class Contents:
    """A recording as Rerun's reader sees it: static values and time-stamped rows per entity."""

    def __init__(self, path: Path) -> None:
        from rerun.chunk import RrdReader

        reader = RrdReader(path)
        self.blueprints = reader.blueprints()
        self.static: dict[str, dict] = defaultdict(dict)
        self.rows: dict[str, list[dict]] = defaultdict(list)
        self.timelines: set[str] = set()
        for chunk in reader.store().stream():
            path_ = chunk.entity_path.lstrip("/")
            batch = chunk.to_record_batch()
            data = {
                name: (col.cast("int64") if name == "sim_time" else col).to_pylist()
                for name, col in zip(batch.schema.names, batch.columns)
                if name != "rerun.controls.RowId"
            }  # sim_time in nanoseconds
            if chunk.is_static:
                self.static[path_].update({k: v[0] for k, v in data.items()})
                continue
            self.timelines.update(chunk.timeline_names)
            n = len(next(iter(data.values())))
            self.rows[path_] += [{k: v[i] for k, v in data.items()} for i in range(n)]
        for rows in self.rows.values():
            rows.sort(key=lambda r: r["step"])

    def column(self, entity: str, component: str) -> list:
        return [r[component] for r in self.rows[entity] if r.get(component) is not None]

    def agents(self) -> list[int]:
        prefix = "world/agents/"
        return sorted(
            {int(e[len(prefix) :].split("/")[0]) for e in self.rows if e.startswith(prefix)}
        )

    def events(self) -> list[tuple[int, str]]:
        return [(r["step"], r["TextLog:text"][0]) for r in self.rows["events"]]


def waypoint_act(env: SwarmVecEnv):
    return CONTROLLERS.build("waypoint", {}, "controller", env=env).act


# -- what a file holds ---------------------------------------------------------------


@pytest.fixture(scope="module")
def lidar_file(tmp_path_factory) -> tuple[Path, SwarmVecEnv, list]:
    """Four 40-step LiDAR episodes of three agents, flown by three worlds in two rounds."""
    env = make_env([*EMPTY_LINE, *LIDAR, "env.n_worlds=3", "env.n_agents=3", "env.max_steps=40"])
    path = tmp_path_factory.mktemp("rec") / "lidar.rrd"
    flights = record_flights(env, waypoint_act(env), path, episodes=4)
    return path, env, flights


def test_file_passes_rerun_verify(lidar_file):
    path, _, _ = lidar_file
    out = verify(path)
    assert out.returncode == 0, out.stdout + out.stderr


def test_every_agent_and_step_is_recorded(lidar_file):
    path, env, flights = lidar_file
    assert [f.length for f in flights] == [40] * 4  # 10 m at 1.2 m/s needs more than 0.8 s
    assert all(f.reason == TIMEOUT for f in flights)
    rec = Contents(path)
    assert rec.agents() == [0, 1, 2]
    assert rec.timelines == {"step", "sim_time"}
    assert len(rec.blueprints) == 1
    frames = 4 * 41  # steps 0..40 of each episode, one after another
    for i in range(3):
        body = rec.rows[f"world/agents/{i}/body"]
        assert [r["step"] for r in body] == list(range(frames))
        # sim_time is the step index times dt = 0.02 s
        assert body[-1]["sim_time"] == (frames - 1) * 20_000_000  # ns
        # The first pose is the track's start, the 41st the end of episode 0 (not a reset).
        start = env.track.starts[i]
        np.testing.assert_allclose(body[0]["Transform3D:translation"][0], start, atol=1e-6)
        np.testing.assert_allclose(
            body[40]["Transform3D:translation"][0], flights[0].position[-1, i], atol=1e-6
        )
        assert np.linalg.norm(np.subtract(body[40]["Transform3D:translation"][0], start)) > 0.05
        np.testing.assert_allclose(body[41]["Transform3D:translation"][0], start, atol=1e-6)
        # Rerun's quaternions are x y z w; the env's are w x y z: at the start, yaw 0.
        np.testing.assert_allclose(body[0]["Transform3D:quaternion"][0], [0, 0, 0, 1], atol=1e-6)
        assert len(rec.column(f"world/agents/{i}/trail", "LineStrips3D:strips")) == frames
        assert len(rec.column(f"world/agents/{i}/velocity", "Arrows3D:vectors")) == frames
    # Rewards come from steps 1..40 of each episode: one value per agent.
    total = rec.rows["plots/reward/total"]
    assert len(total) == 4 * 40 and all(len(r["Scalars:scalars"]) == 3 for r in total)
    for term in env.rewards.names:
        assert len(rec.rows[f"plots/reward/{term}"]) == 4 * 40
    for series in ("plots/speed", "plots/min_distance", "plots/order"):
        assert len(rec.rows[series]) == frames
    assert rec.static["plots/speed"]["SeriesLines:names"] == ["agent 0", "agent 1", "agent 2"]


def test_lidar_rays_end_at_the_measured_range(lidar_file):
    path, env, _ = lidar_file
    rec = Contents(path)
    for i in range(3):
        body = rec.rows[f"world/agents/{i}/body"]
        rays = rec.column(f"world/agents/{i}/lidar/rays", "Points3D:positions")
        sectors = rec.column(f"world/agents/{i}/lidar/sectors", "Arrows3D:vectors")
        assert len(rays) == len(sectors) == 4 * 41
        assert all(len(r) == 60 for r in rays) and all(len(s) == 6 for s in sectors)
        # An empty world returns nothing: every ray ends at max_range = 10 m, level.
        for t in (0, 40, 100):
            p = np.asarray(body[t]["Transform3D:translation"][0])
            ends = np.asarray(rays[t])
            np.testing.assert_allclose(np.linalg.norm(ends - p, axis=1), 10.0, atol=1e-3)
            np.testing.assert_allclose(ends[:, 2], p[2], atol=1e-5)
            np.testing.assert_allclose(np.linalg.norm(sectors[t], axis=1), 10.0, atol=1e-3)


def test_static_world_and_waypoint_circles(lidar_file):
    path, env, _ = lidar_file
    rec = Contents(path)
    box = rec.static["world/bounds"]
    lo, hi = env.world.bounds_lo, env.world.bounds_hi
    np.testing.assert_allclose(box["Boxes3D:half_sizes"][0], (hi - lo) / 2, atol=1e-5)
    assert "Mesh3D:vertex_positions" in rec.static["world/floor"]
    assert "world/obstacles" not in rec.static  # the empty world has none
    circle = np.asarray(rec.static["world/waypoints/0"]["LineStrips3D:strips"][0])
    centre, normal = env.wp_position[0, 0], env.wp_normal[0, 0]
    np.testing.assert_allclose(np.linalg.norm(circle - centre, axis=1), 1.5, atol=1e-5)
    np.testing.assert_allclose((circle - centre) @ normal, 0.0, atol=1e-5)
    # Not passed in 40 steps: every episode starts the waypoint open and leaves it so.
    colours = rec.column("world/waypoints/0", "LineStrips3D:colors")
    assert len(colours) == 4 and len({c[0] for c in colours}) == 1


def test_events_mark_episode_starts_and_time_outs(lidar_file):
    path, _, _ = lidar_file
    events = Contents(path).events()
    starts = [s for s, text in events if "starts" in text]
    timeouts = [s for s, text in events if text.startswith("time-out after 40 steps (0.80 s)")]
    assert starts == [0, 41, 82, 123]
    assert timeouts == [40, 81, 122, 163]


def test_collision_shows_the_sphere_and_says_who(tmp_path):
    # Minimum thrust: every agent drops 1.5 m onto the floor (bounds), well within 100 steps.
    # Fixed drag, so both episodes fall alike; the full-state sensor, so there is no scan.
    env = make_env(
        ["world=random_columns", "reset=start", "env.n_worlds=1", "env.n_agents=2"]
        + ["env.max_steps=100", "env.randomize_dynamics=false"]
    )
    drop = np.full((env.num_envs, env.action_space.shape[0]), -1.0)
    drop[:, 1:] = 0.0
    path = tmp_path / "drop.rrd"
    flights = record_flights(env, lambda obs: drop, path, episodes=2)
    assert [f.reason for f in flights] == [BOUNDS, BOUNDS]
    T = flights[0].length
    assert 10 < T < 100
    rec = Contents(path)
    assert "world/agents/0/lidar/rays" not in rec.rows  # the full-state sensor has no scan
    for i in range(2):
        body = rec.rows[f"world/agents/{i}/body"]
        # The agent's sphere touches the floor (z = 0) in the last step.
        assert body[T]["Transform3D:translation"][0][2] < env.params.agent_radius
        sphere = rec.rows[f"world/agents/{i}/body/collision"]
        shown = [r for r in sphere if r.get("Ellipsoids3D:half_sizes")]
        cleared = [r["step"] for r in sphere if r.get("Clear:is_recursive") is not None]
        assert [r["step"] for r in shown] == [T, 2 * T + 1]
        np.testing.assert_allclose(shown[0]["Ellipsoids3D:half_sizes"][0], [0.3] * 3, atol=1e-6)
        assert cleared == [0, T + 1]  # each episode starts without spheres
    at_end = [text for step, text in rec.events() if step == T]
    assert at_end == [
        "left the bounds or touched the floor: agents 0, 1",
        f"episode ends by bounds after {T * 0.02:.2f} s",
    ]


def test_columns_are_drawn_as_cylinders(tmp_path):
    env = make_env(["world=random_columns", "env.n_worlds=1", "env.max_steps=5", "reset=start"])
    path = tmp_path / "columns.rrd"
    record_flights(env, waypoint_act(env), path)
    cyl = Contents(path).static["world/obstacles"]
    cols = env.world.columns
    assert len(cyl["Cylinders3D:radii"]) == len(cols) == 100
    np.testing.assert_allclose(cyl["Cylinders3D:radii"], cols[:, 2], atol=1e-6)
    np.testing.assert_allclose(np.asarray(cyl["Cylinders3D:centers"])[:, :2], cols[:, :2], 1e-5)


PER_WORLD = [*LIDAR, "world=random_columns", "world.layouts=per_world", "world.track=random"]


def _strips(rec: Contents, k: int) -> list[tuple[int, np.ndarray]]:
    """(step, circle) of every time waypoint ``k`` was drawn."""
    return [
        (r["step"], np.asarray(r["LineStrips3D:strips"][0]))
        for r in rec.rows[f"world/waypoints/{k}"]
        if r.get("LineStrips3D:strips")
    ]


def test_every_episode_draws_its_own_worlds_columns_and_waypoints(tmp_path):
    # Two worlds fly one episode each, side by side: 20 to 30 columns of their own and a
    # random track each (seed 1 draws 3 and 2 waypoints).
    env = make_env(
        [*PER_WORLD, "world.n_columns=[20,30]", "env.n_worlds=2", "env.max_steps=25"]
        + ["reset=start"]
    )
    env.seed(1)
    env.reset()
    want = env.scene.snapshot(np.arange(2))  # what the recording's reseeded reset draws
    path = tmp_path / "per_world.rrd"
    flights = record_flights(env, waypoint_act(env), path, episodes=2, seed=1)
    assert verify(path).returncode == 0
    rec = Contents(path)
    second = flights[0].length + 1  # the step at which episode 1 starts on the timeline
    assert "world/obstacles" not in rec.static and "world/waypoints/0" not in rec.static
    cylinders = rec.rows["world/obstacles"]
    assert [r["step"] for r in cylinders] == [0, second]
    drawn = []
    for e, row in enumerate(cylinders):
        n = int(want["n_columns"][e])
        cols = want["columns"][e, :n]
        assert 20 <= n <= 30 and len(row["Cylinders3D:radii"]) == n
        np.testing.assert_allclose(row["Cylinders3D:radii"], cols[:, 2], atol=1e-6)
        centres = np.asarray(row["Cylinders3D:centers"])
        np.testing.assert_allclose(centres[:, :2], cols[:, :2], atol=1e-5)
        # Columns reach 1 m past floor and ceiling: drawn inside the 4 m bounds.
        np.testing.assert_allclose(row["Cylinders3D:lengths"], 4.0, atol=1e-6)
        drawn.append(centres[:, :2])
    assert len(drawn[0]) != len(drawn[1]) or not np.allclose(drawn[0], drawn[1])
    counts = [int(k) for k in want["n_waypoints"]]
    assert counts == [3, 2] and [f.scene["n_waypoints"] for f in flights] == counts
    for e, start in enumerate((0, second)):
        for k in range(counts[e]):
            (circle,) = [c for step, c in _strips(rec, k) if step == start]
            centre, normal = want["wp_position"][e, k], want["wp_normal"][e, k]
            np.testing.assert_allclose(np.linalg.norm(circle - centre, axis=1), 1.5, atol=1e-5)
            np.testing.assert_allclose((circle - centre) @ normal, 0.0, atol=1e-5)
    # Episode 1's track has two waypoints: the third circle of episode 0 is cleared.
    cleared = [r["step"] for r in rec.rows["world/waypoints/2"] if "Clear:is_recursive" in r]
    assert second in cleared
    starts = [text for _, text in rec.events() if "starts" in text]
    for e, text in enumerate(starts):
        assert f"layout seed {want['layout_seed'][e]}," in text
        assert f"track random (seed {want['track_seed'][e]}) ({counts[e]} waypoints)" in text


def test_a_shared_layout_stays_static_under_random_tracks(tmp_path):
    env = make_env(
        [*LIDAR, "world=random_columns", "world.track=random", "env.n_worlds=2"]
        + ["env.max_steps=5", "reset=start"]
    )
    path = tmp_path / "shared.rrd"
    record_flights(env, waypoint_act(env), path, episodes=2, seed=1)
    rec = Contents(path)
    assert len(rec.static["world/obstacles"]["Cylinders3D:radii"]) == 100
    assert "world/obstacles" not in rec.rows
    # The tracks are drawn per episode: waypoint 0 once at each start, steps 0 and 6.
    assert [step for step, _ in _strips(rec, 0)] == [0, 6]


def test_mesh_world_is_drawn_as_its_mesh(tmp_path, mesh_world_overrides):
    env = make_env(
        [*mesh_world_overrides, *LIDAR, "env.n_worlds=1", "env.n_agents=3", "env.max_steps=5"]
        + ["reset=start"]
    )
    path = tmp_path / "mesh.rrd"
    record_flights(env, waypoint_act(env), path)
    mesh = Contents(path).static["world/obstacles"]
    assert len(mesh["Mesh3D:vertex_positions"]) == len(env.world.mesh.vertices)
    assert len(mesh["Mesh3D:triangle_indices"]) == len(env.world.mesh.faces)


# -- the commands --------------------------------------------------------------------


def test_record_command_flies_a_controller_to_success(tmp_path):
    out = tmp_path / "out" / "f.rrd"
    done = swarmkit(
        "record",
        "controller=waypoint",
        "world=empty",
        "world.track=line",
        "sensor=lidar",
        "reward.obstacle_avoidance.variant=lidar",
        f"out={out}",
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert f"wrote {out}: 1 episode(s)" in done.stdout
    # The recording is all it writes: no Hydra folder, no log beside it.
    assert [p.name for p in out.parent.iterdir()] == ["f.rrd"]
    assert not (tmp_path / "runs").exists()
    assert verify(out).returncode == 0
    rec = Contents(out)
    assert rec.agents() == [0, 1, 2, 3]
    events = [text for _, text in rec.events()]
    assert sum("starts" in t for t in events) == 1  # episodes defaults to 1, not eval's 100
    assert sorted(t for t in events if "passed waypoint 0" in t) == [
        f"agent {i} passed waypoint 0 (1 of 1)" for i in range(4)
    ]
    assert events[-1].startswith("success")
    # The waypoint turns green once every agent is through it.
    colours = rec.column("world/waypoints/0", "LineStrips3D:colors")
    green = 40 << 24 | 200 << 16 | 80 << 8 | 255
    assert colours[-1] == [green] and colours[0] != [green]


def test_record_command_needs_a_run_or_a_controller(tmp_path):
    done = swarmkit("record", "world=empty", cwd=tmp_path)
    assert done.returncode == 2
    assert "record needs exactly one of run=<run dir>" in done.stderr
    assert "Traceback" not in done.stderr


# -- viewing -------------------------------------------------------------------------


@pytest.fixture
def viewer_calls(monkeypatch) -> list[tuple[list[str], bool]]:
    """The viewer command lines ``view`` would run; no viewer starts."""
    calls: list[tuple[list[str], bool]] = []
    monkeypatch.setattr(recording, "run_viewer", lambda cmd, web: calls.append((cmd, web)) or 0)
    monkeypatch.setattr(recording, "has_display", lambda: True)
    return calls


def test_view_keeps_the_viewer_on_this_machine(lidar_file, viewer_calls, capsys):
    path = lidar_file[0].resolve()
    binary = recording.viewer_binary()
    assert view_command([str(path)]) == 0
    assert view_command([str(path), "--web"]) == 0
    (native, _), (web, _) = viewer_calls
    # The window's viewer serves gRPC too: both listen on 127.0.0.1 only.
    assert native == [*binary, "--bind", "127.0.0.1", "--port", "9876", str(path)]
    assert web == [
        *binary,
        *["--bind", "127.0.0.1", "--port", "9876"],
        *["--web-viewer", "--web-viewer-port", "9090"],
        str(path),
    ]
    out, err = capsys.readouterr()
    address = "http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy"
    assert out == f"serving lidar.rrd to the web viewer at {address} (Ctrl-C stops)\n"
    assert err == ""


def test_view_bind_exposes_the_viewer_with_a_warning(lidar_file, viewer_calls, capsys):
    path = lidar_file[0].resolve()
    assert view_command([str(path), "--web", "--bind", "10.1.2.3"]) == 0
    ((cmd, web),) = viewer_calls
    assert web and cmd[cmd.index("--bind") + 1] == "10.1.2.3"
    out, err = capsys.readouterr()
    assert "at http://10.1.2.3:9090/?url=rerun%2Bhttp%3A%2F%2F10.1.2.3%3A9876%2Fproxy " in out
    assert err == (
        "warning: --bind 10.1.2.3: the viewer's servers (ports 9876 and, with --web, 9090) "
        "accept connections from other machines; anyone who reaches them sees the "
        "recording and can send data to the viewer\n"
    )
    with pytest.raises(ConfigError, match=r"^view: --bind localhost: expected an IP address"):
        view_command([str(path), "--bind", "localhost"])
    with pytest.raises(ConfigError, match=r"^view: --bind needs an address"):
        view_command([str(path), "--bind"])
    assert len(viewer_calls) == 1


def test_view_refuses_bad_arguments(tmp_path, viewer_calls):
    with pytest.raises(ConfigError, match="does not exist"):
        view_command([str(tmp_path / "missing.rrd")])
    with pytest.raises(ConfigError, match="one .rrd file"):
        view_command([str(tmp_path / "missing.rrd"), "--window"])
    assert viewer_calls == []


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(ports: set[int]) -> set[tuple[str, int]]:
    """(address, port) of every TCP socket listening on one of ``ports``, from /proc."""
    import ipaddress

    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, port = local.split(":")
            if state != "0A" or int(port, 16) not in ports:  # 0A: LISTEN
                continue
            raw = bytes.fromhex(address)
            # /proc prints each 32-bit word of the address in host (little-endian) order.
            raw = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
            found.add((str(ipaddress.ip_address(raw)), int(port, 16)))
    return found


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads Linux's socket tables")
def test_the_web_viewer_listens_on_localhost_only(lidar_file, tmp_path):
    """The real viewer, headless, on free ports: its sockets are bound to 127.0.0.1."""
    import time

    web_port, grpc_port = _free_port(), _free_port()
    cmd = recording.viewer_command(lidar_file[0], web=True, web_port=web_port, grpc_port=grpc_port)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    log = tmp_path / "viewer.log"
    with open(log, "w") as f:
        proc = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env)
    try:
        deadline = time.monotonic() + 60
        while len(_listening({web_port, grpc_port})) < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, log.read_text()
            time.sleep(0.2)
        assert _listening({web_port, grpc_port}) == {
            ("127.0.0.1", web_port),
            ("127.0.0.1", grpc_port),
        }, log.read_text()
    finally:
        proc.kill()
        proc.wait()


def test_view_refuses_what_is_not_a_whole_recording(lidar_file, tmp_path, viewer_calls):
    text = tmp_path / "notes.rrd"
    text.write_text("not a recording")
    with pytest.raises(ConfigError) as exc:
        view_command([str(text)])
    assert str(exc.value) == (
        f"view: {text} is not a Rerun recording (it does not start with b'RRF'); "
        "give a .rrd file `swarmkit record` wrote"
    )
    cut = tmp_path / "cut.rrd"
    data = lidar_file[0].read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ConfigError, match=r"^view: .*cut\.rrd is damaged or cut short: .+"):
        view_command([str(cut)])
    assert viewer_calls == []
    done = swarmkit("view", str(cut))
    assert done.returncode == 2
    assert done.stderr.startswith(f"error: view: {cut} is damaged or cut short: ")
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_view_without_a_display_suggests_web(lidar_file):
    path = lidar_file[0].resolve()
    done = swarmkit("view", str(path), env={"DISPLAY": "", "WAYLAND_DISPLAY": ""})
    assert done.returncode == 2
    assert done.stderr == (
        "error: view: no display to open the viewer's window on (DISPLAY and WAYLAND_DISPLAY "
        f"are unset); serve it to a browser instead: swarmkit view {path} --web\n"
    )


@pytest.mark.skipif(sys.platform in ("darwin", "win32"), reason="X11 displays")
def test_a_display_the_viewer_cannot_reach_is_one_line(lidar_file, monkeypatch, capsys):
    """The viewer itself fails to open its window: winit's error becomes one line."""
    monkeypatch.setenv("DISPLAY", ":97")  # no X server there
    cmd = recording.viewer_command(lidar_file[0], grpc_port=_free_port())
    with pytest.raises(ConfigError) as exc:
        recording.run_viewer(cmd, web=False)
    assert str(exc.value) == (
        "view: no display to open the viewer's window on (Failed to open connection to X "
        "server); serve it to a browser with --web"
    )
    assert "winit" not in capsys.readouterr().err


def test_commands_are_registered():
    from swarmkit.apps.cli import COMMANDS

    assert COMMANDS["record"].target == "swarmkit.apps.recording:record_command"
    assert COMMANDS["view"].target == "swarmkit.apps.recording:view_command"


# -- training ------------------------------------------------------------------------

TINY = [
    "+experiment=quickstart",
    "env.n_worlds=2",
    "env.n_agents=2",
    "env.max_steps=30",
]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny PPO run with the callback attached: 5 updates, a flight every 2."""
    import yaml
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    run_dir = tmp_path_factory.mktemp("run")
    plain = to_plain(compose(TINY))
    env = SwarmVecEnv(plain)
    venv = VecNormalize(env)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=8,
        batch_size=32,
        n_epochs=1,
        seed=0,
        device="cpu",
        policy_kwargs=dict(net_arch=dict(pi=[16, 16], vf=[16, 16])),
    )
    callback = RecordingCallback(SwarmVecEnv(recording_config(plain)), run_dir, every_updates=2)
    normalized = []
    original = venv.normalize_obs

    def spy(obs):
        normalized.append(len(obs))
        return original(obs)

    venv.normalize_obs = spy
    model.learn(total_timesteps=5 * 8 * env.num_envs, callback=callback)
    venv.normalize_obs = original
    # Laid out as `swarmkit train` leaves a run, for `swarmkit record run=...`.
    (run_dir / "final").mkdir()
    model.save(str(run_dir / "final" / "model.zip"))
    venv.save(str(run_dir / "final" / "vecnormalize.pkl"))
    (run_dir / ".hydra").mkdir()
    (run_dir / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(TINY))
    return run_dir, callback, normalized


def test_callback_records_every_n_updates(trained):
    run_dir, callback, normalized = trained
    files = sorted((run_dir / "recordings").glob("flight_*.rrd"))
    # Rollouts end at 32, 64, ..., 160 agent-steps; after 0, 2 and 4 updates a flight.
    # None again at the end of training: the last flight already shows the last policy.
    assert [p.name for p in files] == [f"flight_{n:012d}.rrd" for n in (32, 96, 160)]
    assert callback.written == files
    out = verify(*files)
    assert out.returncode == 0, out.stdout + out.stderr
    assert Contents(files[-1]).agents() == [0, 1]
    # The recording env (one world of two agents) saw the training normalization.
    assert 2 in normalized


def test_record_command_flies_a_trained_run(trained, tmp_path):
    run_dir, _, _ = trained
    out = tmp_path / "run.rrd"
    done = swarmkit(
        "record", f"run={run_dir}", "checkpoint=final", "episodes=2", f"out={out}", cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "2 episode(s)" in done.stdout
    events = [text for _, text in Contents(out).events()]
    assert sum("starts" in t for t in events) == 2


def test_callback_validates_its_frequency(tmp_path):
    env = make_env([*EMPTY_LINE, *LIDAR, "env.n_worlds=1", "env.max_steps=5"])
    with pytest.raises(ConfigError, match="record_every"):
        RecordingCallback(env, tmp_path, every_updates=-1)


def test_success_is_an_event(tmp_path):
    env = make_env([*EMPTY_LINE, *LIDAR, "env.n_worlds=1", "env.n_agents=1"])
    flights = record_flights(env, waypoint_act(env), tmp_path / "one.rrd")
    assert flights[0].reason == SUCCESS
    events = Contents(tmp_path / "one.rrd").events()
    assert events[-1][0] == flights[0].length
    assert events[-1][1].startswith("success: every agent passed every waypoint in")


def test_recorded_flights_trace_every_ray():
    plain = {"env": {"n_worlds": 64}, "sensor": {"name": "lidar", "full_scan": False}}
    cfg = recording_config(plain, n_worlds=2)
    assert cfg["sensor"] == {"name": "lidar", "full_scan": True}
    assert cfg["env"]["n_worlds"] == 2 and cfg["reset"] == {"name": "start"}
    assert plain["sensor"]["full_scan"] is False  # the training config is left alone
    full_state = recording_config({"sensor": {"name": "full_state"}})
    assert full_state["sensor"] == {"name": "full_state"}
