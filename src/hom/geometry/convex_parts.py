"""Convex parts of a non-convex body for Drake's contact (paper Methods C; DESIGN.md).

Drake touches a compliant hydroelastic body through convex shapes, and signed-distance queries
between convex shapes are the fast ones, so a non-convex object (the screwdriver) is given to
Drake as the union of a few convex parts.

:func:`convex_decomposition` asks CoACD (Wei et al., SIGGRAPH 2022) where to cut: it cuts the
mesh until every piece is within ``threshold`` (a fraction of the mesh's size) of its convex
hull. CoACD's own hulls are approximate (vertices moved by micrometres, simplified to
``max_hull_vertices``), so each part is rebuilt exactly: the convex hull of the mesh vertices
inside CoACD's hull (expanded by a small tolerance) and of the points where mesh edges leave
it. The result runs once per mesh and parameters (seconds) and is kept in the user cache
(:mod:`hom.cache`, an ``.npz`` read without pickle), keyed by the mesh bytes, the parameters and
:data:`VERSION`. CoACD is seeded, so a rebuild gives the same parts.

Two properties of Drake's compliant ``Convex`` shape this module:

* Its volume mesh is a fan of tetrahedra from the hull's faces to its centroid, with pressure 0
  on the boundary and the modulus ``E`` at the centroid, so the pressure gradient under a face
  is ``E / (distance from the face's plane to the centroid)``. A long thin part is soft at its
  ends: the blade end of a 60 mm shaft part sits 30 mm from its centroid and sinks ~2 mm into
  the table under 1 N. :func:`split_long_parts` cuts such parts into convex slabs no longer than
  ``max_aspect`` times their width.
* A hull with near-duplicate or nearly coplanar points (CoACD's own hulls: vertices moved by
  micrometres) has faces of a few square micrometres, and Drake rejects faces under
  5e-11 m^2 while computing contact ("Cannot instantiate plane from normal"). The parts are
  therefore rebuilt from the mesh's own vertices, and :func:`convex_hull` merges points closer
  than a weld distance. A mesh whose rings line up along straight sides (as the
  screwdriver's do) then gives clean hulls: qhull drops the points along those sides.
"""

from __future__ import annotations

import json

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError, cKDTree

from hom.cache import content_key, entry_dir, write_atomic
from hom.errors import HomError

__all__ = [
    "VERSION",
    "convex_decomposition",
    "convex_hull",
    "weld_points",
    "clip_to_slab",
    "split_long_parts",
    "CacheStats",
    "cache_stats",
]

Array = NDArray[np.float64]
Faces = NDArray[np.int64]
Part = tuple[Array, Faces]

VERSION = "4"  # bump when the decomposition or the hull post-processing changes


class CacheStats:
    """Counts of cache hits and misses (CoACD runs) in this process."""

    hits = 0
    misses = 0


cache_stats = CacheStats()


# ---------------------------------------------------------------------- hulls
def weld_points(points: ArrayLike, tol: float) -> Array:
    """``points`` with every cluster of points closer than ``tol`` replaced by its first point
    (greedy, in input order; deterministic)."""
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    if tol <= 0.0 or len(P) < 2:
        return P
    pairs = cKDTree(P).query_pairs(tol, output_type="ndarray")
    keep = np.ones(len(P), dtype=bool)
    if len(pairs):
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
        for i, j in pairs.tolist():
            if keep[i]:
                keep[j] = False
    return P[keep]


def _qhull(P: Array) -> ConvexHull:
    try:
        return ConvexHull(P)
    except (QhullError, ValueError) as e:
        raise HomError(f"cannot build a convex hull of {len(P)} points "
                       f"({str(e).splitlines()[0]}); the part is flat or degenerate") from None


def convex_hull(points: ArrayLike, weld: float = 0.0) -> Part:
    """The convex hull of ``points`` as ``(V, F)``: its vertices only, faces outward and
    counter-clockwise seen from outside. Points closer than ``weld`` are merged first (see the
    module docstring). Raises :class:`HomError` for flat or too few points."""
    P = weld_points(points, weld)
    h = _qhull(P)
    used = h.vertices
    remap = -np.ones(len(P), dtype=np.int64)
    remap[used] = np.arange(len(used))
    V = P[used]
    F = remap[h.simplices]
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    flip = np.einsum("ij,ij->i", n, h.equations[:, :3]) < 0.0  # qhull's normals point out
    F[flip] = F[flip][:, ::-1]
    return V, F


