"""Bad vendor input: one clear line naming the file and the fix, exit code 2, no traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest

from hom.cli import main

from .vendor_hand import write_vendor_hand

CASES = {
    "malformed": ("hand.urdf", "malformed XML"),
    "missing_mesh": ("no_such_tip.stl", "does not exist"),
    "bad_package": ("hand.urdf", "cannot resolve 'package://otherhand/", "package.xml"),
    "single_chain": ("hand.urdf", "no branching fingers"),
    "open_mesh": ("link.stl", "not watertight", "index_link2"),
    "inverted_limits": ("hand.urdf", "middle_j2", "inverted limits", "swap them"),
}


@pytest.mark.parametrize("kind", sorted(CASES))
def test_bad_input_is_one_clear_line(tmp_path, capsys, kind):
    extra = {"zero_inertia": True} if kind == "open_mesh" else {}
    urdf = write_vendor_hand(tmp_path / "vendor", **{kind: True}, **extra)
    code = main(["hand", "init", str(urdf), "--out", str(tmp_path / "h.yaml"), "--no-pregrasp"])
    err = capsys.readouterr().err
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("hom: error: "), err
    for needle in CASES[kind]:
        assert needle in lines[0], lines[0]
    assert not (tmp_path / "h.yaml").exists()


def test_zero_inertia_is_fixed_with_a_warning(tmp_path, capsys):
    urdf = write_vendor_hand(tmp_path / "vendor", zero_inertia=True)
    out = tmp_path / "h.yaml"
    assert main(["hand", "init", str(urdf), "--out", str(out), "--no-pregrasp"]) == 0
    assert "warning: link 'index_link2'" in capsys.readouterr().out
    assert "# WARNING (prepare): link 'index_link2'" in out.read_text()


def test_bad_input_in_a_subprocess_has_no_traceback(tmp_path):
    urdf = write_vendor_hand(tmp_path / "vendor", bad_package=True)
    p = subprocess.run([sys.executable, "-m", "hom.cli", "hand", "init", str(urdf), "--out",
                        str(tmp_path / "h.yaml")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert len([ln for ln in p.stderr.splitlines() if ln.strip()]) == 1, p.stderr
