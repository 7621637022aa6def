"""One experiment on several hands at once: one process per hand (``hom run --hand all``).

A Drake simulation runs on one core, and so does each of our runs; a machine with two cores
runs two hands' experiments in the time of one. Each hand's run is a child ``hom run
EXPERIMENT --hand NAME --out BASE/NAME --quiet``: the same code, inputs and outputs as a run
of that hand alone, so its results are the same to the bit (the trajectory does not depend
on the wall clock). Only the wall times and real-time factors change, as the runs share the
machine's memory and caches: ``benchmarks/bench_experiments.py`` measures those one run at
a time.

While they run, each child writes its simulated time to a small file
(``HOM_PROGRESS_FILE``, :func:`hom.sim.runner.advance`) and the parent draws one status
line from them. A child's output (its result line, notes and profile) goes to
``BASE/NAME/run.log`` and is printed when it ends; nothing is lost if a run fails.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from hom.errors import HomError

PROGRESS_ENV = "HOM_PROGRESS_FILE"
POLL_S = 0.5


def usable_cpus() -> int:
    """The cores this process may run on (its affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def parse_jobs(value: str, n_runs: int) -> int:
    """``--jobs``: a positive count, or ``auto`` (the usable cores, at most ``n_runs``)."""
    if value == "auto":
        return max(1, min(usable_cpus(), n_runs))
    try:
        jobs = int(value)
    except ValueError:
        jobs = 0
    if jobs < 1:
        raise HomError(f"--jobs {value!r}: give a positive number of runs at once, or 'auto'")
    return min(jobs, max(1, n_runs))


@dataclass
class HandRun:
    """One hand's child run: where it writes, and how it ended. ``hand`` is what the child
    gets as ``--hand`` (a name or a config path); ``name`` labels it (its output folder)."""

    hand: str
    out: Path
    name: str = ""
    proc: subprocess.Popen | None = None
    rc: int | None = None
    output: list[str] = field(default_factory=list)

    @property
    def log(self) -> Path:
        return self.out / "run.log"

    @property
    def progress_file(self) -> Path:
        return self.out / ".progress"

    def progress(self) -> tuple[float, float] | None:
        """``(simulated time, end time)`` (s) as the child last wrote them, or None."""
        try:
            t, end = self.progress_file.read_text().split()
            return float(t), float(end)
        except (OSError, ValueError):
            return None  # not written yet, or caught mid-write


def child_command(experiment: str, hand: str, out: Path, hand_path: list[str],
                  profile: bool) -> list[str]:
    """The ``hom run`` of one hand, as a command line for this interpreter."""
    cmd = [sys.executable, "-m", "hom.cli"]
    for d in hand_path:
        cmd += ["--hand-path", str(d)]
    cmd += ["run", experiment, "--hand", hand, "--out", str(out), "--quiet"]
    if profile:
        cmd.append("--profile")
    return cmd


def run_hands(experiment: str, hands: list[str], base: Path, jobs: int, *,
              names: list[str] | None = None, hand_path: list[str] = (),
              profile: bool = False, status: bool | None = None) -> list[HandRun]:
    """Run ``experiment`` on each of ``hands`` (names or config paths), ``jobs`` at a time,
    each into ``base/<name>`` (``names``: the hands' names, default ``hands``); print every
    run's output as it ends. Returns the runs in ``hands``' order, with their exit codes (0
    success, 1 failed its checks, 2 bad input, ...).

    ``status``: draw the one-line progress on stderr (default: when stderr is a terminal).
    On Ctrl-C, SIGTERM or SIGHUP the children are stopped before the exception
    (``KeyboardInterrupt``, ``SystemExit``) goes on."""
    show = sys.stderr.isatty() if status is None else status
    names = list(names) if names is not None else list(hands)
    if len(names) != len(hands):
        raise ValueError(f"{len(hands)} hands but {len(names)} names")
    runs = [HandRun(h, base / n, n) for h, n in zip(hands, names, strict=True)]
    pending, running = list(runs), []
    t0 = time.perf_counter()
    restore = _exit_on_termination()
    try:
        while pending or running:
            while pending and len(running) < jobs:
                running.append(_start(pending.pop(0), experiment, list(hand_path), profile))
            time.sleep(POLL_S)
            for r in [r for r in running if r.proc.poll() is not None]:
                running.remove(r)
                _finish(r)
                if show:
                    sys.stderr.write("\r\033[K")
                _report(r)
            if show and running:
                sys.stderr.write("\r\033[K" + _status_line(experiment, runs, running, t0))
                sys.stderr.flush()
    except BaseException:
        if running:
            print(f"hom: stopping the runs of {', '.join(r.name for r in running)} (their "
                  f"logs stay in {running[0].out.parent})", file=sys.stderr)
        for r in running:
            r.proc.terminate()
        for r in running:
            try:
                r.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                r.proc.kill()
                r.proc.wait()
            r.progress_file.unlink(missing_ok=True)
        raise
    finally:
        restore()
        if show:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()
    return runs


def _exit_on_termination():
    """Make SIGTERM and SIGHUP raise ``SystemExit`` (so the children are stopped on the way
    out, as on Ctrl-C) until the returned function restores the previous handlers."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def _exit(signum, _frame):
        raise SystemExit(128 + signum)

    sigs = [s for s in (getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None)) if s]
    old = {s: signal.signal(s, _exit) for s in sigs}

    def restore() -> None:
        for s, h in old.items():
            signal.signal(s, h)

    return restore


def _start(r: HandRun, experiment: str, hand_path: list[str], profile: bool) -> HandRun:
    r.out.mkdir(parents=True, exist_ok=True)
    r.progress_file.unlink(missing_ok=True)
    env = dict(os.environ, **{PROGRESS_ENV: str(r.progress_file)})
    log = r.log.open("w")
    r.proc = subprocess.Popen(child_command(experiment, r.hand, r.out, hand_path, profile),
                              stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                              env=env)
    log.close()  # the child holds its own handle
    return r


def _finish(r: HandRun) -> None:
    r.rc = r.proc.returncode
    r.progress_file.unlink(missing_ok=True)
    try:
        text = r.log.read_text(errors="replace")
    except OSError:
        text = ""
    # nanobind's leak report at a child's exit is noise for the reader (it stays in the log)
    r.output = [ln for ln in text.splitlines() if ln.strip() and not _is_exit_noise(ln)]


def _is_exit_noise(line: str) -> bool:
    return line.startswith(("nanobind:", " - leaked", "See https://nanobind"))


def _report(r: HandRun) -> None:
    """Print a finished run's output: results on stdout, an error on stderr."""
    if r.rc in (0, 1):
        for ln in r.output:
            print(ln)
    else:
        why = [ln for ln in r.output if ln.startswith("hom: ")] or r.output[-5:]
        print(f"{r.name}: the run ended with exit code {r.rc} (log: {r.log})", file=sys.stderr)
        for ln in why:
            print(f"  {ln}", file=sys.stderr)
    sys.stdout.flush()


def _status_line(experiment: str, runs: list[HandRun], running: list[HandRun],
                 t0: float) -> str:
    done = sum(r.rc is not None for r in runs)
    parts = []
    for r in running:
        p = r.progress()
        parts.append(f"{r.name} {p[0]:.1f}/{p[1]:.1f} s" if p else f"{r.name} starting")
    return (f"{experiment}: {done}/{len(runs)} done, {time.perf_counter() - t0:.0f} s | "
            + " | ".join(parts))