def _weld_tol(P: Array) -> float:
    """Merge distance for a part's points: 0.2 % of its thinnest extent, at least 1 um."""
    return max(1e-6, 2e-3 * float(np.ptp(P, axis=0).min()))


def _volume(V: Array, F: Faces) -> float:
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0)


def _edges(F: Faces) -> NDArray[np.int64]:
    E = np.concatenate((F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]))
    return np.unique(np.sort(E, axis=1), axis=0)


# ---------------------------------------------------------------------- decomposition
def convex_decomposition(
    V: ArrayLike,
    F: ArrayLike,
    threshold: float = 0.02,
    max_parts: int = -1,
    *,
    seed: int = 0,
    preprocess: bool = False,
    resolution: int = 2000,
    mcts_iterations: int = 150,
    max_hull_vertices: int = 256,
) -> list[Part]:
    """Convex parts of the closed mesh ``(V, F)``: a list of ``(V_i, F_i)`` exact convex hulls
    of pieces of the mesh, in the mesh's frame (outward faces), ordered along the mesh's
    longest axis.

    ``threshold`` is CoACD's concavity limit (a fraction of the mesh's bounding size; smaller:
    more, tighter parts), ``max_parts`` its part limit (-1: none). ``preprocess`` turns on
    CoACD's voxel remeshing, which a clean closed mesh does not need (and which loses features
    thinner than its voxels, such as a screwdriver's blade). The result is cached.
    """
    V = np.ascontiguousarray(V, dtype=np.float64).reshape(-1, 3)
    F = np.ascontiguousarray(F, dtype=np.int64).reshape(-1, 3)
    if len(F) < 4 or not np.isfinite(V).all():
        raise HomError(f"convex_decomposition: the mesh needs >= 4 faces and finite vertices "
                       f"(got {len(F)} faces); pass a closed triangle mesh")
    if not threshold > 0.0:
        raise HomError(f"convex_decomposition: threshold must be > 0, got {threshold}; "
                       "use about 0.02-0.05")
    if max_parts != -1 and max_parts < 1:
        raise HomError(f"convex_decomposition: max_parts must be -1 or >= 1, got {max_parts}")
    params = {"threshold": float(threshold), "max_parts": int(max_parts), "seed": int(seed),
              "preprocess": bool(preprocess), "resolution": int(resolution),
              "mcts_iterations": int(mcts_iterations),
              "max_hull_vertices": int(max_hull_vertices)}
    key = content_key("coacd", VERSION, V.tobytes(), F.tobytes(),
                      json.dumps(params, sort_keys=True))
    path = entry_dir("convex_parts", key) / "parts.npz"
    cached = read_parts(path)
    if cached is not None:
        cache_stats.hits += 1
        return cached
    cache_stats.misses += 1
    parts = _run_coacd(V, F, params)
    write_parts(path, parts)
    return parts


def write_parts(path, parts: list[Part]) -> None:
    """Store convex parts as one ``.npz`` (no pickle), atomically (:func:`read_parts`
    reads it)."""
    arrays = {"count": np.array(len(parts))}
    for i, (Vi, Fi) in enumerate(parts):
        arrays[f"V{i}"], arrays[f"F{i}"] = Vi, Fi
    write_atomic(path, lambda tmp: np.savez(tmp, **arrays), suffix=".npz")


