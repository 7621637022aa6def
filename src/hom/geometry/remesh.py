"""Even re-tessellation of convex surfaces (for the curvature fit of paper Methods C).

The contact estimator (paper eqs. 4-6) reads normals and curvature off a body's triangle
surface; libigl's ``principal_curvature(radius=2)`` fits a quadric over the two-ring of each
vertex and needs evenly sized, well shaped triangles. A convex hull of a CAD mesh is the
opposite: long slivers that bridge concavities and fans of thin triangles. This module rebuilds
a convex surface from evenly spaced points on it:

1. :func:`hull` — outward convex hull with its planar facets (triangles of one facet share the
   plane equation qhull reports);
2. :func:`feature_points` — points that must survive: hull vertices where the surface has a
   corner, and samples every ``<= h`` along sharp edges (dihedral turn above a threshold);
3. :func:`poisson_select` — greedy Poisson-disk thinning of corners, sharp-edge samples and
   dense random surface samples, in that priority, to spacing about ``h`` (every kept point lies
   on the hull's surface, so the rebuilt surface is inscribed in it);
4. :func:`star_triangulation` — connectivity from the directions of the points seen from the
   hull's centroid (a spherical Delaunay triangulation; every point is a vertex, the mesh is
   closed and embedded). The hull of the points themselves is *not* used: on cylinder-like
   regions it prefers long edges along the axis (their chords do not sag);
5. :func:`convexity_flips` then :func:`delaunay_flips` — put back sharp edges the
   connectivity cut across, then improve triangle shape away from sharp edges.

:func:`convex_triangulation` (hull + planar facets re-triangulated from a hexagonal lattice)
is the exact alternative for polyhedra whose faces are all flat (a Box).

Everything is deterministic (seeded) so cache entries are reproducible. This runs offline
(milliseconds to a fraction of a second per part), never in the control loop.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, Delaunay, QhullError, cKDTree

from hom.errors import HomError

__all__ = [
    "Hull",
    "MeshQuality",
    "hull",
    "feature_points",
    "sample_surface",
    "poisson_select",
    "convex_triangulation",
    "triangulate_convex_polygon",
    "star_triangulation",
    "delaunay_flips",
    "convexity_flips",
    "remesh_convex",
    "mesh_quality",
    "edge_lengths",
]

Array = NDArray[np.float64]
Faces = NDArray[np.int64]

SHARP_ANGLE = math.radians(20.0)  # dihedral turn above which a hull edge is a feature
CORNER_DEFECT = 0.3  # angle defect (rad) above which a hull vertex is a corner


class Hull(NamedTuple):
    """Convex hull: vertices, outward triangles, and per-triangle facet id and plane."""

    vertices: Array  # (n, 3)
    faces: Faces  # (m, 3), counter-clockwise seen from outside
    facet: NDArray[np.int64]  # (m,) planar facet id of each triangle
    normals: Array  # (m, 3) outward unit normal of each triangle's facet


class MeshQuality(NamedTuple):
    """Summary of a closed triangle mesh."""

    closed: bool  # every edge in exactly two faces, with opposite directions
    volume: float  # signed volume (positive: outward faces)
    area: float
    min_edge: float
    max_edge: float
    mean_edge: float
    min_angle: float  # smallest triangle angle, radians


def edge_lengths(V: Array, F: Faces) -> Array:
    """(m, 3) lengths of the edges (0,1), (1,2), (2,0) of every triangle."""
    T = V[F]
    return np.linalg.norm(T - np.roll(T, -1, axis=1), axis=2)


def mesh_quality(V: ArrayLike, F: ArrayLike) -> MeshQuality:
    """Closedness, signed volume, area, edge range and smallest angle of a triangle mesh."""
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=np.int64)
    directed = np.concatenate((F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]))
    n = len(V)
    fwd = directed[:, 0] * n + directed[:, 1]
    rev = directed[:, 1] * n + directed[:, 0]
    uniq, counts = np.unique(fwd, return_counts=True)
    closed = bool(counts.max() == 1 and np.isin(rev, uniq).all())
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    cr = np.cross(b - a, c - a)
    volume = float(np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0)
    area = float(np.linalg.norm(cr, axis=1).sum() / 2.0)
    L = edge_lengths(V, F)
    # angle at corner i is opposite edge (i+1, i+2): law of cosines
    la, lb, lc = L[:, 1], L[:, 2], L[:, 0]  # opposite corners 0, 1, 2
    angs = []
    for x, y, z in ((la, lb, lc), (lb, lc, la), (lc, la, lb)):
        cosang = (y * y + z * z - x * x) / np.maximum(2.0 * y * z, 1e-300)
        angs.append(np.arccos(np.clip(cosang, -1.0, 1.0)))
    return MeshQuality(closed, volume, area, float(L.min()), float(L.max()), float(L.mean()),
                       float(np.min(angs)))


# ------------------------------------------------------------------------------ hull
def hull(points: ArrayLike) -> Hull:
    """Outward convex hull of ``points`` (unused points dropped, vertices renumbered)."""
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    try:
        H = ConvexHull(P)
    except (QhullError, ValueError) as e:
        raise HomError(f"convex hull failed for {len(P)} points (flat or degenerate set): "
                       f"{str(e).splitlines()[0]}") from None
    used = np.unique(H.simplices)
    remap = -np.ones(len(P), dtype=np.int64)
    remap[used] = np.arange(len(used))
    V = P[used]
    F = remap[H.simplices]
    nrm = H.equations[:, :3]
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), nrm) < 0.0
    F[flip] = F[flip][:, ::-1]
    _, facet = np.unique(H.equations, axis=0, return_inverse=True)
    return Hull(V, np.ascontiguousarray(F), facet.reshape(-1).astype(np.int64), nrm.copy())


# -------------------------------------------------------------------- feature points
def _edge_faces(F: Faces) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Undirected edges (k, 2) of a closed mesh and the two faces (k, 2) sharing each."""
    directed = np.concatenate((F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]))
    face = np.tile(np.arange(len(F)), 3)
    key = np.sort(directed, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, face = key[order], face[order]
    if len(key) % 2 or not (key[0::2] == key[1::2]).all():
        raise HomError("hull is not a closed two-manifold (qhull returned a bad triangulation)")
    return key[0::2], np.column_stack((face[0::2], face[1::2]))


def feature_points(
    H: Hull, h: float, sharp_angle: float = SHARP_ANGLE, corner_defect: float = CORNER_DEFECT
) -> tuple[Array, Array]:
    """Corners and sharp-edge samples of a hull.

    Returns ``(corners, edge_points)``: hull vertices whose angle defect exceeds
    ``corner_defect`` or that end a chain of sharp edges; and every vertex on a sharp edge plus
    samples at spacing ``<= h`` along each sharp edge (sharp: the facet normals turn by more than
    ``sharp_angle``)."""
    V, F = H.vertices, H.faces
    edges, ef = _edge_faces(F)
    turn = np.arccos(np.clip(np.einsum("ij,ij->i", H.normals[ef[:, 0]], H.normals[ef[:, 1]]),
                             -1.0, 1.0))
    sharp = turn > sharp_angle
    # angle defect 2*pi - sum of corner angles
    L = edge_lengths(V, F)
    la, lb, lc = L[:, 1], L[:, 2], L[:, 0]
    defect = np.full(len(V), 2.0 * math.pi)
    for i, (x, y, z) in enumerate(((la, lb, lc), (lb, lc, la), (lc, la, lb))):
        cosang = (y * y + z * z - x * x) / np.maximum(2.0 * y * z, 1e-300)
        np.subtract.at(defect, F[:, i], np.arccos(np.clip(cosang, -1.0, 1.0)))
    degree = np.bincount(edges[sharp].reshape(-1), minlength=len(V))
    corner = (defect > corner_defect) | (degree == 1) | (degree >= 3)
    se = edges[sharp]
    samples = [V[np.unique(se)]] if len(se) else []
    for i, j in se:
        n = math.ceil(np.linalg.norm(V[j] - V[i]) / h)
        if n > 1:
            t = np.arange(1, n)[:, None] / n
            samples.append(V[i] + t * (V[j] - V[i]))
    edge_points = np.concatenate(samples) if samples else np.zeros((0, 3))
    return V[corner], edge_points


def sample_surface(V: Array, F: Faces, density: float, seed: int = 0) -> Array:
    """Uniform random points on a triangle mesh, ``density`` points per unit area (at least
    one per triangle is not guaranteed)."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    n = max(1, int(math.ceil(area.sum() * density)))
    rng = np.random.default_rng(seed)
    tri = rng.choice(len(F), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    w0, w1, w2 = 1.0 - s, s * (1.0 - r2), s * r2
    return w0[:, None] * a[tri] + w1[:, None] * b[tri] + w2[:, None] * c[tri]


def poisson_select(groups: list[ArrayLike], radii: list[float]) -> Array:
    """Greedy Poisson-disk selection by priority: the groups are scanned in order and a point
    of group g is kept when no point kept so far is closer than ``radii[g]`` (a radius of 0
    keeps the whole group, e.g. the corners)."""
    kept = np.zeros((0, 3))
    for g, r in zip(groups, radii, strict=True):
        C = np.asarray(g, dtype=float).reshape(-1, 3)
        if len(C) == 0:
            continue
        if r <= 0.0:
            kept = np.concatenate((kept, C))
            continue
        if len(kept):
            d, _ = cKDTree(kept).query(C)
            C = C[d >= r]
        if len(C) == 0:
            continue
        neigh = cKDTree(C).query_ball_point(C, r)
        blocked = np.zeros(len(C), dtype=bool)
        keep = np.zeros(len(C), dtype=bool)
        for i in range(len(C)):
            if blocked[i]:
                continue
            keep[i] = True
            blocked[neigh[i]] = True
        kept = np.concatenate((kept, C[keep]))
    return kept


# ------------------------------------------------------------- planar re-tessellation
def _hex_lattice(lo: Array, hi: Array, h: float) -> Array:
    """Hexagonal lattice of spacing ``h`` covering the 2D box [lo, hi]."""
    dy = h * math.sqrt(3.0) / 2.0
    ys = np.arange(lo[1], hi[1] + dy, dy)
    pts = []
    for k, y in enumerate(ys):
        xs = np.arange(lo[0] + (0.5 * h if k % 2 else 0.0), hi[0] + h, h)
        pts.append(np.column_stack((xs, np.full(len(xs), y))))
    return np.concatenate(pts) if pts else np.zeros((0, 2))


def _boundary_loop(tris: Faces) -> list[int] | None:
    """Ordered vertex loop of the boundary of a disk-like triangle patch (None if not one)."""
    directed = np.concatenate((tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]))
    es = {(int(a), int(b)) for a, b in directed}
    nxt = {a: b for a, b in es if (b, a) not in es}
    if not nxt:
        return None
    start = next(iter(nxt))
    loop = [start]
    while True:
        v = nxt.get(loop[-1])
        if v is None:
            return None
        if v == start:
            break
        loop.append(v)
        if len(loop) > len(nxt):
            return None
    return loop if len(loop) == len(nxt) else None


def _triangulate_facet(
    V: Array, loop: list[int], interior: NDArray[np.int64], normal: Array, h: float, base: int
) -> tuple[Array, Faces] | None:
    """Re-triangulate one planar convex facet from its boundary and a hexagonal lattice.

    ``loop`` (counter-clockwise about ``normal``) and ``interior`` index ``V``; new lattice
    points get indices from ``base``. Returns the new points (k, 3) and the faces, or None when
    the Delaunay triangulation does not reproduce the facet exactly."""
    u = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    o = V[loop].mean(axis=0)
    uv = np.column_stack((u, v))
    B = (V[loop] - o) @ uv  # counter-clockwise (u x v = normal)
    Bn = np.roll(B, -1, axis=0)
    d = Bn - B
    seg = np.linalg.norm(d, axis=1)
    if seg.min() <= 0.0:
        return None
    inward = np.column_stack((-d[:, 1], d[:, 0])) / seg[:, None]
    Lat = _hex_lattice(B.min(axis=0), B.max(axis=0), h)
    # distance from each lattice point to the polygon (convex: min over edge lines)
    dist = ((Lat[:, None, :] - B[None, :, :]) * inward[None, :, :]).sum(axis=2).min(axis=1)
    Lat = Lat[dist > 0.5 * h]
    I2 = (V[interior] - o) @ uv
    near = np.concatenate((B, I2))
    if len(Lat):
        dd, _ = cKDTree(near).query(Lat)
        Lat = Lat[dd > 0.5 * h]
    X = np.concatenate((B, I2, Lat))
    ids = np.concatenate((np.asarray(loop), interior, base + np.arange(len(Lat))))
    try:
        tri = Delaunay(X)
    except (QhullError, ValueError):
        return None
    if len(tri.coplanar):
        return None
    S = tri.simplices.astype(np.int64)
    e1, e2 = X[S[:, 1]] - X[S[:, 0]], X[S[:, 2]] - X[S[:, 0]]
    cr = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    S[cr < 0] = S[cr < 0][:, ::-1]
    # slivers of nearly collinear boundary points lie on the outer boundary: drop them
    good = np.abs(cr) > 1e-9 * h * h
    Fnew = ids[S[good]]
    # the facet must be reproduced: the same boundary loop and the same area
    got = _boundary_loop(Fnew)
    if got is None or len(got) != len(loop):
        return None
    k = got.index(loop[0]) if loop[0] in got else -1
    if k < 0 or got[k:] + got[:k] != list(loop):
        return None
    area_new = 0.5 * np.abs(cr[good]).sum()
    area_old = 0.5 * abs((B[:, 0] * Bn[:, 1] - B[:, 1] * Bn[:, 0]).sum())
    if abs(area_new - area_old) > 1e-9 * max(area_old, h * h):
        return None
    return o + Lat @ uv.T, Fnew


def triangulate_convex_polygon(
    V: Array, loop: list[int], normal: ArrayLike, h: float, base: int
) -> tuple[Array, Faces]:
    """Triangulate a planar convex polygon (vertex loop into ``V``, counter-clockwise about
    ``normal``) from its boundary and a hexagonal lattice of spacing ``h``; new points get
    indices from ``base``. Falls back to a centroid fan if Delaunay fails."""
    n = np.asarray(normal, dtype=float)
    res = _triangulate_facet(V, list(loop), np.zeros(0, dtype=np.int64), n / np.linalg.norm(n),
                             h, base)
    return res if res is not None else _centroid_fan(V, list(loop), base)


def _centroid_fan(V: Array, loop: list[int], base: int) -> tuple[Array, Faces]:
    """Fallback triangulation of a convex polygon: a fan from its vertex centroid (strictly
    inside, so no triangle is degenerate even with collinear boundary points)."""
    c = V[loop].mean(axis=0, keepdims=True)
    n = len(loop)
    F = np.array([[base, loop[k], loop[(k + 1) % n]] for k in range(n)], dtype=np.int64)
    return c, F


def _points_on_edges(
    P: Array, F: Faces, candidates: NDArray[np.int64], tol: float
) -> dict[tuple[int, int], list[int]]:
    """For each undirected edge (i < j) of ``F``, the ``candidates`` (indices into ``P``) lying
    strictly inside the segment (distance < ``tol``), sorted from i to j."""
    out: dict[tuple[int, int], list[int]] = {}
    if len(candidates) == 0:
        return out
    edges = np.unique(np.sort(np.concatenate((F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]])),
                              axis=1), axis=0)
    tree = cKDTree(P[candidates])
    a, b = P[edges[:, 0]], P[edges[:, 1]]
    L = np.linalg.norm(b - a, axis=1)
    hits = tree.query_ball_point(0.5 * (a + b), 0.5 * L + tol)
    for k, near in enumerate(hits):
        if not near:
            continue
        q = P[candidates[near]]
        t = (q - a[k]) @ (b[k] - a[k]) / (L[k] * L[k])
        foot = a[k] + t[:, None] * (b[k] - a[k])
        on = (np.linalg.norm(q - foot, axis=1) < tol) & (t * L[k] > tol) & ((1 - t) * L[k] > tol)
        if on.any():
            sel = np.asarray(near)[on]
            out[(int(edges[k, 0]), int(edges[k, 1]))] = [
                int(candidates[i]) for i in sel[np.argsort(t[on])]]
    return out


def convex_triangulation(points: ArrayLike, h: float) -> tuple[Array, Faces]:
    """Closed outward triangulation of the convex hull of ``points``, at spacing about ``h`` on
    its planar facets.

    qhull keeps only extreme points: points inside a planar facet or on a straight hull edge are
    dropped. Points on hull edges are put back (both facets sharing the edge get them, so the
    mesh stays closed); every facet with more than one triangle or with such points is then
    re-triangulated from its boundary plus a hexagonal lattice of spacing ``h``."""
    P = np.unique(np.asarray(points, dtype=float).reshape(-1, 3), axis=0)
    H = hull(P)
    # work in the indices of P: map the hull's compact vertices back
    src = _match_rows(P, H.vertices)
    F = src[H.faces]
    dropped = np.setdiff1d(np.arange(len(P)), src)
    scale = float(np.ptp(P, axis=0).max())
    on_edge = _points_on_edges(P, F, dropped, 1e-9 * scale)
    out_F: list[Faces] = []
    extra: list[Array] = []
    n_next = len(P)
    for fid in np.unique(H.facet):
        mask = H.facet == fid
        tris = F[mask]
        loop0 = _boundary_loop(tris)
        if loop0 is None:
            raise HomError("convex hull facet is not a disk; cannot re-triangulate")
        loop: list[int] = []
        split = False
        for k, a in enumerate(loop0):
            b = loop0[(k + 1) % len(loop0)]
            loop.append(a)
            mid = on_edge.get((min(a, b), max(a, b)), [])
            if mid:
                split = True
                loop.extend(mid if a < b else mid[::-1])
        if len(tris) < 2 and not split:
            out_F.append(tris)
            continue
        interior = np.setdiff1d(np.unique(tris), loop0)
        normal = H.normals[np.flatnonzero(mask)[0]]
        res = _triangulate_facet(P, loop, interior, normal, h, n_next)
        if res is None:
            if not split:
                out_F.append(tris)
                continue
            res = _centroid_fan(P, loop, n_next)
        pts, Fn = res
        extra.append(pts)
        n_next += len(pts)
        out_F.append(Fn)
    Vall = np.concatenate([P, *extra]) if extra else P
    Fall = np.concatenate(out_F)
    used = np.unique(Fall)
    remap = -np.ones(len(Vall), dtype=np.int64)
    remap[used] = np.arange(len(used))
    return Vall[used], np.ascontiguousarray(remap[Fall])


def _match_rows(P: Array, Q: Array) -> NDArray[np.int64]:
    """Index in ``P`` of each row of ``Q`` (rows of Q are exact copies of rows of P)."""
    d, i = cKDTree(P).query(Q)
    if d.max() > 0.0:
        raise HomError("internal error: hull vertex not found among the input points")
    return i.astype(np.int64)


def star_triangulation(points: ArrayLike, center: ArrayLike) -> Faces:
    """Triangulate points lying on a surface star-shaped about ``center`` (e.g. a convex
    surface): the convex hull of their directions from ``center`` (a spherical Delaunay
    triangulation) gives the connectivity. Every point becomes a vertex, faces are outward."""
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    D = P - np.asarray(center, dtype=float)
    D /= np.linalg.norm(D, axis=1, keepdims=True)
    try:
        H = ConvexHull(D)
    except (QhullError, ValueError) as e:
        raise HomError(f"star triangulation failed: {str(e).splitlines()[0]}") from None
    if len(np.unique(H.simplices)) != len(P):
        raise HomError("star triangulation lost points (duplicate directions from the center)")
    F = H.simplices.astype(np.int64)
    det = np.einsum("ij,ij->i", D[F[:, 0]], np.cross(D[F[:, 1]], D[F[:, 2]]))
    F[det < 0] = F[det < 0][:, ::-1]
    return np.ascontiguousarray(F)


def _sub(p: tuple, q: tuple) -> tuple[float, float, float]:
    return (p[0] - q[0], p[1] - q[1], p[2] - q[2])


def _cross(a: tuple, b: tuple) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a: tuple, b: tuple) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _angle(p: tuple, q: tuple, r: tuple) -> float:
    """Angle at ``p`` of triangle (p, q, r)."""
    a, b = _sub(q, p), _sub(r, p)
    return math.atan2(math.sqrt(_dot(*(_cross(a, b),) * 2)), _dot(a, b))


def _unit_normal(p: tuple, q: tuple, r: tuple) -> tuple[float, float, float]:
    n = _cross(_sub(q, p), _sub(r, p))
    s = math.sqrt(_dot(n, n))
    return (n[0] / s, n[1] / s, n[2] / s) if s > 0.0 else (0.0, 0.0, 0.0)


def _flip_pass(
    P: list[tuple], F: Faces, center: tuple, want
) -> int:
    """One pass of edge flips over a closed mesh (in place). ``want(a, b, c, d)`` decides
    whether the edge a->b (faces (a, b, c), (b, a, d)) becomes c-d. A flip is never made when
    c-d is already an edge or when a new triangle would face ``center``."""
    owner: dict[tuple[int, int], int] = {}
    for fi, (a, b, c) in enumerate(F.tolist()):
        owner[(a, b)] = fi
        owner[(b, c)] = fi
        owner[(c, a)] = fi
    present = {(min(a, b), max(a, b)) for a, b in owner}
    touched: set[int] = set()
    flips = 0

    def faces_out(a: int, b: int, c: int) -> bool:
        pa = _sub(P[a], center)
        return _dot(pa, _cross(_sub(P[b], center), _sub(P[c], center))) > 0.0

    for (a, b), f1 in list(owner.items()):
        if a > b:
            continue
        f2 = owner.get((b, a))
        if f2 is None or f1 in touched or f2 in touched:
            continue
        c = next(int(x) for x in F[f1] if x != a and x != b)
        d = next(int(x) for x in F[f2] if x != a and x != b)
        if (min(c, d), max(c, d)) in present or not want(a, b, c, d):
            continue
        if not (faces_out(c, a, d) and faces_out(d, b, c)):
            continue
        F[f1], F[f2] = (c, a, d), (d, b, c)
        present.discard((a, b))
        present.add((min(c, d), max(c, d)))
        touched.update((f1, f2))
        flips += 1
    return flips


def delaunay_flips(
    V: Array,
    F: Faces,
    center: ArrayLike,
    max_dent: float,
    max_turn: float = SHARP_ANGLE,
    max_passes: int = 30,
) -> Faces:
    """Flip edges of a closed mesh toward the (extrinsic) Delaunay condition: an edge whose
    opposite angles sum above pi is replaced by the other diagonal of its quad.

    A flip is refused when the two triangles turn by more than ``max_turn`` before or after it
    (sharp edges stay), or when it makes the surface concave by more than ``max_dent`` (a
    vertex of the quad that far above the plane of a new triangle). Both new triangles must
    face away from ``center`` (a mesh star-shaped about ``center`` stays embedded)."""
    F = np.array(F, dtype=np.int64)
    P = [tuple(p) for p in np.asarray(V, dtype=float).tolist()]
    cos_max = math.cos(max_turn)

    def want(a: int, b: int, c: int, d: int) -> bool:
        pa, pb, pc, pd = P[a], P[b], P[c], P[d]
        if _angle(pc, pa, pb) + _angle(pd, pa, pb) <= math.pi + 1e-9:
            return False
        if _dot(_unit_normal(pa, pb, pc), _unit_normal(pb, pa, pd)) < cos_max:
            return False
        if _dot(_unit_normal(pc, pa, pd), _unit_normal(pd, pb, pc)) < cos_max:
            return False
        dent1 = _dot(_unit_normal(pc, pa, pd), _sub(pb, pc))
        dent2 = _dot(_unit_normal(pd, pb, pc), _sub(pa, pc))
        return max(dent1, dent2) <= max_dent

    c0 = tuple(float(x) for x in center)
    for _ in range(max_passes):
        if _flip_pass(P, F, c0, want) == 0:
            break
    return F


def convexity_flips(
    V: Array,
    F: Faces,
    center: ArrayLike,
    tol: float,
    feature: NDArray[np.bool_] | None = None,
    max_passes: int = 30,
) -> Faces:
    """Flip concave edges whose dent is deeper than ``tol``: for an edge a-b with faces
    (a, b, c) and (b, a, d), when d lies more than ``tol`` above the plane of (a, b, c) (or c
    above (b, a, d)) the other diagonal c-d is outside the surface. With ``feature`` (a mask of
    vertices on corners and sharp edges) only flips to an edge between two feature vertices are
    made: that removes the chamfers across sharp edges the connectivity missed, and leaves the
    small dents of smooth regions (where the convex diagonal would be a long sliver) alone."""
    F = np.array(F, dtype=np.int64)
    P = [tuple(p) for p in np.asarray(V, dtype=float).tolist()]
    feat = None if feature is None else np.asarray(feature, dtype=bool).tolist()

    def want(a: int, b: int, c: int, d: int) -> bool:
        if feat is not None and not (feat[c] and feat[d]):
            return False
        pa, pb, pc, pd = P[a], P[b], P[c], P[d]
        h1 = _dot(_unit_normal(pa, pb, pc), _sub(pd, pa))
        h2 = _dot(_unit_normal(pb, pa, pd), _sub(pc, pa))
        return max(h1, h2) > tol

    c0 = tuple(float(x) for x in center)
    for _ in range(max_passes):
        if _flip_pass(P, F, c0, want) == 0:
            break
    return F


def remesh_convex(points: ArrayLike, h: float, seed: int = 0) -> tuple[Array, Faces]:
    """Even closed triangulation, edges about ``h``, of the convex hull of ``points``.

    Hull → corners, sharp-edge samples and random surface samples → Poisson-disk thinning
    (corners all kept, edge samples at ``>= 0.45 h``, surface samples ``>= 0.75 h`` from any
    kept point; every kept point lies on the hull's surface) → connectivity from the
    directions seen from the hull's centroid (:func:`star_triangulation`) → flips of concave
    edges deeper than ``0.02 h`` onto feature points (:func:`convexity_flips`: chamfers
    across sharp edges) →
    Delaunay edge flips that dent the surface by at most ``0.05 h`` (:func:`delaunay_flips`)."""
    H = hull(points)
    corners, edge_pts = feature_points(H, h)
    r = 0.75 * h
    surf = sample_surface(H.vertices, H.faces, density=12.0 / (r * r), seed=seed)
    kept = poisson_select([corners, edge_pts], [0.0, 0.45 * h])
    n_feature = len(kept)
    kept = poisson_select([kept, surf], [0.0, r])
    feature = np.arange(len(kept)) < n_feature
    center = _volume_centroid(H.vertices, H.faces)
    F = star_triangulation(kept, center)
    F = convexity_flips(kept, F, center, tol=0.02 * h, feature=feature)
    F = delaunay_flips(kept, F, center, max_dent=0.05 * h)
    return kept, F


def _volume_centroid(V: Array, F: Faces) -> Array:
    """Centroid of the solid enclosed by a closed outward mesh."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    return ((a + b + c) / 4.0 * vol[:, None]).sum(axis=0) / vol.sum()
