"""The C library's allocator against mimalloc (``hom.allocator``), run for run: a table and JSON.

    .venv/bin/python benchmarks/bench_allocator.py [--hands custom_a wuji] \
        [--experiments pinch-twist screwdriver] [--rounds 4] [--json out.json]

Each round starts the same ``hom run EXP --hand H`` twice *at the same time*, one with
``HOM_ALLOCATOR=system`` and one with mimalloc, each pinned to a core of its own, and the next
round swaps the cores: both see the same host (the shared machine's speed drifts by tens of
percent within an hour, so runs one after another do not compare), and neither keeps the
faster core. Per round: each run's real-time factor, CPU time and peak memory, and whether
the two trajectories are identical to the bit (the allocator must not change the physics).
Needs two free cores. Not a test: it measures.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from _report import emit, machine

from hom import allocator as hom_allocator

ALLOCATORS = ("system", "mimalloc")


def _start(exp: str, hand: str, out: Path, allocator: str, cpu: int | None) -> subprocess.Popen:
    env = dict(os.environ)
    hom_allocator.forget(env)  # a preload of ours in this process is not the child's
    env[hom_allocator.CHOICE_ENV] = allocator
    cmd = [sys.executable, "-m", "hom.cli", "run", exp, "--hand", hand, "--out", str(out),
           "--jobs", "1"]
    pin = None if cpu is None else (lambda: os.sched_setaffinity(0, {cpu}))
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            preexec_fn=pin)


def identical(a: Path, b: Path) -> bool:
    """Every array of the two ``trajectory.npz`` equal, NaNs in the same places."""
    with np.load(a / "trajectory.npz") as x, np.load(b / "trajectory.npz") as y:
        return set(x.files) == set(y.files) and all(
            np.array_equal(x[k], y[k], equal_nan=x[k].dtype.kind in "fc") for k in x.files)


def round_of(exp: str, hand: str, tmp: Path, swap: bool) -> dict:
    """Both allocators side by side, once, each on a core of its own (``swap``: the other way
    round: the cores of a virtual machine need not be equally fast)."""
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    pair = (cpus[:2][::-1] if swap else cpus[:2]) if len(cpus) >= 2 else [None, None]
    procs = {a: _start(exp, hand, tmp / a, a, c) for a, c in zip(ALLOCATORS, pair, strict=True)}
    usage = {}
    for a, p in procs.items():
        _, status, ru = os.wait4(p.pid, 0)
        p.returncode = os.waitstatus_to_exitcode(status)
        err = p.stderr.read().decode(errors="replace").strip()
        p.stderr.close()
        if p.returncode not in (0, 1):  # 1: ran, but failed its checks
            raise SystemExit(f"{exp} {hand} ({a}): exit {p.returncode}: {err[-400:]}")
        usage[a] = {"cpu_s": ru.ru_utime + ru.ru_stime, "max_rss_mb": ru.ru_maxrss / 1024}
    row = {}
    for a in ALLOCATORS:
        res = json.loads((tmp / a / "result.json").read_text())
        if res.get("allocator") != a:
            raise SystemExit(f"{exp} {hand}: asked for {a}, the run used {res.get('allocator')}")
        row[a] = {"rtf": res["real_time_factor"], "success": res["success"], **usage[a]}
    row["cpus"] = pair
    row["speedup"] = row["mimalloc"]["rtf"] / row["system"]["rtf"]
    row["identical"] = identical(tmp / "system", tmp / "mimalloc")
    return row


def pair_of(r: dict) -> list:
    return ["-" if c is None else c for c in r["cpus"]]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--hands", nargs="*", default=["custom_a", "wuji"])
    p.add_argument("--experiments", nargs="*", default=["pinch-twist", "pin-pusher"])
    p.add_argument("--rounds", type=int, default=4, help="even: each allocator as often on "
                   "each core")
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)
    rows = []
    print(f"{'experiment':<12} {'hand':<9} {'round':>5} {'rtf system':>10} {'rtf mimalloc':>12} "
          f"{'speed-up':>8} {'RSS MB sys/mi':>14} {'cpus':>5} identical", flush=True)
    for exp in a.experiments:
        for hand in a.hands:
            rounds = []
            for k in range(a.rounds):
                with tempfile.TemporaryDirectory() as tmp:
                    r = round_of(exp, hand, Path(tmp), swap=k % 2 == 1)
                rounds.append(r)
                print(f"{exp:<12} {hand:<9} {k + 1:>5} {r['system']['rtf']:>10.3f} "
                      f"{r['mimalloc']['rtf']:>12.3f} {r['speedup']:>7.2f}x "
                      f"{r['system']['max_rss_mb']:>6.0f}/{r['mimalloc']['max_rss_mb']:<7.0f} "
                      f"{'/'.join(map(str, pair_of(r))):>5} "
                      f"{'yes' if r['identical'] else 'NO'}", flush=True)
            rows.append({"experiment": exp, "hand": hand, "rounds": rounds,
                         "speedup_median": float(np.median([r["speedup"] for r in rounds])),
                         "identical": all(r["identical"] for r in rounds)})
    emit({"benchmark": "allocator, side by side", **machine(), "results": rows},
         str(a.json) if a.json else None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
