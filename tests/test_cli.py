"""Bad input at the command line: one clear line, exit code 2, no traceback."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest


def run_cli(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "hom.cli", *args], capture_output=True,
                          text=True, env=e, timeout=300)


def assert_clean_error(p: subprocess.CompletedProcess, *needles: str) -> None:
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, p.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def test_unknown_hand():
    p = run_cli("run", "free-motion", "--hand", "no_such_hand")
    assert_clean_error(p, "unknown hand", "no_such_hand", "custom_a")


def test_unknown_experiment():
    p = run_cli("run", "juggling", "--hand", "custom_a")
    assert_clean_error(p, "unknown experiment", "free-motion")


def test_missing_description_folder(tmp_path: Path):
    cfg = tmp_path / "ghost.yaml"
    cfg.write_text(textwrap.dedent("""\
        name: ghost
        description: ghost_hand/hand.urdf
        palm: palm
        fingers:
          - {name: thumb, body: a, joints: [j1]}
          - {name: index, body: b, joints: [j2]}
        """))
    p = run_cli("run", "free-motion", "--hand", str(cfg), env={"HOM_HAND_PATH": str(tmp_path)})
    assert_clean_error(p, "ghost.yaml", "not found", "HOM_HAND_PATH")


def test_config_names_missing_link(tmp_path: Path, hands_dir: Path):
    cfg = tmp_path / "wuji_typo.yaml"
    cfg.write_text(textwrap.dedent(f"""\
        name: wuji_typo
        description: {hands_dir / 'wuji' / 'right.urdf'}
        palm: palm_link
        fingers:
          - {{name: thumb, body: finger1_link4, joints: [finger1_joint1]}}
          - {{name: index, body: finger2_link_four, joints: [finger2_joint1]}}
        pregrasp: {{joints: {{}}, palm_in_object: {{xyz: [0, 0, 0.2], rpy: [0, 0, 0]}}}}
        """))
    p = run_cli("run", "free-motion", "--hand", str(cfg))
    assert_clean_error(p, "wuji_typo.yaml", "finger2_link_four")


def test_config_names_missing_palm(tmp_path: Path, hands_dir: Path):
    cfg = tmp_path / "wuji_palm.yaml"
    cfg.write_text(textwrap.dedent(f"""\
        name: wuji_palm
        description: {hands_dir / 'wuji' / 'right.urdf'}
        palm: hand_base
        fingers:
          - {{name: thumb, body: finger1_link4, joints: [finger1_joint1]}}
          - {{name: index, body: finger2_link4, joints: [finger2_joint1]}}
        pregrasp: {{joints: {{}}, palm_in_object: {{xyz: [0, 0, 0.2], rpy: [0, 0, 0]}}}}
        """))
    p = run_cli("run", "free-motion", "--hand", str(cfg))
    assert_clean_error(p, "hand_base")


def test_malformed_yaml(tmp_path: Path):
    cfg = tmp_path / "broken.yaml"
    cfg.write_text("name: [unclosed\n")
    p = run_cli("run", "free-motion", "--hand", str(cfg))
    assert_clean_error(p, "broken.yaml", "YAML")


@pytest.mark.parametrize("missing", ["palm", "fingers"])
def test_config_missing_key(tmp_path: Path, missing: str):
    data = {"name": "x", "description": "generated:custom_a", "palm": "palm",
            "fingers": [{"name": "a", "body": "b", "joints": ["j"]}] * 2}
    del data[missing]
    import yaml

    cfg = tmp_path / "partial.yaml"
    cfg.write_text(yaml.safe_dump(data))
    p = run_cli("run", "free-motion", "--hand", str(cfg))
    assert_clean_error(p, "partial.yaml", missing)


def test_hands_lists_all_four(hands_dir: Path):
    p = run_cli("hands", env={"HOM_HAND_PATH": str(hands_dir)})
    assert p.returncode == 0, p.stderr
    for name in ("custom_a", "custom_b", "orca_v2", "wuji"):
        assert name in p.stdout
    assert "NOT FOUND" not in p.stdout
    assert str((hands_dir / "wuji" / "right.urdf").resolve()) in p.stdout  # printed resolved


def test_hands_reports_missing(tmp_path: Path):
    p = run_cli("hands", env={"HOM_HAND_PATH": str(tmp_path)})
    assert p.returncode == 0
    assert "NOT FOUND" in p.stdout


def test_a_closed_pipe_ends_quietly():
    """``hom hands | head``: the reader went away; no traceback, exit 141 (as SIGPIPE)."""
    r, w = os.pipe()
    os.close(r)
    try:
        p = subprocess.run([sys.executable, "-m", "hom.cli", "hands"], stdout=w,
                           stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(w)
    assert p.returncode == 141 and p.stderr == "", p.stderr
