"""`hom hand init`: detection on vendor-style descriptions (URDF, MJCF) and the vendor Wuji."""

from __future__ import annotations

import json
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from hom.cli import main
from hom.hands.description import prepare_description
from hom.hands.onboard import detect_hand, init_hand
from hom.hands.search import load_hand

from .vendor_hand import LINK, write_vendor_hand

DEFAULT_SHARED = Path(__file__).resolve().parents[2].parent / "shared"


def vendor_wuji_urdf() -> Path | None:
    """The vendor's Wuji folder as published (package:// URIs, STL meshes)."""
    entries = [e for e in os.environ.get("HOM_HAND_PATH", "").split(os.pathsep) if e]
    entries.append(str(DEFAULT_SHARED / "hands_upstream"))
    for e in entries:
        p = Path(e) / "wujihand-urdf" / "urdf" / "right.urdf"
        if p.is_file():
            return p
    return None


@pytest.fixture
def wuji_vendor(hands_dir) -> Path:
    p = vendor_wuji_urdf()
    if p is None:
        pytest.skip("vendor Wuji folder not found: put ../shared/hands_upstream on HOM_HAND_PATH")
    return p


def test_detects_palm_fingers_thumb_and_healthy(tmp_path):
    det = detect_hand(write_vendor_hand(tmp_path))
    assert det.palm == "palm"  # the root is 'base', above a wrist joint
    assert [f.name for f in det.fingers] == ["thumb", "index", "middle"]
    assert [f.body for f in det.fingers] == ["thumb_link2", "index_link2", "middle_link2"]
    assert det.fingers[1].joints == ("index_j1", "index_j2")
    np.testing.assert_allclose(det.fingers[1].lower, [-0.3, -0.1])
    np.testing.assert_allclose(det.fingers[1].upper, [1.6, 1.4])
    # Healthy: 35 % toward the farther limit; symmetric (abduction) range -> 0.
    assert det.healthy["index_j1"] == pytest.approx(0.35 * 1.6)
    assert det.healthy["thumb_j2"] == pytest.approx(0.35 * 1.2)
    assert det.healthy["thumb_j1"] == 0.0
    np.testing.assert_allclose(det.fingers[1].base_P, [0.04, -0.02, 0.0], atol=1e-9)
    np.testing.assert_allclose(det.fingers[1].axes_P[0], [0, 1, 0], atol=1e-9)
    assert det.effort_limit == pytest.approx(0.8)
    assert det.thumb_scores["thumb"] > 2 * max(det.thumb_scores["index"],
                                               det.thumb_scores["middle"])


def test_visual_stl_becomes_obj_with_normals(tmp_path):
    prep = prepare_description(write_vendor_hand(tmp_path), "palm")
    root = ET.parse(prep.path).getroot()
    assert root.find("link[@name='base']") is None  # pruned to the palm's subtree
    for v in root.iter("visual"):
        fn = Path(v.find("geometry").find("mesh").get("filename"))
        assert fn.suffix == ".obj" and fn.parent == prep.path.parent
        text = fn.read_text()
        lines = text.splitlines()
        n_v = sum(ln.startswith("v ") for ln in lines)
        assert sum(ln.startswith("vn ") for ln in lines) == n_v > 0


def test_millimetre_meshes_are_scaled(tmp_path):
    prep = prepare_description(write_vendor_hand(tmp_path, mm=True), "palm")
    assert prep.mesh_units == "mm" and "millimetres" in prep.warnings[0]
    root = ET.parse(prep.path).getroot()
    link = root.find("link[@name='index_link1']")
    hull = Path(link.find("collision/geometry/mesh").get("filename"))
    V = np.array([[float(x) for x in ln.split()[1:]] for ln in hull.read_text().splitlines()
                  if ln.startswith("v ")])
    np.testing.assert_allclose(V.max(axis=0) - V.min(axis=0), LINK, rtol=1e-6)
    vis = root.find("link[@name='palm']/visual/geometry/mesh")
    assert vis.get("scale") == "0.001 0.001 0.001"
    # Declaring metres keeps the vendor's numbers (and no warning).
    assert prepare_description(tmp_path / "urdf" / "hand.urdf", "palm", mesh_units="m") \
        .warnings == []


@pytest.mark.parametrize("kind", ["zero_inertia", "negative_inertia"])
def test_bad_inertia_is_replaced_by_the_mesh_inertia(tmp_path, kind):
    prep = prepare_description(write_vendor_hand(tmp_path, **{kind: True}), "palm")
    assert any("index_link2" in w and "replaced" in w for w in prep.warnings)
    inert = ET.parse(prep.path).getroot().find("link[@name='index_link2']/inertial")
    m = float(inert.find("mass").get("value"))
    a, b, c = LINK
    J = inert.find("inertia")
    assert m == pytest.approx(0.02)  # the vendor's mass is kept
    assert float(J.get("ixx")) == pytest.approx(m / 12 * (b * b + c * c), rel=1e-6)
    assert float(J.get("izz")) == pytest.approx(m / 12 * (a * a + b * b), rel=1e-6)
    com = [float(v) for v in inert.find("origin").get("xyz").split()]
    np.testing.assert_allclose(com, [0.02, 0, 0], atol=1e-9)