def read_parts(path) -> list[Part] | None:
    """The parts :func:`write_parts` stored at ``path``, or None (missing or broken)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            n = int(z["count"])
            return [(np.array(z[f"V{i}"], dtype=float), np.array(z[f"F{i}"], dtype=np.int64))
                    for i in range(n)]
    except (OSError, KeyError, ValueError):
        return None  # a broken entry: rebuild it


def _run_coacd(V: Array, F: Faces, params: dict) -> list[Part]:
    import coacd

    coacd.set_log_level("error")
    raw = coacd.run_coacd(
        coacd.Mesh(V, F.astype(np.int32)),
        threshold=params["threshold"],
        max_convex_hull=params["max_parts"],
        preprocess_mode="on" if params["preprocess"] else "off",
        resolution=params["resolution"],
        mcts_iterations=params["mcts_iterations"],
        max_ch_vertex=params["max_hull_vertices"],
        seed=params["seed"],
    )
    size = float(np.ptp(V, axis=0).max())
    E = _edges(F)
    parts = []
    for Vi, _ in raw:
        try:
            eq = _qhull(np.asarray(Vi, dtype=float)).equations
        except HomError:
            continue  # a flat sliver: no volume to collide with
        try:
            Vh, Fh = _mesh_piece_hull(V, E, eq, tol=1e-4 * size)
        except HomError:
            continue
        if _volume(Vh, Fh) > 1e-9 * size**3:
            parts.append((Vh, Fh))
    if not parts:
        raise HomError("convex_decomposition: CoACD returned no solid part; check that the mesh "
                       "is closed and outward")
    axis = int(np.argmax(np.ptp(V, axis=0)))
    parts.sort(key=lambda p: float(p[0][:, axis].mean()))
    return parts


def _mesh_piece_hull(V: Array, E: NDArray[np.int64], eq: Array, tol: float) -> Part:
    """The exact hull of the mesh inside the half-spaces ``eq`` (rows ``[n, d]``, inside
    ``n.x + d <= 0``) grown by ``tol``: vertices inside and the points where edges leave."""
    A, b = eq[:, :3], eq[:, 3] - tol
    s = V @ A.T + b  # (n_vertices, n_planes)
    inside = s.max(axis=1) <= 0.0
    pts = [V[inside]]
    ein = inside[E[:, 0]] != inside[E[:, 1]]
    if ein.any():
        Ec = E[ein]
        flip = ~inside[Ec[:, 0]]
        Ec[flip] = Ec[flip][:, ::-1]  # first vertex inside
        sa, sb = s[Ec[:, 0]], s[Ec[:, 1]]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(sb > 0.0, sa / (sa - sb), np.inf)
        t = np.clip(t.min(axis=1), 0.0, 1.0)
        pa, pb = V[Ec[:, 0]], V[Ec[:, 1]]
        pts.append(pa + t[:, None] * (pb - pa))
    P = np.concatenate(pts)
    if len(P) < 4:
        raise HomError("convex_decomposition: a CoACD part holds fewer than 4 mesh points")
    return convex_hull(P, weld=_weld_tol(P))


# ---------------------------------------------------------------------- slabs
def clip_to_slab(V: ArrayLike, F: ArrayLike, axis: ArrayLike, lo: float, hi: float) -> Part:
    """The convex hull ``(V, F)`` cut to the slab ``lo <= axis . x <= hi`` (``axis`` unit): its
    vertices inside the slab plus the points where its edges cross the two planes (vertices
    within a weld distance of a plane are moved onto it)."""
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=np.int64)
    a = np.asarray(axis, dtype=float)
    s = V @ a
    tol = _weld_tol(V)
    for c in (lo, hi):
        near = np.abs(s - c) < tol
        V = V + np.outer(np.where(near, c - s, 0.0), a)
        s = np.where(near, c, s)
    pts = [V[(s >= lo) & (s <= hi)]]
    E = _edges(F)
    si, sj = s[E[:, 0]], s[E[:, 1]]
    for c in (lo, hi):
        m = (si - c) * (sj - c) < 0.0
        t = (c - si[m]) / (sj[m] - si[m])
        pts.append(V[E[m, 0]] + t[:, None] * (V[E[m, 1]] - V[E[m, 0]]))
    return convex_hull(np.concatenate(pts), weld=tol)


def split_long_parts(parts: list[Part], max_aspect: float = 2.0,
                     axis: ArrayLike | None = None) -> list[Part]:
    """Cut every convex part longer than ``max_aspect`` times its width into equal slabs along
    ``axis`` (default: each part's principal axis), so no face of a part is much farther from
    the part's centroid than the part is wide (see the module docstring). The slabs are
    convex hulls with outward faces and cover the same space."""
    if not max_aspect > 0.0:
        raise HomError(f"split_long_parts: max_aspect must be > 0, got {max_aspect}")
    out: list[Part] = []
    for V, F in parts:
        if axis is None:
            _, _, Wt = np.linalg.svd(V - V.mean(axis=0), full_matrices=False)
            a, p1, p2 = Wt[0], Wt[1], Wt[2]
        else:
            a = np.asarray(axis, dtype=float)
            a = a / np.linalg.norm(a)
            p1 = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
            p1 /= np.linalg.norm(p1)
            p2 = np.cross(a, p1)
        s = V @ a
        length = float(np.ptp(s))
        width = max(float(np.ptp(V @ p1)), float(np.ptp(V @ p2)))
        k = int(np.ceil(length / (max_aspect * width))) if width > 0 else 1
        if k <= 1:
            out.append((V, F))
            continue
        cuts = np.linspace(s.min(), s.max(), k + 1)
        for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
            out.append(clip_to_slab(V, F, a, float(lo), float(hi)))
    return out
