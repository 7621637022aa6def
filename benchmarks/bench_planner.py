"""Time FingerPlanner.solve (paper eq. 2) for n = 3, 4, 5 joints on random problems.

Problems mix joints inside, near, and outside their limits and large references, so many
solutions have active bounds. Prints a table (n, median us, p99 us, ...) and writes JSON to
stdout, or to --json PATH. Also times, to show where the time goes: the bare compiled kernel
(dispatch + QP build + active set, no Python wrapper), DAQP alone on the same QPs (the former
solver, now the fallback), and the per-finger preparation the controller does in numpy before
each call (two adjoints, ``A = Ad1 J1[:, v_idx]``, ``b = -Ad0 V0``, the anti-windup clamp,
``theta[hand_pos]``). ``--compile`` also times the kernels' compile (empty numba cache) and
load (cached) in fresh interpreters. Not a test: numbers depend on the machine and its load
(reported in the JSON); the medians are over ``--count`` problems, ``--repeats`` times.

    .venv/bin/python benchmarks/bench_planner.py [--count 3000] [--compile] [--json PATH]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import daqp
import numpy as np
from _report import emit, machine, with_allocator

from hom import planner_kernel
from hom.planner import FingerPlanner, PlannerWeights, clamp_separation
from hom.spatial import adjoint, exp_twist

DT = 0.002


def random_problems(rng: np.random.Generator, n: int, count: int) -> list[tuple]:
    """(planner limits, solve arguments) for ``count`` random fingers with n joints."""
    scale = np.array([1, 1, 1, 0.05, 0.05, 0.05])[:, None]
    out = []
    for i in range(count):
        kind = i % 4
        A = rng.standard_normal((6, n)) * scale
        b = rng.standard_normal(6) * np.array([0.5, 0.5, 0.5, 0.02, 0.02, 0.02])
        v_ref = rng.standard_normal(6) * np.array([0.7, 0.7, 0.7, 0.02, 0.02, 0.02])
        th_min = rng.uniform(-1.5, -0.2, n)
        th_max = rng.uniform(0.2, 1.5, n)
        u_max = rng.uniform(0.5, 3.0, n)
        th = rng.uniform(th_min, th_max)
        if kind == 1:  # near the limits
            at = rng.integers(0, 3, n)
            margin = rng.uniform(0, 2 * DT * u_max)
            th = np.where(at == 0, th_min + margin, np.where(at == 2, th_max - margin, th))
        elif kind == 2:  # large references: velocity limits bind
            v_ref = v_ref * 20
        elif kind == 3:  # some joints outside their limits
            th = th + rng.choice([-1, 0, 1], n) * rng.uniform(0.0, 0.1, n)
        th_h = rng.uniform(th_min, th_max)
        out.append(((th_min, th_max, u_max), (A, b, v_ref, th, th_h)))
    return out


def _stats(t_ns: np.ndarray) -> dict[str, float]:
    us = t_ns / 1e3
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "mean_us": float(np.mean(us)),
        "min_us": float(np.min(us)),
    }


def _controller_prep(rng: np.random.Generator, n: int, count: int) -> np.ndarray:
    """Times (ns) of the controller's per-finger numpy work before ``planner.solve``."""
    nv = 22  # a hand's velocity count (palm 6 + fingers), as in the plant's Jacobian
    clock = time.perf_counter_ns
    out = np.empty(count)
    for k in range(count):
        T1 = exp_twist(rng.standard_normal(6))
        T0 = exp_twist(rng.standard_normal(6))
        J1 = rng.standard_normal((6, nv))
        v_idx = np.sort(rng.choice(nv, n, replace=False))
        hand_pos = v_idx - 6
        theta_all = rng.standard_normal(nv - 6)
        V0, v_ref = rng.standard_normal(6), rng.standard_normal(6)
        t0 = clock()
        Ad1 = adjoint(T1)
        Ad0 = adjoint(T0)
        A = Ad1 @ J1[:, v_idx]
        b = -Ad0 @ V0
        v = clamp_separation(v_ref, 0.001, 0.002)
        theta = theta_all[hand_pos]
        out[k] = clock() - t0
        del A, b, v, theta
    return out


