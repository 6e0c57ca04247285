"""Track helpers shared by the world plugins: start formations, waypoint normals, tracks
read from a config, and column placement that keeps every track clear.

Waypoints are oriented circles (thesis section 3.2, eq. 3.3): the normal of each one is
the direction of flight through it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from swarmkit.core.errors import ParamError
from swarmkit.core.world import Track, Waypoint

N_STARTS = 8  # start positions per shipped track: the most agents a track takes
RANDOM = "random"  # the track name that draws a random track per world and episode
START_SPACING = 1.5  # m, between neighbouring start positions
PER_ROW = 4  # start positions side by side in one row of the formation


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else np.zeros_like(v)


def heading_to(start: np.ndarray, target: np.ndarray) -> float:
    """Yaw (rad) of the horizontal direction from ``start`` to ``target``."""
    d = np.asarray(target, dtype=np.float64) - np.asarray(start, dtype=np.float64)
    return float(np.arctan2(d[1], d[0])) if np.hypot(d[0], d[1]) > 1e-12 else 0.0


def formation(
    centre: Sequence[float],
    heading: float,
    n: int = N_STARTS,
    spacing: float = START_SPACING,
    per_row: int = PER_ROW,
) -> np.ndarray:
    """Start positions (n, 3) in rows across ``heading`` (rad), centred on ``centre``.

    The slots are ordered from the centre out, front row first: the first four form a
    2 x 2 block around ``centre``, so four agents start with the same centroid as
    eight (the centroid that :attr:`Track.length` measures from).
    """
    c = np.asarray(centre, dtype=np.float64).reshape(3)
    rows = max(1, int(np.ceil(n / per_row)))
    lateral = (np.arange(per_row) - 0.5 * (per_row - 1)) * spacing
    depth = (0.5 * (rows - 1) - np.arange(rows)) * spacing  # front row (+) first
    slots = [(d, l) for d in depth for l in lateral]
    slots.sort(key=lambda s: (round(abs(s[1]), 6), round(abs(s[0]), 6), -s[0], -s[1]))
    fwd = np.array([np.cos(heading), np.sin(heading), 0.0])
    left = np.array([-np.sin(heading), np.cos(heading), 0.0])
    return np.array([c + d * fwd + l * left for d, l in slots[:n]])


def path_normals(start: Sequence[float], positions: np.ndarray) -> np.ndarray:
    """Unit normals (k, 3) along the path: the bisector of the incoming and outgoing
    directions at each waypoint, the incoming direction at the last."""
    pts = np.vstack(
        [
            np.asarray(start, dtype=np.float64).reshape(1, 3),
            np.asarray(positions, dtype=np.float64).reshape(-1, 3),
        ]
    )
    out = np.empty((len(pts) - 1, 3))
    for k in range(1, len(pts)):
        inc = _unit(pts[k] - pts[k - 1])
        nxt = _unit(pts[k + 1] - pts[k]) if k + 1 < len(pts) else inc
        n = _unit(inc + nxt)
        out[k - 1] = n if n.any() else inc
        if not out[k - 1].any():  # a waypoint on top of the previous point
            out[k - 1] = [1.0, 0.0, 0.0]
    return out


def make_track(
    name: str,
    start_centre: Sequence[float],
    positions: Sequence[Sequence[float]],
    radius: float,
    *,
    formation_heading: float | None = None,
    n_starts: int = N_STARTS,
    spacing: float = START_SPACING,
) -> Track:
    """A track through ``positions`` from a formation around ``start_centre``, with
    waypoint normals along the path.

    The agents face the first waypoint; the formation's rows run across
    ``formation_heading`` (rad; default: that same direction).
    """
    c = np.asarray(start_centre, dtype=np.float64).reshape(3)
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    yaw = heading_to(c, pos[0])
    rows = yaw if formation_heading is None else float(formation_heading)
    normals = path_normals(c, pos)
    wps = [Waypoint(p.copy(), n, float(radius)) for p, n in zip(pos, normals)]
    return Track(name, wps, formation(c, rows, n_starts, spacing), start_yaw=yaw)


def straight_track(
    name: str,
    start_centre: Sequence[float],
    heading: float,
    length: float,
    n_waypoints: int,
    radius: float,
) -> Track:
    """``n_waypoints`` equally spaced waypoints on a straight line of ``length`` (m) from
    ``start_centre`` at ``heading`` (rad); the last one is the goal."""
    c = np.asarray(start_centre, dtype=np.float64).reshape(3)
    d = np.array([np.cos(heading), np.sin(heading), 0.0])
    steps = length * np.arange(1, n_waypoints + 1) / n_waypoints
    return make_track(name, c, c[None] + steps[:, None] * d[None], radius)


# -- tracks from a config ----------------------------------------------------------------


def _vector(value: Any, field: str, size: int = 3) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        v = None
    if v is None or v.shape != (size,) or not np.all(np.isfinite(v)):
        raise ParamError(field, value, f"a list of {size} finite numbers (m)")
    return v


def parse_track(name: str, spec: Any, default_radius: float, where: str = "tracks") -> Track:
    """A :class:`Track` from a config mapping.

    ``{waypoints: [{position: [x, y, z], radius: m, normal: [nx, ny, nz]}, ...],
    starts: [[x, y, z], ...]}``; instead of ``starts``, ``start_centre: [x, y, z]`` puts
    the standard formation there, facing the first waypoint. ``radius`` defaults to
    ``default_radius``, ``normal`` to the path direction, ``start_yaw`` (rad) to the
    heading towards the first waypoint. Errors name ``<where>.<name>.<key>``.
    """
    at = f"{where}.{name}"
    if not isinstance(spec, Mapping):
        raise ParamError(at, spec, "a mapping with waypoints and starts (or start_centre)")
    unknown = sorted(set(spec) - {"waypoints", "starts", "start_centre", "start_yaw"})
    if unknown:
        raise ParamError(
            f"{at}.{unknown[0]}",
            spec[unknown[0]],
            "unknown key; allowed: waypoints, starts, start_centre, start_yaw",
        )
    raw = spec.get("waypoints")
    if not isinstance(raw, Sequence) or isinstance(raw, str) or len(raw) == 0:
        raise ParamError(f"{at}.waypoints", raw, "a non-empty list of {position, radius, normal}")
    positions, radii, normals = [], [], []
    for k, w in enumerate(raw):
        wat = f"{at}.waypoints[{k}]"
        if not isinstance(w, Mapping) or "position" not in w:
            raise ParamError(wat, w, "a mapping with position: [x, y, z] (m)")
        bad = sorted(set(w) - {"position", "radius", "normal"})
        if bad:
            raise ParamError(
                f"{wat}.{bad[0]}", w[bad[0]], "unknown key; allowed: position, radius, normal"
            )
        positions.append(_vector(w["position"], f"{wat}.position"))
        r = w.get("radius", default_radius)
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not r > 0:
            raise ParamError(f"{wat}.radius", r, "a number > 0 (m)")
        radii.append(float(r))
        n = w.get("normal")
        if n is not None:
            n = _vector(n, f"{wat}.normal")
            if np.linalg.norm(n) < 1e-9:
                raise ParamError(f"{wat}.normal", w["normal"], "a non-zero direction")
            n = n / np.linalg.norm(n)
        normals.append(n)
    pos = np.array(positions)
    if "starts" in spec and "start_centre" in spec:
        raise ParamError(f"{at}.starts", spec["starts"], "give starts or start_centre, not both")
    if "starts" in spec:
        s = spec["starts"]
        if not isinstance(s, Sequence) or isinstance(s, str) or len(s) == 0:
            raise ParamError(f"{at}.starts", s, "a non-empty list of [x, y, z] (m)")
        starts = np.array([_vector(p, f"{at}.starts[{i}]") for i, p in enumerate(s)])
    elif "start_centre" in spec:
        c = _vector(spec["start_centre"], f"{at}.start_centre")
        starts = formation(c, heading_to(c, pos[0]))
    else:
        raise ParamError(at, dict(spec), "needs starts: [[x, y, z], ...] or start_centre")
    centre = starts.mean(axis=0)
    yaw = spec.get("start_yaw", heading_to(centre, pos[0]))
    if isinstance(yaw, bool) or not isinstance(yaw, (int, float)) or not np.isfinite(yaw):
        raise ParamError(f"{at}.start_yaw", yaw, "a number (rad)")
    auto = path_normals(centre, pos)
    wps = [
        Waypoint(p, n if n is not None else auto[k], r)
        for k, (p, n, r) in enumerate(zip(pos, normals, radii))
    ]
    return Track(str(name), wps, starts, start_yaw=float(yaw))


def parse_tracks(
    spec: Mapping[str, Any], default_radius: float, where: str = "tracks"
) -> dict[str, Track]:
    """Named tracks ``{name: {...}}`` from a config mapping, see :func:`parse_track`."""
    if not isinstance(spec, Mapping):
        raise ParamError(where, spec, "a mapping of track name -> {waypoints, starts}")
    return {str(n): parse_track(str(n), s, default_radius, where) for n, s in spec.items()}


def check_track_choice(
    track: str, shipped: Sequence[str], extra: Mapping[str, Any], radius: float
) -> None:
    """Validate the config's extra tracks and that ``track`` names a shipped or extra one."""
    parse_tracks(extra, radius)
    names = [*shipped, *map(str, extra)]
    if track != RANDOM and track not in names:
        raise ParamError(
            "track", track, "one of " + ", ".join(repr(n) for n in [*names, RANDOM])
        )


