"""Building and caching ESDFs (thesis section 4.1.1): from closed meshes and from columns.

A mesh ESDF is exact (point-to-triangle distance) in a narrow band of a few cells around
the surface and propagated outwards by a Euclidean feature transform elsewhere; the sign
comes from ray tests. Every field is cached on disk under a hash of its inputs.
"""

from __future__ import annotations

import hashlib
import logging
import os
import time
from collections.abc import Callable
from pathlib import Path

import numba as nb
import numpy as np
import trimesh
from scipy import ndimage

from swarmkit.core.errors import ConfigError
from swarmkit.core.files import atomic_path
from swarmkit.core.world import Esdf

log = logging.getLogger(__name__)

FORMAT_VERSION = 1  # bump when the meaning or layout of cached fields changes
FAR = 100.0  # m, the ESDF value of a world without obstacles
MESH_EXTENSIONS = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
DEFAULT_BAND = 3  # cells of exact distance on each side of the surface
_REFINE_PASSES = 2  # neighbour passes after the feature transform

# Ray origins are moved off the grid lines by these fractions of a cell so that rays
# do not run exactly through the edges and vertices of grid-aligned meshes; every
# retry uses the next offset.
_JITTER = np.array(
    [[1.37e-4, 2.71e-4], [-3.14e-4, 1.61e-4], [2.23e-4, -4.47e-4], [-1.73e-4, -2.65e-4]]
)


# -- grid and cache --------------------------------------------------------------------


def grid_shape(lo: np.ndarray, hi: np.ndarray, spacing: float) -> tuple[int, int, int]:
    """Nodes per axis of a grid from ``lo`` with ``spacing`` that reaches at least ``hi``."""
    ext = np.asarray(hi, dtype=np.float64) - np.asarray(lo, dtype=np.float64)
    n = np.maximum(np.ceil(ext / spacing - 1e-9).astype(np.int64) + 1, 2)
    return int(n[0]), int(n[1]), int(n[2])


def cache_dir() -> Path:
    """``$SWARMKIT_CACHE_DIR`` or ``~/.cache/swarmkit``."""
    env = os.environ.get("SWARMKIT_CACHE_DIR")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "swarmkit"


def _key(kind: str, *parts: bytes | str | float | int | tuple) -> str:
    h = hashlib.sha256()
    h.update(f"swarmkit-esdf/{FORMAT_VERSION}/{kind}".encode())
    for part in parts:
        h.update(b"\0")
        h.update(part if isinstance(part, bytes) else repr(part).encode())
    return h.hexdigest()


def _grid_parts(origin: np.ndarray, spacing: float, shape: tuple[int, int, int]) -> tuple:
    return (np.asarray(origin, dtype=np.float64).tobytes(), float(spacing), tuple(shape))


def mesh_cache_key(
    mesh: trimesh.Trimesh,
    origin: np.ndarray,
    spacing: float,
    shape: tuple[int, int, int],
    band: int = DEFAULT_BAND,
) -> str:
    """sha256 of the mesh's vertices and faces, the grid and the format version."""
    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes()
    f = np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes()
    return _key("mesh", v, f, *_grid_parts(origin, spacing, shape), int(band))


def column_cache_key(
    columns: np.ndarray, origin: np.ndarray, spacing: float, shape: tuple[int, int, int]
) -> str:
    """sha256 of the column table, the grid and the format version."""
    c = np.ascontiguousarray(columns, dtype=np.float64).reshape(-1, 5).tobytes()
    return _key("columns", c, *_grid_parts(origin, spacing, shape))


def cache_path(key: str) -> Path:
    return cache_dir() / "esdf" / f"{key}.npz"


def _load(path: Path, shape: tuple[int, int, int]) -> Esdf | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            if int(z["version"]) != FORMAT_VERSION or tuple(z["values"].shape) != shape:
                return None
            return Esdf(z["origin"], float(z["spacing"]), z["values"])
    except Exception as exc:  # a truncated or foreign file: rebuild it
        log.warning("unreadable ESDF cache file %s (%s): building it again", path, exc)
        return None


