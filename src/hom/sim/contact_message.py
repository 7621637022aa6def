"""The plant's hydroelastic contact surfaces in bulk: one serialized message a step.

The controller's centres of pressure (Methods B: the GCF origins in contact come from them)
need every contact polygon's centroid, area and pressure. pydrake 1.51 has no bulk accessor
for a contact surface: through the binding that is three calls a polygon, ~1.5-5 µs each
polygon (0.9-1.2 ms an update for the screwdriver's 630 polygons at best). Drake's own
``ContactResultsToLcmSystem`` writes the same surfaces, in C++, into one LCM message (every
surface's geometry ids, its vertices in the world frame, the pressure at each vertex and the
polygons' vertex lists), and pydrake binds its C++ serializer: the message's bytes cost one
call (0.13-0.15 ms for those 630 polygons, built and serialized), and
:func:`surface_patches`, a compiled kernel, reads them (~0.04 ms).

The arithmetic is that of :func:`hom.sim.queries.centre_of_pressure` (``CoP = Σ A_f p(c_f)
c_f / Σ A_f p(c_f)``, the normal of the face of largest weight) from the vertices: a
polygon's area, centroid and normal from the fan of triangles about its first vertex, and the
pressure at its centroid from the vertex pressures (the field is linear on a face, so it is
the triangles' area-weighted mean of their vertex means). Drake stores the same quantities
computed in another order, so the results agree to rounding (~1e-15 relative,
``tests/sim/test_contact_message.py``), not to the bit.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from drake import lcmt_contact_results_for_viz
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResultsToLcmSystem
from pydrake.systems import lcm as _lcm

from hom.jit import njit, numba
from hom.sim.queries import ContactPatch

__all__ = ["add_contact_message", "message_model", "ContactMessageReader", "ContactOwners",
           "surface_patches", "merge_by_finger", "ROW"]

#: :func:`surface_patches`' row: id_M, id_N (geometry id values), CoP (3), the normal of the
#: face of largest weight (3, out of N into M), area, number of faces, ∫ p dA.
ROW = 11

_FORMAT_ERROR = -1
_BAD_NAME = -2

_U8 = numba.types.Array(numba.uint8, 1, "C", readonly=True)
# byte-swap masks and shifts (LLVM makes one bswap of them)
_M32, _M16, _M8 = np.uint64(0xFFFFFFFF), np.uint64(0x0000FFFF0000FFFF), \
    np.uint64(0x00FF00FF00FF00FF)
_S32, _S16, _S8 = np.uint64(32), np.uint64(16), np.uint64(8)


@njit(cache=True)
def _u32(b, o):
    return (numba.uint32(b[o]) << 24) | (numba.uint32(b[o + 1]) << 16) | \
        (numba.uint32(b[o + 2]) << 8) | numba.uint32(b[o + 3])


@njit(cache=True)
def _i32(b, o):
    v = numba.int64(_u32(b, o))
    return v - 4294967296 if v >= 2147483648 else v


@njit(cache=True)
def _geometry_id(b, o, n):
    """The integer of a default geometry name, ``Id(<n>)`` (n bytes with the final NUL), or -1."""
    if n < 6 or b[o] != 73 or b[o + 1] != 100 or b[o + 2] != 40 or b[o + n - 2] != 41:
        return -1
    v = 0
    for i in range(o + 3, o + n - 2):
        c = b[i]
        if c < 48 or c > 57:
            return -1
        v = v * 10 + (c - 48)
    return v


@njit(numba.int64(_U8, numba.float64[:, ::1]), cache=True, error_model="numpy")
def surface_patches(b, out):
    """Read a serialized ``lcmt_contact_results_for_viz``: one :data:`ROW` of ``out`` per
    hydroelastic contact surface (see :data:`ROW`); return their number.

    Returns -1 if the bytes are not such a message, -2 if a geometry name is not Drake's
    default ``Id(n)``, and ``-(needed rows) - 3`` if ``out`` has too few rows.
    """
    scratch = np.empty(4096, np.uint64)
    nb = b.shape[0]
    # Every length is checked against the buffer before it is read or skipped.
    o = 8 + 8  # fingerprint, timestamp
    if nb < o + 4:
        return _FORMAT_ERROR
    npp = _i32(b, o)
    o += 4
    if npp < 0:
        return _FORMAT_ERROR
    for _ in range(npp):  # point pairs: timestamp, two names, three 3-vectors
        o += 8
        for _s in range(2):
            if o + 4 > nb:
                return _FORMAT_ERROR
            o += 4 + _u32(b, o)
        o += 72
    if o + 4 > nb:
        return _FORMAT_ERROR
    nh = _i32(b, o)
    o += 4
    if nh < 0:
        return _FORMAT_ERROR
    if nh > out.shape[0]:
        return -nh - 3
    ids = np.empty(2, np.int64)
    for h in range(nh):
        for side in range(2):
            if o + 4 > nb:
                return _FORMAT_ERROR
            n = _u32(b, o)
            if o + 4 + n > nb:
                return _FORMAT_ERROR
            ids[side] = _geometry_id(b, o + 4, n)
            if ids[side] < 0:
                return _BAD_NAME
            o += 4 + n
            for _s in range(2):  # body and model names
                if o + 4 > nb:
                    return _FORMAT_ERROR
                o += 4 + _u32(b, o)
            o += 1 + 4  # body unique, collision count
        o += 72  # centroid, force, moment
        if o + 4 > nb:
            return _FORMAT_ERROR
        nq = _i32(b, o)
        o += 4 + 72 * nq
        if nq < 0 or o + 4 > nb:
            return _FORMAT_ERROR
        nv = _i32(b, o)
        o += 4
        ov = o  # vertices (3 doubles each)
        op = o + 24 * nv  # their pressures
        o = op + 8 * nv
        if nv < 0 or o + 4 > nb:
            return _FORMAT_ERROR
        ni = _i32(b, o)
        o += 4
        oi = o
        o += 4 * ni
        if ni < 0 or o > nb:
            return _FORMAT_ERROR
        # the vertices and their pressures as native doubles (the message is big-endian)
        nd = 4 * nv
        if scratch.shape[0] < nd:
            scratch = np.empty(2 * nd, np.uint64)
        raw = b[ov: ov + 8 * nd].view(np.uint64)
        for j in range(nd):
            x = raw[j]
            x = ((x & _M32) << _S32) | ((x >> _S32) & _M32)
            x = ((x & _M16) << _S16) | ((x >> _S16) & _M16)
            scratch[j] = ((x & _M8) << _S8) | ((x >> _S8) & _M8)
        V = scratch[:nd].view(np.float64)  # x, y, z of every vertex, then pressures
        pv = 3 * nv
        wsum = 0.0
        area = 0.0
        cw0 = cw1 = cw2 = 0.0
        ca0 = ca1 = ca2 = 0.0  # area-weighted centroid (the CoP of a surface without pressure)
        best_w = -1.0
        bn0 = bn1 = bn2 = 0.0
        nf = 0
        k = oi
        end = oi + 4 * ni
        while k < end:
            m = _i32(b, k)
            k += 4
            if m < 3 or k + 4 * m > end:
                return _FORMAT_ERROR
            for t in range(m):
                it = _i32(b, k + 4 * t)
                if it < 0 or it >= nv:
                    return _FORMAT_ERROR
            i0 = _i32(b, k)
            x0, y0, z0, p0 = V[3 * i0], V[3 * i0 + 1], V[3 * i0 + 2], V[pv + i0]
            ia = _i32(b, k + 4)
            xa, ya, za, pa = V[3 * ia], V[3 * ia + 1], V[3 * ia + 2], V[pv + ia]
            fa = 0.0
            f0 = f1 = f2 = 0.0
            fp = 0.0
            s0 = s1 = s2 = 0.0
            for t in range(2, m):
                ib = _i32(b, k + 4 * t)
                xb, yb, zb, pb = V[3 * ib], V[3 * ib + 1], V[3 * ib + 2], V[pv + ib]
                ux, uy, uz = xa - x0, ya - y0, za - z0
                vx, vy, vz = xb - x0, yb - y0, zb - z0
                cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
                s0 += cx
                s1 += cy
                s2 += cz
                a = 0.5 * math.sqrt(cx * cx + cy * cy + cz * cz)
                fa += a
                f0 += a * (x0 + xa + xb) / 3.0
                f1 += a * (y0 + ya + yb) / 3.0
                f2 += a * (z0 + za + zb) / 3.0
                fp += a * (p0 + pa + pb) / 3.0
                xa, ya, za, pa = xb, yb, zb, pb
            k += 4 * m
            nf += 1
            if fa <= 0.0:
                continue
            c0, c1, c2 = f0 / fa, f1 / fa, f2 / fa
            w = fa * max(fp / fa, 0.0)
            wsum += w
            area += fa
            cw0 += w * c0
            cw1 += w * c1
            cw2 += w * c2
            ca0 += fa * c0
            ca1 += fa * c1
            ca2 += fa * c2
            if w > best_w:
                best_w = w
                bn0, bn1, bn2 = s0, s1, s2
        r = out[h]
        r[0], r[1] = ids[0], ids[1]
        if wsum > 0.0:
            r[2], r[3], r[4] = cw0 / wsum, cw1 / wsum, cw2 / wsum
        elif area > 0.0:
            r[2], r[3], r[4] = ca0 / area, ca1 / area, ca2 / area
        else:
            r[2] = r[3] = r[4] = 0.0
        nn = math.sqrt(bn0 * bn0 + bn1 * bn1 + bn2 * bn2)
        if nn > 0.0:
            bn0, bn1, bn2 = bn0 / nn, bn1 / nn, bn2 / nn
        r[5], r[6], r[7] = bn0, bn1, bn2
        r[8], r[9], r[10] = area, nf, wsum
    return nh


@njit(numba.void(numba.float64[:, ::1], numba.int64, numba.int64[::1], numba.int64[::1],
                 numba.int64[::1], numba.float64[:, ::1]), cache=True, error_model="numpy")
def merge_by_finger(rows, n, owner_ids, owner_slot, obj_ids, out):
    """Per finger slot, its surfaces with the object merged: ``out[j]`` = CoP (3), normal out
    of the object (3), area, number of faces, ``Σ w`` (0: no contact), each surface weighted
    by ``w = max(∫ p dA, 1e-12)`` (:func:`hom.sim.queries.merge_patches`).

    ``rows[:n]`` are :func:`surface_patches`' rows; geometry ``owner_ids[i]`` belongs to the
    finger in slot ``owner_slot[i]``; ``obj_ids`` are the object's geometries.
    """
    out[:, :] = 0.0
    for i in range(n):
        m, nn = numba.int64(rows[i, 0]), numba.int64(rows[i, 1])
        m_obj = nn_obj = False
        for o in obj_ids:
            m_obj |= o == m
            nn_obj |= o == nn
        slot = -1
        sign = 1.0
        for j in range(owner_ids.shape[0]):
            if m_obj and owner_ids[j] == nn:
                slot, sign = owner_slot[j], -1.0  # the object is M: its normals point into it
                break
            if nn_obj and owner_ids[j] == m:
                slot = owner_slot[j]
                break
        if slot < 0:
            continue
        r = out[slot]
        w = max(rows[i, 10], 1e-12)
        for c in range(3):
            r[c] += w * rows[i, 2 + c]
            r[3 + c] += w * sign * rows[i, 5 + c]
        r[6] += rows[i, 8]
        r[7] += rows[i, 9]
        r[8] += w
    for j in range(out.shape[0]):
        r = out[j]
        if r[8] > 0.0:
            for c in range(3):
                r[c] /= r[8]
            nn_ = math.sqrt(r[3] * r[3] + r[4] * r[4] + r[5] * r[5])
            if nn_ > 0.0:
                for c in range(3, 6):
                    r[c] /= nn_


class ContactOwners:
    """Which finger each geometry belongs to, and the object's geometries, as the kernels
    take them: build once while the fingers stay the same (a command)."""

    def __init__(self, owner: dict[int, int], obj):
        """``owner``: geometry id value (``GeometryId.get_value()``) -> finger number; ``obj``:
        the object's geometry id values."""
        self.fingers = sorted(set(owner.values()))
        slot = {k: j for j, k in enumerate(self.fingers)}
        self.owner_ids = np.array(list(owner), np.int64)
        self.owner_slot = np.array([slot[k] for k in owner.values()], np.int64)
        self.obj_ids = np.array(sorted(obj), np.int64)
        self.merged = np.empty((len(self.fingers), 9))


