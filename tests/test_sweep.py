"""Hands run side by side (``hom run --hand all --jobs N``): one process per hand, each the
same run as alone; a bad hand reports its error and the others still finish."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_cli import assert_clean_error, run_cli

from hom import allocator
from hom.errors import HomError
from hom.sweep import child_command, parse_jobs, run_hands, usable_cpus


def test_parse_jobs():
    assert parse_jobs("auto", 4) == min(usable_cpus(), 4)
    assert parse_jobs("auto", 1) == 1
    assert parse_jobs("3", 8) == 3
    assert parse_jobs("8", 2) == 2  # never more processes than runs
    for bad in ("0", "-1", "two", "1.5"):
        with pytest.raises(HomError, match="--jobs"):
            parse_jobs(bad, 4)


def test_child_command_is_one_quiet_hom_run(tmp_path: Path):
    cmd = child_command("free-motion", "wuji", tmp_path / "wuji", ["/a", "/b"], profile=True)
    assert cmd[:3] == [sys.executable, "-m", "hom.cli"]
    assert cmd[3:7] == ["--hand-path", "/a", "--hand-path", "/b"]
    assert cmd[7:] == ["run", "free-motion", "--hand", "wuji", "--out", str(tmp_path / "wuji"),
                       "--quiet", "--profile"]


def test_side_by_side_runs_match_a_run_alone_and_report_errors(tmp_path: Path, capsys):
    """Two children at once: custom_a's free motion (the same trajectory, to the bit, as the
    run in this process) and an unknown hand (exit code 2, its one-line error reported)."""
    from hom.experiments import free_motion
    from hom.hands.search import load_hand

    runs = run_hands("free-motion", ["custom_a", "no_such_hand"], tmp_path / "sweep", 2,
                     status=True)
    out, err = capsys.readouterr()
    ok, bad = runs
    assert (ok.hand, ok.rc) == ("custom_a", 0)
    assert (bad.hand, bad.rc) == ("no_such_hand", 2)
    assert "custom_a: success=True" in out
    assert "no_such_hand: the run ended with exit code 2" in err
    assert "unknown hand 'no_such_hand'" in err
    assert "Traceback" not in out + err
    assert "success=True" in ok.log.read_text()  # the child's own output is kept
    assert not ok.progress_file.exists()
    assert (ok.out / "result.json").is_file()

    alone = free_motion.run(load_hand("custom_a"), tmp_path / "alone", progress=False)
    assert alone.success
    a = np.load(tmp_path / "alone" / "trajectory.npz")
    b = np.load(ok.out / "trajectory.npz")
    for k in a.files:
        assert np.array_equal(a[k], b[k]), k


def test_cli_rejects_bad_jobs():
    assert_clean_error(run_cli("run", "free-motion", "--hand", "custom_a", "--jobs", "none"),
                       "--jobs 'none'")


def test_cli_runs_listed_hands_side_by_side(tmp_path: Path):
    """``--hand a,b --jobs 2``: both run, each into its folder, a summary of both, exit 0."""
    import json

    out = tmp_path / "fm"
    p = run_cli("run", "free-motion", "--hand", "custom_a,custom_b", "--jobs", "2", "--out",
                str(out))
    assert p.returncode == 0, p.stdout + p.stderr
    assert "2 hands, 2 at a time" in p.stdout
    for h in ("custom_a", "custom_b"):
        assert f"{h}: success=True" in p.stdout
        assert (out / h / "result.json").is_file() and (out / h / "run.log").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert sorted(summary) == ["custom_a", "custom_b"]
    assert all(r["success"] for r in summary.values())
    for h in ("custom_a", "custom_b"):  # the allocator asked for (hom.allocator: mimalloc unset)
        want = allocator.effective()
        assert json.loads((out / h / "result.json").read_text())["allocator"] == want


def test_cli_rejects_an_empty_hand_in_a_list():
    assert_clean_error(run_cli("run", "free-motion", "--hand", "custom_a,,wuji"),
                       "an empty name")


def _processes_mentioning(text: str) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if text in (d / "cmdline").read_bytes().decode(errors="replace"):
                    out.append(int(d.name))
            except OSError:
                pass
    return out


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the children")
def test_sigterm_stops_the_children(tmp_path: Path):
    """A terminated sweep leaves no run behind: the children are stopped, the exit code
    says which signal, and a line says what was stopped."""
    import signal
    import time

    out = tmp_path / "sweep"
    parent = subprocess.Popen([sys.executable, "-m", "hom.cli", "run", "free-motion", "--hand",
                               "custom_a,custom_b", "--jobs", "2", "--out", str(out)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(_processes_mentioning(str(out / "custom"))) < 2:
        time.sleep(0.2)
    children = _processes_mentioning(str(out / "custom"))
    assert len(children) == 2, "the two runs did not start"
    parent.send_signal(signal.SIGTERM)
    _, err = parent.communicate(timeout=60)
    assert parent.returncode == 128 + signal.SIGTERM
    assert "hom: stopping the runs of custom_a, custom_b" in err
    assert "Traceback" not in err
    time.sleep(0.5)
    assert not [p for p in children if Path(f"/proc/{p}").exists()
                and "hom.cli" in Path(f"/proc/{p}/cmdline").read_bytes().decode(errors="replace")]
