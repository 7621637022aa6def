"""Time one HomController update (DESIGN "The pipeline", paper Methods B-D) in simulation.

Per hand (custom_a: 3 fingers; custom_b, wuji: 5) and scenario, a short simulation runs and
the controller's own clock (``StepLog.update_s``: the whole update, from reading the state to
writing the torques) is collected for the updates of interest:

* ``free``: experiment 1's timeline (finger 2 free, doublets on each twist component, finger
  2 watched for clearance), no contact; the updates after the settle phase.
* ``free_all``: every finger free with a zero reference (no contact), the updates after a
  0.2 s settle: the per-finger work times the hand's finger count.
* ``pinch``: experiment 2's pick (fingers 1 and 2 close, squeeze, lift), the updates with
  both fingers in contact (hydroelastic patches, contact estimation, impedance).

The machine is shared (2 cores): the cells are run round-robin ``--repeats`` times, so load
spikes hit every cell alike; the table gives the median and p99 over all samples of a cell
and the range of the per-repeat medians. Prints the table and writes JSON (``--json PATH``,
else stdout). Not a test: the numbers depend on the machine and its load (in the JSON).

    HOM_HAND_PATH=... .venv/bin/python benchmarks/bench_controller.py [--repeats 3] [--json P]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _report import emit, machine, with_allocator

from hom.commands import Command, FingerCommand, Phase, Timeline
from hom.experiments import free_motion, pinch_twist
from hom.hands.search import load_hand
from hom.sim.runner import advance, build_run

HANDS = ("custom_a", "custom_b", "wuji")
SCENARIOS = ("free", "free_all", "pinch")
FREE_S = 1.0  # seconds of free motion timed after the settle phase
PINCH_CONTACT_S = 0.6  # seconds simulated after both pinch fingers touch (at most)


def _free(cfg):
    tl = free_motion.timeline()
    r = build_run(cfg, tl, watch_fingers=(free_motion.FINGER,))
    advance(r, free_motion.SETTLE_S + FREE_S, progress=False)
    return r, [x for x in r.controller.log if x.t >= free_motion.SETTLE_S - 1e-9]


def _free_all(cfg):
    n = len(cfg.fingers)
    cmd = Command(fingers={k: FingerCommand("free") for k in range(1, n + 1)})
    tl = Timeline([Phase("settle", Command(), 0.2), Phase("free", cmd, FREE_S)])
    r = build_run(cfg, tl)
    advance(r, 0.2 + FREE_S, progress=False)
    return r, [x for x in r.controller.log if x.phase == "free"]


def _pinch(cfg):
    tl = Timeline(pinch_twist.pick_phases(cfg))
    r = build_run(cfg, tl, align_object_to_pinch=pinch_twist.PAIR)
    pair = pinch_twist.PAIR
    touched = lambda x: all(x.contact.get(k, False) for k in pair)  # noqa: E731
    t_touch = None
    while r.simulator.get_context().get_time() < tl.total_duration - 1e-9:
        advance(r, r.simulator.get_context().get_time() + 0.1, progress=False)
        log = r.controller.log
        if t_touch is None and log and any(touched(x) for x in log[-50:]):
            t_touch = next(x.t for x in log if touched(x))
        if t_touch is not None and log[-1].t >= t_touch + PINCH_CONTACT_S:
            break
    return r, [x for x in r.controller.log if touched(x)]


RUNNERS = {"free": _free, "free_all": _free_all, "pinch": _pinch}


def run_cell(hand: str, scenario: str) -> dict:
    """One simulation: the timed updates' durations (s) and what they did."""
    cfg = load_hand(hand)
    t0 = time.perf_counter()
    r, log = RUNNERS[scenario](cfg)
    wall = time.perf_counter() - t0
    r.close()
    return {
        "update_s": np.array([x.update_s for x in log]),
        "solves": float(np.mean([x.n_solves for x in log])) if log else 0.0,
        "polygons": float(np.mean([x.n_polygons for x in log])) if log else 0.0,
        "wall_s": wall,
    }


def summarize(samples: list[dict]) -> dict:
    """Median and p99 over all samples of a cell (ms), and the per-repeat medians."""
    allu = np.concatenate([s["update_s"] for s in samples]) * 1e3
    meds = [float(np.median(s["update_s"]) * 1e3) for s in samples if s["update_s"].size]
    return {
        "updates": int(allu.size),
        "median_ms": float(np.median(allu)) if allu.size else float("nan"),
        "p99_ms": float(np.percentile(allu, 99)) if allu.size else float("nan"),
        "mean_ms": float(np.mean(allu)) if allu.size else float("nan"),
        "repeat_medians_ms": meds,
        "solves_per_update": samples[0]["solves"],
        "polygons_per_update": samples[0]["polygons"],
        "wall_s": [round(s["wall_s"], 2) for s in samples],
    }


def table(rows: list[dict]) -> str:
    head = (f"{'hand':<9} {'scenario':<9} {'updates':>7} {'median ms':>10} {'p99 ms':>8} "
            f"{'repeat medians ms':>22} {'solves':>6} {'polys':>6}")
    lines = [head]
    for r in rows:
        meds = r["repeat_medians_ms"]
        rng = f"{min(meds):.3f}-{max(meds):.3f}" if meds else "-"
        lines.append(f"{r['hand']:<9} {r['scenario']:<9} {r['updates']:>7} "
                     f"{r['median_ms']:>10.3f} {r['p99_ms']:>8.3f} {rng:>22} "
                     f"{r['solves_per_update']:>6.1f} {r['polygons_per_update']:>6.0f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hands", nargs="+", default=list(HANDS))
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=SCENARIOS)
    ap.add_argument("--repeats", type=int, default=3, help="round-robin passes over the cells")
    ap.add_argument("--json", metavar="PATH", help="write JSON here instead of stdout")
    a = ap.parse_args(argv)
    cells = [(h, s) for h in a.hands for s in a.scenarios]
    run_cell(cells[0][0], "free_all")  # warm-up: imports, numba kernels, hand builds cached
    samples: dict[tuple[str, str], list[dict]] = {c: [] for c in cells}
    load = []
    for _ in range(a.repeats):
        for c in cells:
            samples[c].append(run_cell(*c))
            load.append(machine()["loadavg_1min"])
    rows = [{"hand": h, "scenario": s, **summarize(samples[(h, s)])} for h, s in cells]
    print(table(rows))
    emit({"benchmark": "HomController update (one control period, 500 Hz)", **machine(),
          "loadavg_1min_during": load, "repeats": a.repeats, "results": rows}, a.json)
    return 0


if __name__ == "__main__":
    with_allocator()
    raise SystemExit(main())
