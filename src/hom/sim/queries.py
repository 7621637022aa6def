"""Geometry queries between finger bodies and the object (witness points, signed distance).

A finger body may carry several collision geometries (and welded bodies may add more); the
witness pair of the body is the pair of the geometry closest to the object (Methods B:
"the points on each body's surface closest to the other body").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_maximum, _add_reduce = np.maximum, np.add.reduce


@dataclass
class WitnessPair:
    """Closest points (world) and the unit normal from the finger toward the object."""

    distance: float
    p_W1: np.ndarray
    p_W0: np.ndarray
    n_W: np.ndarray


def _as_ids(object_ids) -> tuple:
    """One geometry id or several (an object made of convex parts) as a tuple."""
    return tuple(object_ids) if isinstance(object_ids, list | tuple | set | frozenset) \
        else (object_ids,)


def witness_pair(query, finger_ids, object_ids) -> WitnessPair:
    """Signed distance and witness points between a finger body's geometries and the object
    (one geometry, or the closest of its convex parts)."""
    best = None
    obj = _as_ids(object_ids)
    for gid in finger_ids:
        for oid in obj:
            r = query.ComputeSignedDistancePairClosestPoints(gid, oid)
            if best is None or r.distance < best[0].distance:
                best = (r, gid)
    r, gid = best
    X_WA = query.GetPoseInWorld(r.id_A)
    X_WB = query.GetPoseInWorld(r.id_B)
    p_A = X_WA.multiply(r.p_ACa)
    p_B = X_WB.multiply(r.p_BCb)
    n_BA = np.asarray(r.nhat_BA_W)  # from B toward A
    if r.id_A == gid:  # A = finger, B = object: finger→object normal is -n_BA
        return WitnessPair(float(r.distance), p_A, p_B, -n_BA)
    return WitnessPair(float(r.distance), p_B, p_A, n_BA)


def min_distance(query, ids, object_ids) -> float:
    """The smallest signed distance between any of ``ids`` and the object (any part)."""
    return min(query.ComputeSignedDistancePairClosestPoints(g, o).distance for g in ids
               for o in _as_ids(object_ids))


@dataclass
class ContactPatch:
    """A finger's hydroelastic contact with the object: centre of pressure and size."""

    cop_W: np.ndarray
    normal_W: np.ndarray  # area-weighted face normal, pointing out of the object (toward finger)
    area: float
    n_faces: int
    force_index: float  # ∫ p dA (N), the normal force the pressure field alone implies


def centre_of_pressure(surface, finger_side_is_M: bool) -> ContactPatch:
    """Pressure-weighted centroid of a hydroelastic contact surface's faces (Methods B).

    Through the binding, a surface at a time. The controller reads the same, to rounding, for
    all surfaces at once from the plant's contact message (:mod:`hom.sim.contact_message`,
    4-6x cheaper); this is that path's reference.

    Drake exposes faces, their areas and the pressure field, not the centre of pressure. For a
    linear field on a face the face's mean pressure is its value at the centroid, so
    ``CoP = Σ A_f p(c_f) c_f / Σ A_f p(c_f)``.

    The same arithmetic as :func:`centre_of_pressure_reference`, to the bit: pydrake 1.51 has
    no bulk accessors for a polygon surface (nor for its field), so the three binding calls a
    face (centroid, area, pressure at the centroid) are gathered with ``map`` (no Python
    frame a face) straight into arrays, and the few array operations are ufunc and method
    calls without numpy's Python wrappers (``np.linalg.norm(x)`` is ``sqrt(x.dot(x))``).
    """
    if surface.is_triangle():
        mesh, field = surface.tri_mesh_W(), surface.tri_e_MN()
    else:
        mesh, field = surface.poly_mesh_W(), surface.poly_e_MN()
    n = mesh.num_elements()
    if n == 0:
        return centre_of_pressure_reference(surface, finger_side_is_M)
    faces = range(n)
    # The surface's own face centroid and area are its mesh's, ~20 % cheaper to call.
    cs = list(map(surface.centroid, faces))
    A = np.fromiter(map(surface.area, faces), float, n)
    P = np.fromiter(map(field.EvaluateCartesian, faces, cs), float, n)
    W = A * _maximum(P, 0.0)
    best = int(W.argmax())  # the first face of the largest weight
    wsum, area = float(_add_reduce(W)), float(_add_reduce(A))
    cop = (W @ np.concatenate(cs).reshape(n, 3)) / wsum if wsum > 0 \
        else np.asarray(mesh.centroid(), float)
    # Drake's face normals point out of N into M; orient them out of the object. The normal
    # of the face carrying the most pressure stands for the patch (faces of one patch are
    # nearly coplanar; this saves a binding call per face).
    nrm = np.asarray(mesh.face_normal(best), float)
    nrm = nrm / (math.sqrt(nrm.dot(nrm)) or 1.0)
    if not finger_side_is_M:
        nrm = -nrm
    return ContactPatch(cop, nrm, area, n, wsum)