def _save(path: Path, esdf: Esdf) -> None:
    # Written to a temporary file in the same folder and renamed, so that a reader
    # (another worker building the same world) never sees a partial file.
    try:
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            np.savez(
                f,
                version=FORMAT_VERSION,
                origin=esdf.origin,
                spacing=esdf.spacing,
                values=esdf.values,
            )
    except OSError as exc:
        log.warning("could not write ESDF cache file %s (%s); continuing without", path, exc)


def _cached(
    kind: str, key: str, shape: tuple[int, int, int], build: Callable[[], Esdf], cache: bool
) -> Esdf:
    path = cache_path(key)
    t0 = time.perf_counter()
    if cache and path.exists():
        esdf = _load(path, shape)
        if esdf is not None:
            dt = time.perf_counter() - t0
            esdf.meta.update(kind=kind, key=key, cache=str(path), from_cache=True, seconds=dt)
            log.info("loaded %s ESDF %s from %s in %.2f s", kind, shape, path, dt)
            return esdf
    esdf = build()
    if cache:
        _save(path, esdf)
    dt = time.perf_counter() - t0
    esdf.meta.update(
        kind=kind, key=key, cache=str(path) if cache else None, from_cache=False, seconds=dt
    )
    log.info("built %s ESDF %s in %.2f s", kind, shape, dt)
    return esdf


# -- simple fields -----------------------------------------------------------------------


def constant_esdf(lo: np.ndarray, hi: np.ndarray, value: float = FAR) -> Esdf:
    """A 2 x 2 x 2 grid spanning ``lo``..``hi`` with one value, for worlds without obstacles."""
    lo = np.asarray(lo, dtype=np.float64)
    spacing = float(max(np.max(np.asarray(hi, dtype=np.float64) - lo), 1e-3))
    return Esdf(
        lo,
        spacing,
        np.full((2, 2, 2), value, dtype=np.float32),
        meta={"kind": "constant", "from_cache": False, "seconds": 0.0},
    )


def column_esdf(
    columns: np.ndarray, lo: np.ndarray, hi: np.ndarray, spacing: float, *, cache: bool = True
) -> Esdf:
    """ESDF of vertical columns ``[x, y, radius, z_min, z_max]`` on a grid over ``lo``..``hi``.

    Every node holds the exact signed distance of :func:`~swarmkit.worlds.base.column_sdf`.
    """
    cols = np.ascontiguousarray(columns, dtype=np.float64).reshape(-1, 5)
    origin = np.asarray(lo, dtype=np.float64)
    shape = grid_shape(origin, hi, spacing)
    if len(cols) == 0:
        return constant_esdf(lo, hi)

    def build() -> Esdf:
        values = np.empty(shape, dtype=np.float32)
        _column_grid_kernel(cols, origin, float(spacing), values)
        return Esdf(origin, spacing, values)

    return _cached("columns", column_cache_key(cols, origin, spacing, shape), shape, build, cache)


# -- meshes ----------------------------------------------------------------------------


