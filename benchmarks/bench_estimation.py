"""Time the contact-estimation calls of the 500 Hz loop (paper eqs. 4-6, Methods C-D).

Rows: ``Surface.closest_point`` on an icosphere (1280 triangles), a capped cylinder (1856
triangles), a 10k-triangle non-convex "bumpy sphere" and a three-part capsule, for query points
near the surface (the tracer's snap: within ~1 mm) and anywhere in a box around the body; the
brute-force reference on the smallest mesh; ``Surface.curvature_tensor``; one
``trace_geodesic`` step from a random surface point (face unknown: one extra closest-point
query), from the previous step's output (a chain, as in a loop) and with the face given; one
``ComplementaryFilter.step``; ``roll_slide_gdot``. Prints a table
(median and p99 in us) and writes JSON with --json PATH (stdout otherwise). Not a test: numbers
depend on the machine and its load (the 1-minute load average is in the JSON).

    .venv/bin/python benchmarks/bench_estimation.py [--count 2000] [--json results/est.json]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
from _report import emit, machine, with_allocator

from hom.estimation.filter import ComplementaryFilter
from hom.estimation.geodesic import trace_geodesic, trace_geodesic_face
from hom.estimation.kinematics import roll_slide_gdot
from hom.estimation.surface import (
    Surface,
    capped_cylinder,
    capsule_parts,
    icosphere,
    tangent_basis,
    uv_sphere,
)
from hom.spatial import exp_so3, make_T

DT = 0.002


def bumpy_sphere(radius: float = 0.02, n_lat: int = 70, n_lon: int = 72) -> tuple:
    """UV sphere with a radial bump pattern (non-convex), 2 n_lon (n_lat - 1) triangles."""
    V, F = uv_sphere(1.0, n_lat, n_lon)
    lat = np.arcsin(np.clip(V[:, 2], -1.0, 1.0))
    lon = np.arctan2(V[:, 1], V[:, 0])
    r = radius * (1.0 + 0.08 * np.sin(5 * lon) * np.cos(lat) ** 2 * np.sin(4 * lat + 0.3))
    return V * r[:, None], F


def _stats(t_ns: np.ndarray) -> dict[str, float]:
    us = np.asarray(t_ns) / 1e3
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "mean_us": float(np.mean(us)),
        "min_us": float(np.min(us)),
    }


def _time(fn: Callable[[object], object], args: list, warmup: int = 50) -> dict[str, float]:
    """Time ``fn(a)`` for each ``a`` in ``args`` (one call per sample)."""
    for a in args[:warmup]:
        fn(a)
    clock = time.perf_counter_ns
    t = np.empty(len(args))
    for k, a in enumerate(args):
        t0 = clock()
        fn(a)
        t[k] = clock() - t0
    return _stats(t)


def _queries(s: Surface, rng: np.random.Generator, count: int) -> tuple[list, list]:
    """(near-surface, in-box) query points."""
    faces = rng.integers(0, len(s.faces), count)
    w = rng.dirichlet(np.ones(3), count)
    on = np.einsum("ij,ijk->ik", w, s.vertices[s.faces[faces]])
    near = on + rng.normal(size=(count, 3)) * 5e-4
    lo, hi = s.vertices.min(axis=0), s.vertices.max(axis=0)
    pad = 0.25 * (hi - lo)
    box = rng.uniform(lo - pad, hi + pad, size=(count, 3))
    return list(near), list(box)


def bench(count: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    meshes = {
        "icosphere r=20mm (1280 tris)": Surface(*icosphere(0.02, 3)),
        "capped cylinder r=10mm (1856 tris)": Surface(*capped_cylinder(0.01, 0.04, 32)),
        "bumpy sphere (9936 tris)": Surface(*bumpy_sphere()),
        "capsule, 3 parts (5184 tris)": Surface.from_parts(capsule_parts(0.01, 0.04, 48, 12)),
    }
    rows = []
    for name, s in meshes.items():
        assert name.endswith(f"({len(s.faces)} tris)"), (name, len(s.faces))
        near, box = _queries(s, rng, count)
        rows.append({"name": f"closest_point near, {name}", **_time(s.closest_point, near)})
        rows.append({"name": f"closest_point box,  {name}", **_time(s.closest_point, box)})
    sphere = meshes["icosphere r=20mm (1280 tris)"]
    near, _ = _queries(sphere, rng, max(count // 10, 50))
    rows.append(
        {"name": "closest_point_bruteforce, icosphere", **_time(sphere.closest_point_bruteforce,
                                                                  near, warmup=5)}
    )  # fmt: skip

    # states on the surface: (point, frame, face, geodesic velocity, measured point)
    def states(s: Surface) -> list[tuple]:
        out = []
        for q in _queries(s, rng, count)[0]:
            hit = s.closest_point(q)
            frame = tangent_basis(hit.normal, rng.normal(size=3))
            g = rng.normal(size=2) * 0.03
            meas = s.closest_point(hit.point + rng.normal(size=3) * 1e-3).point
            out.append((hit.point, frame, hit.face, g, meas))
        return out

    for name in ("icosphere r=20mm (1280 tris)", "bumpy sphere (9936 tris)"):
        s = meshes[name]
        st = states(s)
        rows.append(
            {"name": f"curvature_tensor, {name}",
             **_time(lambda a, s=s: s.curvature_tensor(a[0], a[2], a[1]), st)}
        )  # fmt: skip
        rows.append(
            {"name": f"trace_geodesic (one step, dt=2ms), {name}",
             **_time(lambda a, s=s: trace_geodesic(s, a[0], a[1], a[3], DT), st)}
        )  # fmt: skip
        rows.append(
            {"name": f"trace_geodesic_face (face known), {name}",
             **_time(lambda a, s=s: trace_geodesic_face(s, a[0], a[1], a[3], DT, a[2]), st)}
        )  # fmt: skip
        chain = {"p": st[0][0], "frame": st[0][1]}

        def chained(a: tuple, s: Surface = s, c: dict = chain) -> None:
            c["p"], c["frame"] = trace_geodesic(s, c["p"], c["frame"], a[3], DT)

        rows.append({"name": f"trace_geodesic, chained steps, {name}", **_time(chained, st)})
        f = ComplementaryFilter(s, 5.0, 50.0, 0.01)

        def step(a: tuple, f: ComplementaryFilter = f) -> None:
            f.p_BC, f.frame, f.face = a[0], a[1], a[2]
            f.step(a[3], a[4], DT)

        rows.append({"name": f"ComplementaryFilter.step, {name}", **_time(step, st)})

    def rs_problem() -> tuple:
        K0 = np.diag(rng.uniform(0.0, 100.0, 2))
        K1 = np.eye(2) * rng.uniform(20.0, 200.0)
        flip = np.diag([-1.0, 1.0, -1.0])
        T = make_T(flip @ exp_so3(np.array([rng.uniform(-3, 3), 0.0, 0.0])), np.zeros(3))
        return K0, K1, T, rng.normal(size=2), rng.normal(size=2) * 0.01

    probs = [rs_problem() for _ in range(count)]
    rows.append({"name": "roll_slide_gdot", **_time(lambda a: roll_slide_gdot(*a), probs)})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=2000, help="samples per row")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", metavar="PATH", help="write JSON here instead of stdout")
    a = ap.parse_args(argv)
    rows = bench(a.count, a.seed)
    width = max(len(r["name"]) for r in rows)
    print(f"{'call':<{width}} {'median us':>10} {'p99 us':>8}")
    for r in rows:
        print(f"{r['name']:<{width}} {r['median_us']:>10.1f} {r['p99_us']:>8.1f}")
    result = {
        "benchmark": "contact estimation (paper eqs. 4-6)",
        **machine(),
        "count": a.count,
        "results": rows,
    }
    emit(result, a.json)
    return 0


if __name__ == "__main__":
    with_allocator()
    raise SystemExit(main())