def check_column_world(p: Any, shipped: Sequence[str]) -> None:
    """The checks shared by worlds of vertical columns in an area (columns, trees).

    ``p`` has ``area``, ``margin``, ``height``, ``flight_height``, ``waypoint_radius``,
    ``clearance``, ``esdf_spacing``, ``track`` and ``tracks``.
    """
    if not (len(p.area) == 2 and min(p.area) > 0):
        raise ParamError("area", p.area, "two sizes > 0 m (x, y)")
    if not p.margin > 0:
        raise ParamError("margin", p.margin, "must be > 0 m")
    if not 0 < p.flight_height < p.height:
        raise ParamError(
            "flight_height",
            p.flight_height,
            f"must be between the floor (0 m) and the ceiling ({p.height} m)",
        )
    if not p.waypoint_radius > 0:
        raise ParamError("waypoint_radius", p.waypoint_radius, "must be > 0 m")
    if not p.clearance >= 0:
        raise ParamError("clearance", p.clearance, "must be >= 0 m")
    if not 0 < p.esdf_spacing <= 1.0:
        raise ParamError("esdf_spacing", p.esdf_spacing, "must be in (0, 1] m")
    check_track_choice(p.track, shipped, p.tracks, p.waypoint_radius)


def select_track(
    tracks: Mapping[str, Track], name: str, field: str = "track"
) -> Track | None:
    """The track called ``name``, None for random tracks (``random``), or a ParamError
    listing the available ones."""
    if name == RANDOM:
        return None
    if name not in tracks:
        raise ParamError(field, name, "one of " + ", ".join(repr(t) for t in [*tracks, RANDOM]))
    return tracks[name]