def load_mesh(path: str | os.PathLike, where: str = "path") -> trimesh.Trimesh:
    """Read a triangle mesh (.obj .stl .ply .glb .gltf .off) as one ``trimesh.Trimesh``.

    Scenes are flattened with their transforms. Raises :class:`ConfigError` naming
    ``where`` and the file when it is missing, of another format, unreadable or empty.
    """
    p = Path(path).expanduser()
    if not p.is_file():
        raise ConfigError(f"{where}={str(path)!r}: mesh file not found")
    ext = p.suffix.lower()
    if ext not in MESH_EXTENSIONS:
        raise ConfigError(
            f"{where}={str(path)!r}: unsupported mesh format {ext or '(none)'!r}; "
            f"allowed: {' '.join(MESH_EXTENSIONS)}"
        )
    try:
        # Unprocessed first: trimesh's processing drops non-finite vertices and their
        # faces without a word, which would hide a damaged file behind a smaller mesh.
        mesh = trimesh.load(p, force="mesh", process=False)
    except Exception as exc:
        raise ConfigError(
            f"{where}={str(path)!r}: cannot read the mesh file (corrupt or not {ext}): {exc}"
        ) from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ConfigError(
            f"{where}={str(path)!r}: the file holds no triangles (empty or corrupt {ext} file)"
        )
    bad = ~np.isfinite(mesh.vertices).all(axis=1)
    if bad.any():
        raise ConfigError(
            f"{where}={str(path)!r}: the mesh has non-finite vertex coordinates "
            f"({int(bad.sum())} of {len(bad)} vertices, the first at index {int(bad.argmax())})"
        )
    mesh.process()  # merge duplicate vertices, as trimesh does on a processed load
    return mesh


def _open_edges(mesh: trimesh.Trimesh) -> int:
    return len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))


def prepare_mesh(
    mesh: trimesh.Trimesh, source: str = "mesh", where: str = "path"
) -> trimesh.Trimesh:
    """A cleaned, closed copy of ``mesh`` with outward faces, or :class:`ConfigError`.

    Inside and outside only mean something for a closed surface: an open mesh is
    repaired with trimesh (fill holes, fix normals) and refused if still open.
    Consistently wound inner shells (cavities, faces pointing into the cavity) are kept.
    """
    m = mesh.copy()
    m.merge_vertices()
    m.update_faces(m.nondegenerate_faces())
    m.update_faces(m.unique_faces())
    m.remove_unreferenced_vertices()
    if len(m.faces) == 0:
        raise ConfigError(f"{where}={source!r}: the mesh has no non-degenerate triangles")
    if not m.is_watertight:
        trimesh.repair.fill_holes(m)
        trimesh.repair.fix_normals(m, multibody=True)
        if not m.is_watertight:
            raise ConfigError(
                f"{where}={source!r}: the mesh is not closed ({_open_edges(m)} open edges "
                f"after repair); the obstacle mesh must be closed (watertight) so that its "
                f"inside is defined"
            )
        log.warning("repaired the open mesh %s (filled holes, fixed normals)", source)
    elif not m.is_winding_consistent:
        trimesh.repair.fix_normals(m, multibody=True)
    if m.volume < 0.0:
        m.invert()
    return m


def mesh_esdf(
    mesh: trimesh.Trimesh,
    lo: np.ndarray,
    hi: np.ndarray,
    spacing: float,
    *,
    band: int = DEFAULT_BAND,
    cache: bool = True,
) -> Esdf:
    """ESDF (negative inside) of a closed ``mesh`` on a grid over ``lo``..``hi``.

    Nodes within ``band`` cells of the surface hold the exact distance to the mesh;
    the others the distance to the triangle nearest to their nearest band node (a
    Euclidean feature transform), an upper bound that is exact in all but contrived
    cases. ``mesh`` should come from :func:`prepare_mesh`.
    """
    origin = np.asarray(lo, dtype=np.float64)
    shape = grid_shape(origin, hi, spacing)
    key = mesh_cache_key(mesh, origin, spacing, shape, band)
    return _cached(
        "mesh",
        key,
        shape,
        lambda: _build_mesh_esdf(mesh, origin, float(spacing), shape, band),
        cache,
    )


