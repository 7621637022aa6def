"""Signed distance of the shape pairs a hand meets, Drake's query against the compiled GJK / EPA.

For each pair (a capsule fingertip, a vendor link's 64-vertex hull, a box, a sphere against a
cylinder, a 200-vertex hull like a screwdriver part, a box) and random poses (about half of
them overlapping): the median time of one call from Python (Drake's
``ComputeSignedDistancePairClosestPoints`` through the binding; the kernel through numba's
dispatch, as the controller calls them), and the largest difference of distance, normal and
witness points between the two. Where the exact distance is known (a capsule or a sphere
against a cylinder or a box, from point distances along the capsule's segment) each one's error
from it is printed too. Not a test: the times depend on the machine and its load (in the
JSON).

    .venv/bin/python benchmarks/bench_distance.py [--poses 400] [--json PATH]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh
from _report import emit, machine, with_allocator
from pydrake.common.eigen_geometry import Quaternion
from pydrake.geometry import (
    Box,
    Capsule,
    Convex,
    Cylinder,
    FramePoseVector,
    GeometryFrame,
    GeometryInstance,
    ProximityProperties,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from hom.geometry.convex_distance import STATUS_OK, shape_from_drake, signed_distance

I4 = np.eye(4)


def _exact(kind_a, shape_a, X_a, shape_b):
    """The exact signed distance of a sphere or capsule (pose X_a) from a cylinder or box at
    the origin, from exact point distances along the core (apart only), else None."""
    if isinstance(shape_b, Cylinder):
        R, h = shape_b.radius(), shape_b.length() / 2

        def point(P):
            dr, dz = np.hypot(P[:, 0], P[:, 1]) - R, np.abs(P[:, 2]) - h
            return np.where((dr <= 0) & (dz <= 0), np.maximum(dr, dz),
                            np.hypot(np.maximum(dr, 0), np.maximum(dz, 0)))
    elif isinstance(shape_b, Box):
        half = np.asarray(shape_b.size()) / 2

        def point(P):
            q = np.abs(P) - half
            return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
    else:
        return None
    if kind_a == "sphere":
        core = np.zeros((1, 3))
        r = shape_a.radius()
    elif kind_a == "capsule":
        t = np.linspace(-0.5, 0.5, 40001)[:, None] * shape_a.length()
        core = np.hstack([np.zeros((len(t), 2)), t])
        r = shape_a.radius()
    else:
        return None
    d = float(point(core @ X_a[:3, :3].T + X_a[:3, 3]).min() - r)
    return d if d > 1e-4 else None


def _hull(rng, n, scale, path) -> Convex:
    trimesh.convex.convex_hull(rng.normal(size=(n, 3)) * scale).export(path)
    return Convex(str(path))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=20, help="timed calls per pose")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    with_allocator()
    rng = np.random.default_rng(0)
    tmp = Path(tempfile.mkdtemp(prefix="hom-bench-distance-"))
    shapes = {"capsule": Capsule(0.008, 0.03), "sphere": Sphere(0.01),
              "hull64": _hull(rng, 64, 0.01, tmp / "h64.obj"),
              "hull200": _hull(rng, 200, 0.015, tmp / "h200.obj"),
              "box": Box(0.03, 0.02, 0.05), "cylinder": Cylinder(0.02, 0.1)}
    pairs = [("capsule", "cylinder"), ("hull64", "cylinder"), ("sphere", "cylinder"),
             ("capsule", "hull200"), ("hull64", "hull200"), ("capsule", "box"),
             ("box", "cylinder")]
    b = DiagramBuilder()
    sg = b.AddSystem(SceneGraph())
    src = sg.RegisterSource("bench")
    ids = {}
    for name, s in shapes.items():
        fr = sg.RegisterFrame(src, GeometryFrame(name))
        g = sg.RegisterGeometry(src, fr, GeometryInstance(RigidTransform(), s, name))
        sg.AssignRole(src, g, ProximityProperties())
        ids[name] = (fr, g)
    diagram = b.Build()
    sgc = sg.GetMyContextFromRoot(diagram.CreateDefaultContext())
    rows = []
    for A, B in pairs:
        sa, sb = shape_from_drake(shapes[A]), shape_from_drake(shapes[B])
        pa, pb = sa.params, sb.params
        t_drake, t_ours, dd, dn, dp, e_drake, e_ours = [], [], [], [], [], [], []
        apart = overlapping = failed = 0
        out = np.empty(10)
        for _ in range(args.poses):
            q = rng.normal(size=4)
            X = RigidTransform(RotationMatrix(Quaternion(q / np.linalg.norm(q))),
                               rng.normal(size=3) * 0.02)
            fpv = FramePoseVector()
            for name, (fr, _) in ids.items():
                far = RigidTransform([1.0 + 0.2 * len(rows) + 0.05 * len(name), 1.0, 1.0])
                fpv.set_value(fr, X if name == A else RigidTransform() if name == B else far)
            sg.get_source_pose_port(src).FixValue(sgc, fpv)
            query = sg.get_query_output_port().Eval(sgc)
            ga, gb = ids[A][1], ids[B][1]
            t0 = time.perf_counter()
            for _ in range(args.repeats):
                r = query.ComputeSignedDistancePairClosestPoints(ga, gb)
            t_drake.append((time.perf_counter() - t0) / args.repeats)
            Xa = X.GetAsMatrix4()
            t0 = time.perf_counter()
            for _ in range(args.repeats):
                st = signed_distance(sa.kind, sa.V, pa, Xa, I4, sb.kind, sb.V, pb, I4, I4, out)
            t_ours.append((time.perf_counter() - t0) / args.repeats)
            if st != STATUS_OK:
                failed += 1
                continue
            pA = query.GetPoseInWorld(r.id_A).multiply(r.p_ACa)
            pB = query.GetPoseInWorld(r.id_B).multiply(r.p_BCb)
            nh = np.asarray(r.nhat_BA_W)
            if r.id_A != ga:
                pA, pB, nh = pB, pA, -nh
            apart += r.distance > 0
            overlapping += r.distance <= 0
            dd.append(abs(out[0] - r.distance))
            dn.append(float(np.arccos(np.clip(out[7:10] @ nh, -1.0, 1.0))))
            dp.append(max(np.linalg.norm(out[1:4] - pA), np.linalg.norm(out[4:7] - pB)))
            exact = _exact(A, shapes[A], Xa, shapes[B])
            if exact is not None:
                e_drake.append(abs(r.distance - exact))
                e_ours.append(abs(out[0] - exact))
        rows.append({
            "pair": f"{A}-{B}", "apart": int(apart), "overlapping": int(overlapping),
            "left_to_drake": failed,
            "drake_median_us": float(np.median(t_drake) * 1e6),
            "kernel_median_us": float(np.median(t_ours) * 1e6),
            "max_abs_distance_difference_m": float(max(dd)),
            "max_normal_difference_rad": float(max(dn)),
            "median_witness_difference_m": float(np.median(dp)),
            "exact_cases": len(e_ours),
            "drake_max_error_m": float(max(e_drake)) if e_drake else None,
            "kernel_max_error_m": float(max(e_ours)) if e_ours else None,
        })
    print(f"{'pair':18s} {'apart':>5s} {'over':>5s} {'left':>4s} {'drake us':>9s} "
          f"{'kernel us':>9s} {'max |dd| m':>10s} {'max dn rad':>10s} {'exact':>5s} "
          f"{'drake err':>9s} {'kernel err':>10s}")
    for r in rows:
        ex = (f"{r['drake_max_error_m']:9.1e} {r['kernel_max_error_m']:10.1e}"
              if r["exact_cases"] else f"{'-':>9s} {'-':>10s}")
        print(f"{r['pair']:18s} {r['apart']:5d} {r['overlapping']:5d} {r['left_to_drake']:4d} "
              f"{r['drake_median_us']:9.1f} {r['kernel_median_us']:9.1f} "
              f"{r['max_abs_distance_difference_m']:10.1e} "
              f"{r['max_normal_difference_rad']:10.1e} {r['exact_cases']:5d} {ex}")
    emit({"machine": machine(), "poses": args.poses, "pairs": rows}, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