# -- keeping tracks clear of columns ----------------------------------------------------


def track_footprints(tracks: Sequence[Track]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Horizontal footprints of every waypoint disk and start: segments ``a``-``b`` (m, 2)
    grown by ``extra`` (m,).

    A disk of radius R with unit normal n projects onto the floor as an ellipse with
    semi-axes R (across n) and R |n_z|; it lies inside the segment of half-length R
    across n grown by R |n_z|, exactly when the normal is horizontal.
    """
    a, b, extra = [], [], []
    for t in tracks:
        for w in t.waypoints:
            c = np.asarray(w.position[:2], dtype=np.float64)
            n = np.asarray(w.normal, dtype=np.float64)
            nh = float(np.hypot(n[0], n[1]))
            if nh < 1e-9:
                a.append(c), b.append(c), extra.append(w.radius)
                continue
            across = np.array([-n[1], n[0]]) / nh
            a.append(c - w.radius * across), b.append(c + w.radius * across)
            extra.append(w.radius * abs(n[2]))
        for s in t.starts:
            a.append(s[:2]), b.append(s[:2]), extra.append(0.0)
    if not a:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
    return np.array(a), np.array(b), np.array(extra)


def footprint_distance(
    xy: np.ndarray, footprints: tuple[np.ndarray, np.ndarray, np.ndarray]
) -> np.ndarray:
    """Horizontal distance (n,) m from points ``xy`` (n, 2) to the nearest footprint."""
    a, b, extra = footprints
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(a) == 0:
        return np.full(len(p), np.inf)
    ab = b - a
    L2 = np.maximum((ab**2).sum(axis=1), 1e-18)
    ap = p[:, None, :] - a[None, :, :]
    u = np.clip((ap * ab[None]).sum(axis=2) / L2[None], 0.0, 1.0)
    d = np.linalg.norm(ap - u[:, :, None] * ab[None], axis=2) - extra[None]
    return d.min(axis=1)


def place_columns(
    rng: np.random.Generator,
    n: int,
    area_lo: Sequence[float],
    area_hi: Sequence[float],
    radius: float,
    z_range: tuple[float, float],
    keep_clear: Sequence[Track],
    clearance: float,
    min_spacing: float = 0.0,
    field: str = "n_columns",
) -> np.ndarray:
    """``n`` vertical columns (n, 5) uniform in the area, by rejection sampling.

    A candidate is rejected when its surface comes within ``clearance`` of the
    horizontal footprint of any waypoint disk or start of ``keep_clear``, or its axis
    within ``min_spacing`` of a column already placed. Candidates are drawn in fixed
    batches from ``rng``, so a seed gives the same columns on every machine.
    """
    lo = np.asarray(area_lo, dtype=np.float64)
    hi = np.asarray(area_hi, dtype=np.float64)
    fps = track_footprints(keep_clear)
    xy = np.empty((max(n, 0), 2))
    k, drawn, budget, batch = 0, 0, 200 * max(n, 1) + 10_000, 256
    while k < n and drawn < budget:
        cand = rng.uniform(lo, hi, size=(batch, 2))
        drawn += batch
        cand = cand[footprint_distance(cand, fps) - radius >= clearance]
        for c in cand:
            if k >= n:
                break
            if min_spacing > 0.0 and k > 0:
                if np.min(((xy[:k] - c) ** 2).sum(axis=1)) < min_spacing**2:
                    continue
            xy[k] = c
            k += 1
    if k < n:
        raise ParamError(
            field,
            n,
            f"only {k} columns fit in the area with "
            f"clearance {clearance} m around the tracks and spacing "
            f"{min_spacing} m; lower the count, clearance or spacing",
        )
    out = np.empty((n, 5))
    out[:, 0:2] = xy
    out[:, 2] = radius
    out[:, 3] = z_range[0]
    out[:, 4] = z_range[1]
    return out


# -- the random-columns tracks (thesis section 5.1, Table 5.2) ---------------------------

COLUMN_START = (-1.5, 0.0)  # m, xy of the start centroid, just before the column area
# Waypoint xy per track; the polyline from the start centroid through them has the
# length of Table 5.2 (to 1 mm): 19.47, 13.06, 20.94 and 22.51 m.
COLUMN_TRACKS: dict[str, tuple[tuple[float, float], ...]] = {
    "1": ((17.97, 0.0),),
    "2": ((5.0, 3.0), (9.339, -1.0)),
    "3": ((9.0, -4.0), (16.627, 2.0)),
    "4": ((5.0, 3.0), (11.0, -3.0), (16.58, 1.0)),
}
TABLE_5_2_LENGTHS = {"1": 19.47, "2": 13.06, "3": 20.94, "4": 22.51}  # m


def column_tracks(flight_height: float, radius: float) -> dict[str, Track]:
    """The four tracks of Table 5.2, every start and waypoint at ``flight_height`` (m).

    The formation lines up along the edge of the column area (rows across +x), so it
    stays in the border before the area whichever way the first waypoint lies.
    """
    start = (*COLUMN_START, flight_height)
    return {
        name: make_track(
            name, start, [(x, y, flight_height) for x, y in xy], radius, formation_heading=0.0
        )
        for name, xy in COLUMN_TRACKS.items()
    }