def _build_mesh_esdf(
    mesh: trimesh.Trimesh,
    origin: np.ndarray,
    spacing: float,
    shape: tuple[int, int, int],
    band: int,
) -> Esdf:
    tris = np.ascontiguousarray(mesh.triangles, dtype=np.float64)
    area = np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    keep = area > 1e-14  # slivers' edges belong to their neighbours
    tris = np.ascontiguousarray(tris[keep])
    adj = _face_neighbours(trimesh.graph.face_adjacency(mesh.faces[keep]), len(tris))
    dist = np.full(shape, np.inf)
    tri = np.full(shape, -1, dtype=np.int32)
    reach = band * spacing
    _band_kernel(tris, origin, spacing, reach, dist, tri)
    inband = dist <= reach
    if not inband.any():
        # The surface is far from every node: exact distances by brute force.
        _brute_force_kernel(tris, origin, spacing, dist)
    elif not inband.all():
        # Feature transform: each node off the band starts from the triangle of its
        # nearest band node and walks across neighbouring faces while that gets closer.
        idx = ndimage.distance_transform_edt(~inband, return_distances=False, return_indices=True)
        _propagate_kernel(
            tris, adj, origin, spacing, inband, idx.astype(np.int32, copy=False), dist, tri
        )
        del idx
        for _ in range(_REFINE_PASSES):
            _refine_kernel(tris, adj, origin, spacing, inband, dist, tri.copy(), tri)
    inside = occupancy(mesh, origin, spacing, shape)
    values = np.where(inside, -dist, dist).astype(np.float32)
    return Esdf(origin, spacing, values)