def bench(n: int, count: int, seed: int, repeats: int) -> dict:
    rng = np.random.default_rng(seed + n)
    weights = PlannerWeights.default()
    problems = random_problems(rng, n, count)
    planners = [FingerPlanner(*lim, DT, weights) for lim, _ in problems]
    for P, (_, args) in zip(planners, problems, strict=True):  # warm-up, as in a control loop
        P.solve(*args)
    clock = time.perf_counter_ns
    t_solve = np.empty((repeats, count))
    active = 0
    fallbacks = 0
    for r in range(repeats):
        for k, (P, (_, args)) in enumerate(zip(planners, problems, strict=True)):
            t0 = clock()
            u = P.solve(*args)
            t_solve[r, k] = clock() - t0
            if r == 0:
                fallbacks += P.last_solver != "active_set"
                lo, hi = P.qp(*args)[2:]
                tol = 1e-9 * (1.0 + np.abs(u))
                active += bool(np.any((u <= lo + tol) | (u >= hi - tol)))
    # the bare kernel: no Python wrapper, preallocated output
    kernel = planner_kernel.solve_eq2
    t_kernel = np.empty((repeats, count))
    u = np.empty(n)
    for r in range(repeats):
        for k, (P, (_, args)) in enumerate(zip(planners, problems, strict=True)):
            data = P._data(None)
            t0 = clock()
            kernel(*args, data, u)
            t_kernel[r, k] = clock() - t0
    # DAQP alone on the same QPs (the former solver, now the fallback)
    qps = [P.qp(*args) for P, (_, args) in zip(planners, problems, strict=True)]
    A0 = np.zeros((0, n))
    sense = np.zeros(n, dtype=np.int32)
    t_daqp = np.empty((repeats, count))
    for r in range(repeats):
        for k, (H, f, lo, hi) in enumerate(qps):
            t0 = clock()
            daqp.solve(H, f, A0, hi, lo, sense)
            t_daqp[r, k] = clock() - t0
    t_prep = _controller_prep(rng, n, count)
    return {
        "n": n,
        "count": count,
        "repeats": repeats,
        "solve": _stats(t_solve.ravel()),
        "kernel_only": _stats(t_kernel.ravel()),
        "daqp_only": _stats(t_daqp.ravel()),
        "controller_prep": _stats(t_prep),
        "fraction_with_active_bounds": active / count,
        "fallbacks": int(fallbacks),
    }


def compile_times() -> dict[str, float]:
    """Seconds to import hom.planner_kernel in a fresh interpreter: empty numba cache (compile),
    then the same cache again (load), and numba's own import for reference."""
    code = "import time; t = time.perf_counter(); import {mod}; print(time.perf_counter() - t)"
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for key, mod in (("numba_import_s", "numba"), ("compile_cold_s", "hom.planner_kernel"),
                         ("load_cached_s", "hom.planner_kernel")):
            res = subprocess.run([sys.executable, "-c", code.format(mod=mod)], env=env,
                                 capture_output=True, text=True, check=True)
            out[key] = float(res.stdout.strip())
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[3, 4, 5], help="joints per finger")
    ap.add_argument("--count", type=int, default=3000, help="random problems per n")
    ap.add_argument("--repeats", type=int, default=3, help="timed passes over the problems")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--compile", action="store_true", help="also time compile and cache load")
    ap.add_argument("--json", metavar="PATH", help="write JSON here instead of stdout")
    a = ap.parse_args(argv)
    rows = [bench(n, a.count, a.seed, a.repeats) for n in a.n]
    print(f"{'n':>2} {'median us':>10} {'p99 us':>8} {'kernel med':>11} {'daqp med':>9} "
          f"{'ctrl prep':>10} {'active':>7} {'fallbk':>7}")
    for r in rows:
        print(f"{r['n']:>2} {r['solve']['median_us']:>10.1f} {r['solve']['p99_us']:>8.1f} "
              f"{r['kernel_only']['median_us']:>11.1f} {r['daqp_only']['median_us']:>9.1f} "
              f"{r['controller_prep']['median_us']:>10.1f} "
              f"{r['fraction_with_active_bounds']:>7.0%} {r['fallbacks']:>7}")
    result = {
        "benchmark": "FingerPlanner.solve (paper eq. 2)",
        **machine(),
        "results": rows,
    }
    if a.compile:
        result["compile"] = compile_times()
        print("compile (s): " + ", ".join(f"{k} {v:.2f}" for k, v in result["compile"].items()))
    emit(result, a.json)
    return 0


if __name__ == "__main__":
    with_allocator()
    raise SystemExit(main())
