"""Headless Chromium loads the page `hom teleop` serves (localhost only) and finds the sliders."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync")


def chromium() -> str | None:
    return shutil.which("chromium") or (
        "/usr/bin/chromium" if os.access("/usr/bin/chromium", os.X_OK) else None)


def _listening_addresses(port: int) -> set[str]:
    """Local addresses (hex, as in /proc/net/tcp*) listening on ``port``."""
    out = set()
    for f in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(f):
            continue
        for line in Path(f).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.split(":")
            if int(p, 16) == port and state == "0A":  # LISTEN
                out.add(addr)
    return out


def test_page_shows_the_slider_set(tmp_path: Path):
    exe = chromium()
    if exe is None:
        pytest.skip("Debian's chromium is not installed (`make browser` installs it)")
    record = tmp_path / "session.yaml"
    proc = subprocess.Popen(
        [sys.executable, "-m", "hom.cli", "teleop", "--hand", "custom_a", "--duration", "600",
         "--realtime-rate", "0.05", "--record", str(record)],  # slow: leave the CPU to chromium
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        # As in a terminal: a test run started in the background (`make test &`) has SIGINT
        # ignored, the child inherits that and Python then never raises KeyboardInterrupt (the
        # Ctrl-C below did nothing for 60 s and the test failed).
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        url, deadline = None, time.time() + 90
        while url is None and time.time() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            m = re.search(r"Meshcat at (http://localhost:(\d+))", line)
            if m:
                url, port = m.group(1), int(m.group(2))
        assert url is not None, "hom teleop printed no URL"
        while "serving" not in (line := proc.stdout.readline()):
            assert line, "hom teleop stopped before serving"
        # Bound to the loopback address only (127.0.0.1 or ::1), never to all interfaces.
        addrs = _listening_addresses(port)
        assert addrs and addrs <= {"0100007F", "00000000000000000000000001000000"}, addrs
        with tempfile.TemporaryDirectory() as profile:
            p = subprocess.run([exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                                "--virtual-time-budget=3000", "--dump-dom", url],
                               capture_output=True, text=True, timeout=90)
        dom = p.stdout
        assert "<html" in dom, p.stderr[-2000:]
        for name in ("F1 thumb mode 0-4", "F2 index force [mm pen.]", "F3 middle slide_z [mm/s]",
                     "object wz [deg/s]", "s pusher [deg/s]", "palm vx [mm/s]",
                     "Pause / resume", "Reset", "Record (save session)", "0=hold"):
            assert name in dom, name
        assert dom.count("[deg/s]") >= 3 * 3 + 3 + 1 + 3
    finally:
        proc.send_signal(signal.SIGINT)  # Ctrl-C: stop and save the recording
        try:
            rest = proc.communicate(timeout=60)[0]
        except subprocess.TimeoutExpired:
            proc.kill()
            rest = proc.communicate()[0]
    assert proc.returncode == 0, rest
    assert record.is_file() and "hom-timeline" in record.read_text()
