"""Speed of every experiment on every hand, headless: a table and JSON.

    .venv/bin/python benchmarks/bench_experiments.py [--hands custom_a wuji] \
        [--experiments free-motion pinch-twist] [--repeats 3] [--json out.json]

Per run: real-time factor (sim time / wall time) of the whole run and of its contact phases
(updates where a commanded finger touches the object), the controller's share of wall time,
the median and p99 time of one controller update (all fingers; all updates, and the updates
in contact), of one planner solve per
finger, of the GCF computation per finger (frames, contact patches, estimation: the
signed-distance queries it runs are not counted, wherever they run), of the update's
signed-distance queries (the witness pairs, all fingers), and the number of hydroelastic
contact polygons between fingers and object. With ``--repeats N`` the median of N runs is
reported.
Not a test: it measures.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _report import emit, machine, with_allocator

from hom.cli import EXPERIMENTS
from hom.hands.search import builtin_hand_names, load_hand, locate_description


def measure(experiment: str, hand: str) -> dict:
    """Run one experiment on one hand and summarize its timing log."""
    mod = importlib.import_module(EXPERIMENTS[experiment])
    cfg = load_hand(hand)
    captured = {}
    import hom.sim.runner as runner

    original = runner.Run.close

    def keep(self):  # capture the log before the run is released
        captured["log"] = self.controller.log
        original(self)

    runner.Run.close = keep
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            res = mod.run(cfg, Path(tmp), progress=False)
            total_wall = time.perf_counter() - t0
    finally:
        runner.Run.close = original
    log = captured["log"]
    upd = np.array([x.update_s for x in log])
    per_solve = np.array([x.solve_s / x.n_solves for x in log if x.n_solves])
    # (a witness pair is computed once an update, where it is first asked for: by a phase
    # condition or in the GCF step, so its queries are counted apart)
    per_gcf = np.array([(x.gcf_s - x.witness_gcf_s) / x.n_solves for x in log if x.n_solves])
    witness = np.array([x.witness_s for x in log])
    contact = [i for i, x in enumerate(log) if any(x.contact.values())]
    rtf_contact = None
    if len(contact) > 10:
        # Contiguous contact stretches: sim time over wall time between their updates.
        sim_t = wall_t = 0.0
        for a, b in zip(contact[:-1], contact[1:], strict=True):
            if b == a + 1:
                sim_t += log[b].t - log[a].t
                wall_t += log[b].wall - log[a].wall
        rtf_contact = sim_t / wall_t if wall_t > 0 else None
    polys = np.array([x.n_polygons for x in log if x.n_polygons])
    upd_contact = upd[contact] if contact else np.zeros(0)

    def q(a, p):
        return float(np.percentile(a, p) * 1e6) if a.size else None

    return {
        "experiment": experiment, "hand": hand, "success": res.success,
        "sim_time_s": res.sim_time_s, "wall_time_s": res.wall_time_s,
        "rtf": res.real_time_factor, "rtf_contact": rtf_contact,
        "build_and_write_s": total_wall - res.wall_time_s,
        "controller_share": float(upd.sum() / res.wall_time_s),
        "update_median_us": q(upd, 50), "update_p99_us": q(upd, 99),
        "update_contact_median_us": q(upd_contact, 50),
        "update_contact_p99_us": q(upd_contact, 99),
        "solve_median_us": q(per_solve, 50), "solve_p99_us": q(per_solve, 99),
        "gcf_median_us": q(per_gcf, 50), "gcf_p99_us": q(per_gcf, 99),
        "witness_median_us": q(witness, 50), "witness_p99_us": q(witness, 99),
        "contact_polygons_median": float(np.median(polys)) if polys.size else 0.0,
        "contact_polygons_max": int(polys.max()) if polys.size else 0,
    }


def median_of(runs: list[dict]) -> dict:
    out = dict(runs[0])
    for k, v in runs[0].items():
        if isinstance(v, float) or v is None:
            vals = [r[k] for r in runs if r[k] is not None]
            out[k] = float(np.median(vals)) if vals else None
    out["success"] = all(r["success"] for r in runs)
    out["repeats"] = len(runs)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--hands", nargs="*", default=None)
    p.add_argument("--experiments", nargs="*", default=list(EXPERIMENTS))
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)
    hands = a.hands or [h for h in builtin_hand_names()
                        if locate_description(load_hand(h)).path or
                        locate_description(load_hand(h)).generated]
    rows = []
    for exp in a.experiments:
        for hand in hands:
            runs = [measure(exp, hand) for _ in range(a.repeats)]
            rows.append(median_of(runs))
            r = rows[-1]
            print(f"{exp:<12} {hand:<9} ok={r['success']!s:<5} rtf={r['rtf']:.2f} "
                  f"contact_rtf={r['rtf_contact'] or float('nan'):.2f} "
                  f"ctrl={r['controller_share']:.0%} upd={r['update_median_us']:.0f}/"
                  f"{r['update_p99_us']:.0f}us in_contact="
                  f"{r['update_contact_median_us'] or 0:.0f}/"
                  f"{r['update_contact_p99_us'] or 0:.0f}us "
                  f"solve={r['solve_median_us'] or 0:.0f}us "
                  f"gcf={r['gcf_median_us'] or 0:.0f}us "
                  f"witness={r['witness_median_us'] or 0:.0f}us "
                  f"polys={r['contact_polygons_median']:.0f}",
                  flush=True)
    emit({"benchmark": "experiments, headless", **machine(), "results": rows},
         str(a.json) if a.json else None)
    return 0


if __name__ == "__main__":
    with_allocator()
    sys.exit(main())