MJCF = """<mujoco model="mjhand">
  <compiler angle="radian"/>
  <worldbody>
    <body name="palm">
      <inertial pos="0 0 0" mass="0.2" diaginertia="1e-4 1e-4 1e-4"/>
      <geom type="box" size="0.04 0.04 0.01"/>
      {fingers}
    </body>
  </worldbody>
</mujoco>"""
FINGER = """<body name="{n}_l1" pos="{pos}" euler="{eul}">
        <joint name="{n}_j1" type="hinge" axis="0 1 0" range="-0.3 1.6" limited="true"/>
        <geom type="capsule" fromto="0 0 0 0.04 0 0" size="0.008" mass="0.02"/>
        <body name="{n}_l2" pos="0.04 0 0">
          <joint name="{n}_j2" type="hinge" axis="0 1 0" range="-0.1 1.4" limited="true"/>
          <geom type="capsule" fromto="0 0 0 0.03 0 0" size="0.008" mass="0.01"/>
        </body>
      </body>"""


def test_mjcf_detection(tmp_path):
    fingers = "".join(FINGER.format(n=n, pos=p, eul=e) for n, p, e in [
        ("f_a", "0.04 0.03 0", "0 0 0"), ("f_b", "0.04 -0.01 0", "0 0 0"),
        ("f_c", "-0.01 -0.05 0.015", "0 0 -0.8"), ("f_d", "0.04 0.01 0", "0 0 0")])
    path = tmp_path / "mjhand.xml"
    path.write_text(MJCF.format(fingers=fingers))
    det = detect_hand(path)
    assert det.prepared.fmt == "mjcf" and det.palm == "palm"
    # Thumb f_c (far base, rotated), then along the palm from the thumb side: b, d, a.
    assert [f.body for f in det.fingers] == ["f_c_l2", "f_b_l2", "f_d_l2", "f_a_l2"]
    assert [f.name for f in det.fingers] == ["thumb", "index", "middle", "ring"]
    assert det.healthy["f_a_j1"] == pytest.approx(0.56)


def test_detection_matches_the_project_wuji_config(wuji_vendor):
    det = detect_hand(wuji_vendor)
    ref = load_hand("wuji")
    assert det.palm == ref.palm and det.prepared.mesh_units == "m"
    assert [(f.body, f.joints) for f in det.fingers] == [(f.body, f.joints) for f in ref.fingers]
    assert det.effort_limit == pytest.approx(ref.effort_limit)


def test_init_check_short_free_motion_on_the_vendor_wuji(tmp_path, wuji_vendor, monkeypatch,
                                                         capsys):
    """The vendor folder as published -> config -> self-test -> a short experiment 1."""
    from hom.experiments import free_motion
    from hom.hands.check import check_hand

    out = tmp_path / "wuji_vendor.yaml"
    assert main(["hand", "init", str(wuji_vendor), "--out", str(out)]) == 0
    text = out.read_text()
    assert f"description: {wuji_vendor.resolve()}" in text and "mesh_units: m" in text
    cfg = load_hand(str(out))
    assert cfg.pregrasp is not None and cfg.extra["mesh_units"] == "m"
    assert [f.name for f in cfg.fingers] == ["thumb", "index", "middle", "ring", "pinky"]
    assert "pregrasp: finger distances" in capsys.readouterr().out
    report = check_hand(cfg, move_s=0.15)
    assert report.ok, report.text()
    monkeypatch.setattr(free_motion, "HALF_S", 0.15)
    monkeypatch.setattr(free_motion, "REST_S", 0.05)
    res = free_motion.run(cfg, tmp_path / "fm", progress=False)
    d = json.loads((tmp_path / "fm" / "result.json").read_text())
    assert res.success and d["success"], d["notes"]
    assert d["metrics"]["min_clearance_m"] > 0


@pytest.mark.slow
def test_vendor_wuji_full_experiments(tmp_path, wuji_vendor, capsys):
    """`hom hand init` -> `hom hand check` -> `hom run free-motion` and `pinch-twist`."""
    out = tmp_path / "wuji_vendor.yaml"
    assert main(["hand", "init", str(wuji_vendor), "--out", str(out)]) == 0
    assert main(["hand", "check", str(out)]) == 0
    assert "all checks passed" in capsys.readouterr().out
    for exp in ("free-motion", "pinch-twist"):
        assert main(["run", exp, "--hand", str(out), "--out", str(tmp_path / exp),
                     "--quiet"]) == 0, exp
        d = json.loads((tmp_path / exp / "result.json").read_text())
        assert d["success"], (exp, d["notes"])
    assert re.search(r"success=True", capsys.readouterr().out)


def test_init_without_pregrasp_writes_a_loadable_config(tmp_path):
    urdf = write_vendor_hand(tmp_path / "vendor", mm=True)
    r = init_hand(urdf, tmp_path / "vendor" / "hand.yaml", pregrasp=False)
    text = r.config_path.read_text()
    assert "description: urdf/hand.urdf" in text  # relative: the config sits by the package
    assert "mesh_units: mm" in text and "# WARNING (prepare): meshes are in millimetres" in text
    cfg = load_hand(str(r.config_path))
    assert cfg.name == "vendor_hand" and cfg.palm == "palm"
    assert cfg.healthy["index_j1"] == pytest.approx(0.56)
