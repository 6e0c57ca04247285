"""Accuracy and speed of the LiDAR's ESDF trace in a column world, against exact hits.

``NUMBA_NUM_THREADS=1 python benchmarks/lidar_trace.py --seed 41 --poses 1000`` casts 60
rays from random poses at least an agent radius from every column of
``random_columns`` (seed ``--seed``) through the ESDF and compares them with exact
ray-circle intersections: how far each hit lies from the nearest column surface, and
whether its range lies between those of columns 1 cm thicker and thinner. Hits in gaps
narrower than one grid cell between two columns are counted apart (the grid cannot
resolve them). It then times full and sector-limited scans of ``--agents`` agents (CPU
time of this process, best and median of ``--repeats``). ``--baseline FILE`` times
another version of ``swarmkit/sensors/lidar.py`` in the same process, interleaved, e.g.
``git show <rev>:swarmkit/sensors/lidar.py > /tmp/lidar_before.py``.
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import sys
import time
from types import ModuleType

import numpy as np

RAYS = 60
MAX_RANGE = 10.0  # m
CELL = 0.1  # m, the world's ESDF spacing: gaps narrower than this are counted apart


def exact_ranges(columns: np.ndarray, p: np.ndarray, headings: np.ndarray, dr: float = 0.0):
    """First hit (n, RAYS) of 2D rays from ``p`` (n, 3) with circles of radius r + dr, m."""
    out = np.full(headings.shape, MAX_RANGE)
    dx, dy = np.cos(headings), np.sin(headings)
    for cx, cy, r, _, _ in columns:
        ox, oy = p[:, 0, None] - cx, p[:, 1, None] - cy
        b = ox * dx + oy * dy
        disc = b * b - (ox * ox + oy * oy - (r + dr) ** 2)
        t = -b - np.sqrt(np.maximum(disc, 0.0))
        out = np.where((disc >= 0) & (t >= 0), np.minimum(out, t), out)
    return out


def two_nearest(columns: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances from ``points`` (..., 2) to the nearest and second-nearest column surface."""
    d = np.linalg.norm(points[..., None, :] - columns[:, :2], axis=-1) - columns[:, 2]
    d.partition(1, axis=-1)
    return d[..., 0], d[..., 1]


def accuracy(world, seed: int, poses: int) -> None:
    from swarmkit.sensors.lidar import cast_rays

    rng = np.random.default_rng(5)
    p = rng.uniform(world.bounds_lo + [0, 0, 0.5], world.bounds_hi - [0, 0, 0.5], (8 * poses, 3))
    p = p[world.sdf(p) > 0.3][:poses]
    yaw = rng.uniform(-np.pi, np.pi, len(p))
    heads = yaw[:, None] + 2 * np.pi * np.arange(RAYS) / RAYS
    got = cast_rays(world, p, yaw, RAYS, MAX_RANGE, tracer="esdf")
    cols = world.columns
    want = exact_ranges(cols, p, heads)
    thick = exact_ranges(cols, p, heads, 0.01)
    thin = exact_ranges(cols, p, heads, -0.01)
    ray = np.stack([np.cos(heads), np.sin(heads)], axis=-1)
    surface, second = two_nearest(cols, p[:, None, :2] + got[..., None] * ray)
    hit = got < MAX_RANGE
    exact_gap = np.add(*two_nearest(cols, p[:, None, :2] + want[..., None] * ray))
    gap = (hit & (surface + second < CELL)) | ((want < MAX_RANGE) & (exact_gap < CELL))
    out = (got < thick - 1e-9) | (got > thin + 1e-9)
    far = np.abs(surface)
    print(
        f"random_columns seed {seed}: {len(p)} poses, {got.size} rays, {hit.sum()} hits\n"
        f"  outside gaps: farthest hit {far[hit & ~gap].max() * 100:.2f} cm from a column, "
        f"{(hit & ~gap & (far > 0.01)).sum()} hits beyond 1 cm, "
        f"{(out & ~gap).sum()} ranges outside the +-1 cm bracket\n"
        f"  at gaps under {CELL:g} m: {gap.sum()} rays ({gap.mean():.2%}), farthest hit "
        f"{far[hit & gap].max() * 100:.2f} cm, {(out & gap).sum()} outside the bracket"
    )


def load(path: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location("lidar_baseline", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["lidar_baseline"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def speed(world, agents: int, repeats: int, baseline: str | None) -> None:
    import swarmkit.sensors.lidar as current

    versions = {"this": current}
    if baseline:
        versions = {"baseline": load(baseline), **versions}
    rng = np.random.default_rng(7)
    p = rng.uniform(world.bounds_lo + 0.3, world.bounds_hi - 0.3, (8 * agents, 3))
    p = p[world.sdf(p) > 0.3][:agents].reshape(agents // 4, 4, 3)
    state = np.zeros((agents // 4, 4, 13))
    state[..., :3] = p
    yaw = rng.uniform(-np.pi, np.pi, p.shape[:2])
    state[..., 6], state[..., 9] = np.cos(yaw / 2), np.sin(yaw / 2)
    cos_k, sin_k = current._ray_table(RAYS)
    scan = np.zeros((*p.shape[:2], RAYS))
    d = current.Lidar.Params()

    # Versions from before per-world layouts take no `layout` argument (the ESDF trace
    # ignores it: one field for every world).
    takes_layout = {
        m: "layout" in inspect.signature(m._scan_rays).parameters for m in versions.values()
    }

    def scan_once(module: ModuleType, full: bool) -> None:
        layout = (None,) if takes_layout[module] else ()
        module._scan_rays(
            world, None, *layout, state, cos_k, sin_k, d.n_sectors, MAX_RANGE, d.surface_offset,
            d.hit_epsilon, d.max_steps, full, scan,
        )  # fmt: skip

    for module in versions.values():
        for full in (False, True):
            scan_once(module, full)  # compile or load the kernels
    times: dict[tuple[str, bool], list[float]] = {(n, f): [] for n in versions for f in (0, 1)}
    for _ in range(repeats):
        for name, module in versions.items():
            for full in (False, True):
                n, t0 = 0, time.process_time()
                while time.process_time() - t0 < 0.15:
                    scan_once(module, full)
                    n += 1
                times[(name, full)].append((time.process_time() - t0) / n)
    for full in (False, True):
        row = []
        for name in versions:
            t = np.array(times[(name, full)]) * 1e3
            row.append(f"{name} best {t.min():.2f} ms, median {np.median(t):.2f} ms")
        if baseline:
            ratio = np.array(times[("this", full)]) / np.array(times[("baseline", full)])
            row.append(f"paired ratio median {np.median(ratio):.3f}")
        kind = "full scan" if full else "sector-limited scan"
        print(f"{kind} of {agents} agents x {RAYS} rays: " + "; ".join(row))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=41, help="random_columns world.seed")
    parser.add_argument("--poses", type=int, default=1000, help="random poses for accuracy")
    parser.add_argument("--agents", type=int, default=1024, help="agents per timed scan")
    parser.add_argument("--repeats", type=int, default=30, help="timed repeats")
    parser.add_argument("--baseline", help="another lidar.py to time beside this one")
    args = parser.parse_args()

    from swarmkit.core.registry import WORLDS

    world = WORLDS.build("random_columns", {"seed": args.seed}, "world", n_agents=4)
    accuracy(world, args.seed, args.poses)
    speed(world, args.agents, args.repeats, args.baseline)


if __name__ == "__main__":
    main()