def centre_of_pressure_reference(surface, finger_side_is_M: bool) -> ContactPatch:
    """:func:`centre_of_pressure` as a plain per-face loop (the reference for tests)."""
    if surface.is_triangle():
        mesh, field = surface.tri_mesh_W(), surface.tri_e_MN()
    else:
        mesh, field = surface.poly_mesh_W(), surface.poly_e_MN()
    n = mesh.num_elements()
    C = np.empty((n, 3))
    W = np.empty(n)
    A = np.empty(n)
    best, best_w = 0, -1.0
    for f in range(n):
        c = mesh.element_centroid(f)
        a = mesh.area(f)
        w = a * max(field.EvaluateCartesian(f, c), 0.0)
        C[f], A[f], W[f] = c, a, w
        if w > best_w:
            best, best_w = f, w
    wsum, area = float(W.sum()), float(A.sum())
    cop = (W @ C) / wsum if wsum > 0 else np.asarray(mesh.centroid(), float)
    nrm = np.asarray(mesh.face_normal(best), float)
    nrm = nrm / (np.linalg.norm(nrm) or 1.0)
    if not finger_side_is_M:
        nrm = -nrm
    return ContactPatch(cop, nrm, float(area), int(n), float(wsum))


def plant_contact_surfaces(contact_results) -> list:
    """The hydroelastic contact surfaces the plant computed for its last step (no new query)."""
    return [contact_results.hydroelastic_contact_info(i).contact_surface()
            for i in range(contact_results.num_hydroelastic_contacts())]


def finger_contact_patches(surfaces, finger_ids: dict[int, set], object_ids) -> dict:
    """Per finger number, the merged contact patch with the object (fingers without contact absent).

    ``surfaces`` are the scene's hydroelastic contact surfaces (from the plant's contact
    results, :func:`plant_contact_surfaces`); a finger body with several geometries in
    contact merges them, weighted by their pressure integrals.
    """
    return contact_patches_by_owner(surfaces, contact_owners(finger_ids), set(_as_ids(object_ids)))


def contact_owners(finger_ids: dict[int, set]) -> dict:
    """Geometry id -> its finger number (``owner`` of :func:`contact_patches_by_owner`), from
    finger number -> its geometry ids."""
    return {gid: k for k, ids in finger_ids.items() for gid in ids}


def contact_patches_by_owner(surfaces, owner: dict, obj: set) -> dict:
    """:func:`finger_contact_patches` with the finger of each geometry id (``owner``,
    :func:`contact_owners`) and the object's geometry ids as a set: what a caller may keep
    while its fingers stay the same."""
    merged: dict[int, list[ContactPatch]] = {}
    for s in surfaces:
        m, n = s.id_M(), s.id_N()
        if m in obj and n in owner:
            k, finger_is_m = owner[n], False
        elif n in obj and m in owner:
            k, finger_is_m = owner[m], True
        else:
            continue
        # Normals point out of N into M: out of the object when the object is N.
        patch = centre_of_pressure(s, finger_side_is_M=finger_is_m)
        merged.setdefault(k, []).append(patch)
    return merge_patches(merged)


def merge_patches(merged: dict[int, list[ContactPatch]]) -> dict[int, ContactPatch]:
    """Per finger number, its patches (one per geometry pair in contact) merged into one,
    weighted by their pressure integrals."""
    out = {}
    for k, patches in merged.items():
        if len(patches) == 1:  # the general merge below on one patch, to the bit
            p = patches[0]
            w = max(p.force_index, 1e-12)
            nrm = w * p.normal_W
            out[k] = ContactPatch((w * p.cop_W) / w, nrm / (math.sqrt(nrm.dot(nrm)) or 1.0),
                                  p.area, p.n_faces, w)
            continue
        w = np.array([max(p.force_index, 1e-12) for p in patches])
        cop = sum(wi * p.cop_W for wi, p in zip(w, patches, strict=True)) / w.sum()
        nrm = sum(wi * p.normal_W for wi, p in zip(w, patches, strict=True))
        nrm = nrm / (np.linalg.norm(nrm) or 1.0)
        out[k] = ContactPatch(cop, nrm, sum(p.area for p in patches),
                              sum(p.n_faces for p in patches), float(w.sum()))
    return out
