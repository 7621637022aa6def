"""Time FingerPlanner.solve (paper eq. 2) for n = 3, 4, 5 joints on random problems.

Problems mix joints inside, near, and outside their limits and large references, so many
solutions have active bounds. Prints a table (n, median us, p99 us, ...) and writes JSON to
stdout, or to --json PATH. Also times the QP build alone and DAQP alone, to show where the
time goes. Not a test: numbers depend on the machine and its load (reported in the JSON).

    .venv/bin/python benchmarks/bench_planner.py [--count 3000] [--json results/bench.json]
"""

from __future__ import annotations

import argparse
import time

import daqp
import numpy as np
from _report import emit, machine

from hom.planner import FingerPlanner, PlannerWeights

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


def bench(n: int, count: int, seed: int) -> dict:
    rng = np.random.default_rng(seed + n)
    weights = PlannerWeights.default()
    problems = random_problems(rng, n, count)
    planners = [FingerPlanner(*lim, DT, weights) for lim, _ in problems]
    for P, (_, args) in zip(planners, problems, strict=True):  # warm-up, as in a control loop
        P.solve(*args)
    clock = time.perf_counter_ns
    t_solve = np.empty(count)
    active = 0
    fallbacks = 0
    for k, (P, (_, args)) in enumerate(zip(planners, problems, strict=True)):
        t0 = clock()
        u = P.solve(*args)
        t_solve[k] = clock() - t0
        fallbacks += P.last_solver != "daqp"
        lo, hi = P.qp(*args)[2:]
        active += bool(np.any((u <= lo) | (u >= hi)))
    # where the time goes: the QP build alone, and DAQP alone on the built QPs
    t_build = np.empty(count)
    qps = []
    for k, (P, (_, args)) in enumerate(zip(planners, problems, strict=True)):
        t0 = clock()
        P._build(*args, None)
        t_build[k] = clock() - t0
        qps.append(P.qp(*args))
    A0 = np.zeros((0, n))
    sense = np.zeros(n, dtype=np.int32)
    t_daqp = np.empty(count)
    for k, (H, f, lo, hi) in enumerate(qps):
        t0 = clock()
        daqp.solve(H, f, A0, hi, lo, sense)
        t_daqp[k] = clock() - t0
    return {
        "n": n,
        "count": count,
        "solve": _stats(t_solve),
        "build_qp": _stats(t_build),
        "daqp_only": _stats(t_daqp),
        "fraction_with_active_bounds": active / count,
        "fallbacks": int(fallbacks),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[3, 4, 5], help="joints per finger")
    ap.add_argument("--count", type=int, default=3000, help="random problems per n")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", metavar="PATH", help="write JSON here instead of stdout")
    a = ap.parse_args(argv)
    rows = [bench(n, a.count, a.seed) for n in a.n]
    print(f"{'n':>2} {'median us':>10} {'p99 us':>8} {'build med':>10} {'daqp med':>9} "
          f"{'active':>7}")
    for r in rows:
        print(f"{r['n']:>2} {r['solve']['median_us']:>10.1f} {r['solve']['p99_us']:>8.1f} "
              f"{r['build_qp']['median_us']:>10.1f} {r['daqp_only']['median_us']:>9.1f} "
              f"{r['fraction_with_active_bounds']:>7.0%}")
    result = {
        "benchmark": "FingerPlanner.solve (paper eq. 2)",
        **machine(),
        "results": rows,
    }
    emit(result, a.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