def _message_system(plant) -> ContactResultsToLcmSystem:
    drake_log = logging.getLogger("drake")  # its note on bodies with several geometries
    level = drake_log.level  # is for viewers
    drake_log.setLevel(logging.ERROR)
    try:
        return ContactResultsToLcmSystem(plant)
    finally:
        drake_log.setLevel(level)


def message_model(plant) -> AbstractValue:
    """A model value of the message (for an input port that reads it)."""
    return _message_system(plant).get_output_port(0).Allocate()


def add_contact_message(builder, plant):
    """Add Drake's ``ContactResultsToLcmSystem`` fed by ``plant``'s contact results; return it.

    Its output is the message :class:`ContactMessageReader` reads (geometries keep Drake's
    default names, ``Id(n)``, which carry their ids).
    """
    system = builder.AddSystem(_message_system(plant))
    system.set_name("hom_contact_message")
    builder.Connect(plant.get_contact_results_output_port(), system.get_input_port(0))
    return system


class ContactMessageReader:
    """Per finger, the merged contact patch with the object, from the message's bytes."""

    def __init__(self, rows: int = 64):
        # pydrake's C++ serializer of the message (bound for its LCM converter systems)
        self._serializer = _lcm._Serializer_[lcmt_contact_results_for_viz]()
        self._out = np.empty((rows, ROW))

    def serialize(self, value) -> bytes:
        """The bytes of the message held by ``value`` (an ``AbstractValue``: the output of
        :func:`add_contact_message`, evaluated in a context that is still alive)."""
        return self._serializer.Serialize(value)

    def rows(self, data: bytes) -> np.ndarray:
        """The :func:`surface_patches` rows of a serialized message."""
        buf = np.frombuffer(data, np.uint8)
        n = surface_patches(buf, self._out)
        if n < -2:  # more surfaces than rows: grow and read again
            self._out = np.empty((-n - 3 + 16, ROW))
            n = surface_patches(buf, self._out)
        if n == _BAD_NAME:
            raise ValueError("contact message: a geometry is not named Id(n); build the "
                             "message system without a SceneGraph (add_contact_message)")
        if n < 0:
            raise ValueError("contact message: the bytes are not an lcmt_contact_results_for_viz")
        return self._out[:n]

    def patches(self, data: bytes, owners: ContactOwners) -> dict[int, ContactPatch]:
        """:func:`hom.sim.queries.contact_patches_by_owner` from a serialized message: per
        finger number in contact with the object, its merged patch."""
        rows = self.rows(data)
        out = owners.merged
        merge_by_finger(self._out, len(rows), owners.owner_ids, owners.owner_slot,
                        owners.obj_ids, out)
        return {k: ContactPatch(r[0:3].copy(), r[3:6].copy(), float(r[6]), int(r[7]),
                                float(r[8]))
                for k, r in zip(owners.fingers, out, strict=True) if r[8] > 0.0}