def _face_neighbours(pairs: np.ndarray, n_faces: int) -> np.ndarray:
    """(n_faces, k) indices of the faces sharing an edge with each face, -1 padded."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    both = np.concatenate([pairs, pairs[:, ::-1]])
    both = both[np.argsort(both[:, 0], kind="stable")]
    counts = np.bincount(both[:, 0], minlength=n_faces)
    out = np.full((n_faces, max(int(counts.max(initial=0)), 1)), -1, dtype=np.int32)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    col = np.arange(len(both)) - np.repeat(starts, counts)
    out[both[:, 0], col] = both[:, 1]
    return out


def occupancy(
    mesh: trimesh.Trimesh, origin: np.ndarray, spacing: float, shape: tuple[int, int, int]
) -> np.ndarray:
    """True at grid nodes inside ``mesh`` (winding number of vertical rays, embree if present).

    One ray per grid column (x, y) runs upwards from below the mesh; crossing a face
    whose normal points down enters a body, up leaves it, so nested and overlapping
    closed bodies and inward-wound cavities all count correctly. Columns whose hits do
    not balance (a ray through an edge) are retried off-line, then tested point-wise.
    """
    nx, ny, nz = shape
    h = spacing
    occ = np.zeros(shape, dtype=bool)
    (bx0, by0, bz0), (bx1, by1, _bz1) = mesh.bounds
    i0, i1 = max(0, int(np.ceil((bx0 - origin[0]) / h))), min(nx - 1, int((bx1 - origin[0]) // h))
    j0, j1 = max(0, int(np.ceil((by0 - origin[1]) / h))), min(ny - 1, int((by1 - origin[1]) // h))
    if i0 > i1 or j0 > j1:
        return occ
    ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    normals_z = mesh.face_normals[:, 2]
    faces = mesh.faces
    z_start = bz0 - 1.0 - 1e-3 * mesh.scale
    pending = np.arange(len(ii))
    for jitter in _JITTER:
        n = len(pending)
        orig = np.empty((n, 3))
        orig[:, 0] = origin[0] + h * (ii[pending] + jitter[0])
        orig[:, 1] = origin[1] + h * (jj[pending] + jitter[1])
        orig[:, 2] = z_start
        dirs = np.tile([0.0, 0.0, 1.0], (n, 1))
        hit_tri, hit_ray, loc = mesh.ray.intersects_id(
            orig, dirs, multiple_hits=True, max_hits=1000, return_locations=True
        )
        z = loc[:, 2] if len(loc) else np.zeros(0)
        s = np.sign(normals_z[hit_tri]).astype(np.int32)
        keep = s != 0
        hit_tri, hit_ray, z, s = hit_tri[keep], hit_ray[keep], z[keep], s[keep]
        order = np.lexsort((z, hit_ray))
        hit_tri, hit_ray, z, s = hit_tri[order], hit_ray[order], z[order], s[order]
        # A ray through an edge may report both faces at one point: drop the second of
        # two same-direction crossings at one height on faces sharing a vertex.
        if len(s) > 1:
            same = (hit_ray[1:] == hit_ray[:-1]) & (s[1:] == s[:-1])
            same &= np.abs(z[1:] - z[:-1]) <= 1e-7 * max(mesh.scale, 1.0)
            fa, fb = faces[hit_tri[:-1]], faces[hit_tri[1:]]
            same &= (fa[:, :, None] == fb[:, None, :]).any(axis=(1, 2))
            keep = np.ones(len(s), dtype=bool)
            keep[1:] = ~same
            hit_ray, z, s = hit_ray[keep], z[keep], s[keep]
        # depth[k] = bodies containing node k = entries minus exits below it.
        k = np.clip(np.ceil((z - origin[2]) / h - 1e-12), 0, nz).astype(np.int64)
        inc = np.zeros((n, nz + 1), dtype=np.int32)
        np.add.at(inc, (hit_ray, k), -s)
        depth = np.cumsum(inc, axis=1)
        ok = (depth[:, -1] == 0) & (depth.min(axis=1) >= 0)
        good = pending[ok]
        occ[ii[good], jj[good], :] = depth[ok, :nz] > 0
        pending = pending[~ok]
        if len(pending) == 0:
            break
    if len(pending):
        log.warning("%d grid columns needed point-wise inside tests", len(pending))
        zs = origin[2] + h * np.arange(nz)
        pts = np.empty((len(pending), nz, 3))
        pts[:, :, 0] = (origin[0] + h * ii[pending])[:, None]
        pts[:, :, 1] = (origin[1] + h * jj[pending])[:, None]
        pts[:, :, 2] = zs[None, :]
        occ[ii[pending], jj[pending], :] = mesh.contains(pts.reshape(-1, 3)).reshape(-1, nz)
    return occ


# -- kernels ---------------------------------------------------------------------------


@nb.njit(cache=True, inline="always")
def _triangle_distance(tris, t, px, py, pz):
    """Distance from a point to triangle ``t`` (Ericson, Real-Time Collision Detection 5.1.5)."""
    ax, ay, az = tris[t, 0, 0], tris[t, 0, 1], tris[t, 0, 2]
    bx, by, bz = tris[t, 1, 0], tris[t, 1, 1], tris[t, 1, 2]
    cx, cy, cz = tris[t, 2, 0], tris[t, 2, 1], tris[t, 2, 2]
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        qx, qy, qz = ax, ay, az
    else:
        bpx, bpy, bpz = px - bx, py - by, pz - bz
        d3 = abx * bpx + aby * bpy + abz * bpz
        d4 = acx * bpx + acy * bpy + acz * bpz
        vc = d1 * d4 - d3 * d2
        cpx, cpy, cpz = px - cx, py - cy, pz - cz
        d5 = abx * cpx + aby * cpy + abz * cpz
        d6 = acx * cpx + acy * cpy + acz * cpz
        vb = d5 * d2 - d1 * d6
        va = d3 * d6 - d5 * d4
        if d3 >= 0.0 and d4 <= d3:
            qx, qy, qz = bx, by, bz
        elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
            v = d1 / (d1 - d3)
            qx, qy, qz = ax + v * abx, ay + v * aby, az + v * abz
        elif d6 >= 0.0 and d5 <= d6:
            qx, qy, qz = cx, cy, cz
        elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
            w = d2 / (d2 - d6)
            qx, qy, qz = ax + w * acx, ay + w * acy, az + w * acz
        elif va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
            w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
            qx, qy, qz = bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz)
        else:
            denom = 1.0 / (va + vb + vc)
            v = vb * denom
            w = vc * denom
            qx = ax + abx * v + acx * w
            qy = ay + aby * v + acy * w
            qz = az + abz * v + acz * w
    return np.sqrt((px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2)


@nb.njit(cache=True, parallel=True)
def _band_kernel(tris, origin, h, reach, dist, tri):
    """Exact distance at every node within ``reach`` of a triangle's plane and box.

    Each triangle visits the nodes of its bounding box grown by ``reach``, and along
    the axis closest to its normal only those within ``reach`` of its plane. Threads
    own slabs of x so that no two write the same node.
    """
    nx, ny, nz = dist.shape
    n_slabs = min(nx, 64)
    for slab in nb.prange(n_slabs):
        _band_slab(
            tris, origin, h, reach, dist, tri, slab * nx // n_slabs, (slab + 1) * nx // n_slabs - 1
        )


@nb.njit(cache=True)
def _band_slab(tris, origin, h, reach, dist, tri, i_lo, i_hi):
    nx, ny, nz = dist.shape
    n_shape = (nx, ny, nz)
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    for t in range(tris.shape[0]):
        e1 = tris[t, 1] - tris[t, 0]
        e2 = tris[t, 2] - tris[t, 0]
        n = np.cross(e1, e2)
        n = n / np.sqrt(n[0] ** 2 + n[1] ** 2 + n[2] ** 2)
        empty = False
        for a in range(3):
            mn = min(tris[t, 0, a], tris[t, 1, a], tris[t, 2, a]) - reach
            mx = max(tris[t, 0, a], tris[t, 1, a], tris[t, 2, a]) + reach
            lo[a] = max(0, int(np.ceil((mn - origin[a]) / h)))
            hi[a] = min(n_shape[a] - 1, int(np.floor((mx - origin[a]) / h)))
        lo[0] = max(lo[0], i_lo)
        hi[0] = min(hi[0], i_hi)
        for a in range(3):
            if lo[a] > hi[a]:
                empty = True
        if empty:
            continue
        w = 0
        if abs(n[1]) > abs(n[w]):
            w = 1
        if abs(n[2]) > abs(n[w]):
            w = 2
        u = 1 if w == 0 else 0
        v = 1 if w == 2 else 2
        half = reach / abs(n[w])
        for iu in range(lo[u], hi[u] + 1):
            pu = origin[u] + iu * h
            for iv in range(lo[v], hi[v] + 1):
                pv = origin[v] + iv * h
                # the plane's coordinate along w above (pu, pv)
                pw0 = (
                    tris[t, 0, w]
                    - (n[u] * (pu - tris[t, 0, u]) + n[v] * (pv - tris[t, 0, v])) / n[w]
                )
                k0 = max(lo[w], int(np.ceil((pw0 - half - origin[w]) / h)))
                k1 = min(hi[w], int(np.floor((pw0 + half - origin[w]) / h)))
                for iw in range(k0, k1 + 1):
                    if w == 0:
                        i, j, k = iw, iu, iv
                    elif w == 1:
                        i, j, k = iu, iw, iv
                    else:
                        i, j, k = iu, iv, iw
                    d = _triangle_distance(
                        tris, t, origin[0] + i * h, origin[1] + j * h, origin[2] + k * h
                    )
                    if d < dist[i, j, k]:
                        dist[i, j, k] = d
                        tri[i, j, k] = t


@nb.njit(cache=True, inline="always")
def _descend(tris, adj, t, px, py, pz):
    """Distance and triangle after walking from ``t`` to closer edge neighbours."""
    d = _triangle_distance(tris, t, px, py, pz)
    for _ in range(256):
        best, bt = d, t
        for a in range(adj.shape[1]):
            u = adj[t, a]
            if u < 0:
                break
            du = _triangle_distance(tris, u, px, py, pz)
            if du < best:
                best, bt = du, u
        if bt == t:
            break
        d, t = best, bt
    return d, t


@nb.njit(cache=True, parallel=True)
def _propagate_kernel(tris, adj, origin, h, inband, idx, dist, tri):
    """Off the band: start from the triangle of the nearest band node."""
    nx, ny, nz = dist.shape
    for i in nb.prange(nx):
        for j in range(ny):
            for k in range(nz):
                if inband[i, j, k]:
                    continue
                t0 = tri[idx[0, i, j, k], idx[1, i, j, k], idx[2, i, j, k]]
                d, t = _descend(
                    tris, adj, t0, origin[0] + i * h, origin[1] + j * h, origin[2] + k * h
                )
                if d < dist[i, j, k]:
                    dist[i, j, k] = d
                    tri[i, j, k] = t


@nb.njit(cache=True, parallel=True)
def _refine_kernel(tris, adj, origin, h, inband, dist, tri_in, tri_out):
    """Off the band: also start from the triangles of the six neighbours (one Jacobi
    pass), for nodes whose nearest band node lies on another body."""
    nx, ny, nz = dist.shape
    for i in nb.prange(nx):
        for j in range(ny):
            for k in range(nz):
                if inband[i, j, k]:
                    continue
                px, py, pz = origin[0] + i * h, origin[1] + j * h, origin[2] + k * h
                best = dist[i, j, k]
                bt = tri_in[i, j, k]
                for m in range(6):
                    a, b, c = np.int64(i), np.int64(j), np.int64(k)
                    if m == 0:
                        a -= 1
                    elif m == 1:
                        a += 1
                    elif m == 2:
                        b -= 1
                    elif m == 3:
                        b += 1
                    elif m == 4:
                        c -= 1
                    else:
                        c += 1
                    if a < 0 or b < 0 or c < 0 or a >= nx or b >= ny or c >= nz:
                        continue
                    t = tri_in[a, b, c]
                    if t < 0 or t == bt:
                        continue
                    d, t = _descend(tris, adj, t, px, py, pz)
                    if d < best:
                        best = d
                        bt = t
                dist[i, j, k] = best
                tri_out[i, j, k] = bt


@nb.njit(cache=True, parallel=True)
def _brute_force_kernel(tris, origin, h, dist):
    """Exact distance at every node to every triangle, for grids far from the surface."""
    nx, ny, nz = dist.shape
    for i in nb.prange(nx):
        for j in range(ny):
            for k in range(nz):
                best = np.inf
                for t in range(tris.shape[0]):
                    d = _triangle_distance(
                        tris, t, origin[0] + i * h, origin[1] + j * h, origin[2] + k * h
                    )
                    best = min(best, d)
                dist[i, j, k] = best


@nb.njit(cache=True, parallel=True)
def _column_grid_kernel(columns, origin, h, out):
    """Exact column distances at every node (same formula as ``column_distance``).

    The horizontal term ``dr`` is a lower bound of a column's distance at every height,
    so after the horizontally nearest column a column is skipped unless its ``dr`` is
    below the largest distance found so far in that vertical line of nodes.
    """
    nx, ny, nz = out.shape
    nc = columns.shape[0]
    for i in nb.prange(nx):
        x = origin[0] + i * h
        dr = np.empty(nc)
        best = np.empty(nz)
        for j in range(ny):
            y = origin[1] + j * h
            first = 0
            for c in range(nc):
                dr[c] = np.sqrt((x - columns[c, 0]) ** 2 + (y - columns[c, 1]) ** 2) - columns[c, 2]
                if dr[c] < dr[first]:
                    first = c
            best[:] = np.inf
            worst = np.inf
            for m in range(nc + 1):
                c = first if m == 0 else m - 1
                if m > 0 and (c == first or dr[c] >= worst):
                    continue
                for k in range(nz):
                    z = origin[2] + k * h
                    dz = max(columns[c, 3] - z, z - columns[c, 4])
                    if dr[c] > 0.0 or dz > 0.0:
                        d = np.sqrt(max(dr[c], 0.0) ** 2 + max(dz, 0.0) ** 2)
                    else:
                        d = max(dr[c], dz)
                    if d < best[k]:
                        best[k] = d
                worst = best.max()
            for k in range(nz):
                out[i, j, k] = best[k]
