"""Collision meshes sized by what contact needs.

Drake represents a compliant hydroelastic ``Mesh`` by its convex hull, and the cost of
hydroelastic contact follows the number of faces of the shapes in contact. A vendor's
full-resolution link mesh (tens of thousands of triangles, several meshes per link) is
replaced by one convex hull per link with at most ``max_vertices`` vertices, chosen by
farthest-point sampling of the exact hull's vertices, so the shape keeps its extremities.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull

from hom.errors import HomError

MAX_HULL_VERTICES = 64


def load_vertices(path: Path, scale: np.ndarray) -> np.ndarray:
    """The vertices of a mesh file (OBJ, STL, DAE, PLY), scaled."""
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for bad files
        raise HomError(f"{path}: cannot read mesh ({e}); re-export it as OBJ or STL") from None
    V = np.asarray(mesh.vertices, float)
    if V.size == 0:
        raise HomError(f"{path}: mesh has no vertices")
    return V * scale


def farthest_points(P: np.ndarray, k: int) -> np.ndarray:
    """``k`` points of ``P`` chosen by farthest-point sampling (deterministic)."""
    if len(P) <= k:
        return P
    c = P.mean(axis=0)
    idx = [int(np.argmax(((P - c) ** 2).sum(axis=1)))]
    d = ((P - P[idx[0]]) ** 2).sum(axis=1)
    for _ in range(k - 1):
        i = int(np.argmax(d))
        idx.append(i)
        d = np.minimum(d, ((P - P[i]) ** 2).sum(axis=1))
    return P[idx]


def simplified_hull(points: np.ndarray, max_vertices: int = MAX_HULL_VERTICES):
    """A convex hull with at most ``max_vertices`` vertices: ``(V, F)``, faces outward CCW."""
    try:
        hull = ConvexHull(points)
    except Exception as e:
        raise HomError(f"cannot build a convex hull of {len(points)} points ({e})") from None
    V = farthest_points(points[hull.vertices], max_vertices)
    hull = ConvexHull(V)
    V = V[hull.vertices]
    hull = ConvexHull(V)
    F = hull.simplices.copy()
    c = V.mean(axis=0)
    for i, (a, b, d) in enumerate(F):
        n = np.cross(V[b] - V[a], V[d] - V[a])
        if n @ (V[a] - c) < 0:
            F[i] = (a, d, b)
    return V, F


def write_obj(path: Path, V: np.ndarray, F: np.ndarray) -> None:
    """An OBJ with per-vertex normals (Drake's renderer requires normals)."""
    c = V.mean(axis=0)
    N = V - c
    N /= np.linalg.norm(N, axis=1, keepdims=True) + 1e-12
    lines = [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in V]
    lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in N]
    lines += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {d + 1}//{d + 1}" for a, b, d in F]
    path.write_text("\n".join(lines) + "\n")
