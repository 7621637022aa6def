"""A small vendor-style hand package for onboarding tests, with switches to break it.

Layout as vendors ship it: ``<root>/package.xml``, ``<root>/urdf/hand.urdf`` naming its
meshes by ``package://testhand/meshes/*.stl``; a wrist link above the palm (the palm is not
the root); a thumb and two fingers of two revolute joints each, a welded tip link each.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

PALM = (0.08, 0.08, 0.02)
LINK = (0.04, 0.016, 0.016)
TIP = (0.012, 0.014, 0.014)
# name: (base xyz, base rpy, (joint1 limits, joint2 limits))
FINGERS = {
    "index": ((0.04, -0.02, 0.0), (0, 0, 0), ((-0.3, 1.6), (-0.1, 1.4))),
    "middle": ((0.04, 0.02, 0.0), (0, 0, 0), ((-0.3, 1.6), (-0.1, 1.4))),
    "thumb": ((-0.01, -0.045, 0.015), (0, 0, -0.8), ((-0.5, 0.5), (-0.2, 1.2))),
}


def _box_stl(path: Path, extents, scale: float = 1.0, open_faces: int = 0) -> None:
    m = trimesh.creation.box(extents=np.asarray(extents) * scale)
    if open_faces:
        m = trimesh.Trimesh(m.vertices, m.faces[open_faces:], process=False)
    path.write_bytes(m.export(file_type="stl"))


def _inertial(mass: float, extents, inertia: tuple | None = None) -> str:
    a, b, c = extents
    ixx, iyy, izz = inertia or (mass / 12 * (b * b + c * c), mass / 12 * (a * a + c * c),
                                mass / 12 * (a * a + b * b))
    return (f'<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>')


def _link(name: str, mesh: str, extents, offset=(0, 0, 0), mass: float = 0.02,
          inertia: tuple | None = None) -> str:
    o = " ".join(str(v) for v in offset)
    geom = f'<geometry><mesh filename="package://testhand/meshes/{mesh}"/></geometry>'
    inert = _inertial(mass, extents, inertia) if mass is not None else ""
    # The inertial is about the link's centre: the box centre (offset).
    inert = inert.replace('<origin xyz="0 0 0"', f'<origin xyz="{o}"')
    return (f'<link name="{name}">{inert}<visual><origin xyz="{o}"/>{geom}</visual>'
            f'<collision><origin xyz="{o}"/>{geom}</collision></link>')


def _joint(name, parent, child, xyz, rpy=(0, 0, 0), limits=None, axis=(0, 1, 0)) -> str:
    x, r = " ".join(map(str, xyz)), " ".join(map(str, rpy))
    if limits is None:
        return (f'<joint name="{name}" type="fixed"><origin xyz="{x}" rpy="{r}"/>'
                f'<parent link="{parent}"/><child link="{child}"/></joint>')
    a = " ".join(map(str, axis))
    return (f'<joint name="{name}" type="revolute"><origin xyz="{x}" rpy="{r}"/>'
            f'<parent link="{parent}"/><child link="{child}"/><axis xyz="{a}"/>'
            f'<limit lower="{limits[0]}" upper="{limits[1]}" effort="0.8" velocity="5"/></joint>')


def write_vendor_hand(root: Path, *, mm: bool = False, package_xml: bool = True,
                      missing_mesh: bool = False, bad_package: bool = False,
                      inverted_limits: bool = False, zero_inertia: bool = False,
                      negative_inertia: bool = False, open_mesh: bool = False,
                      single_chain: bool = False, malformed: bool = False) -> Path:
    """Write the package under ``root``; return the URDF's path."""
    root = Path(root)
    (root / "urdf").mkdir(parents=True, exist_ok=True)
    (root / "meshes").mkdir(exist_ok=True)
    if package_xml:
        (root / "package.xml").write_text(
            '<?xml version="1.0"?><package format="3"><name>testhand</name></package>')
    s = 1000.0 if mm else 1.0
    _box_stl(root / "meshes" / "palm.stl", PALM, s)
    _box_stl(root / "meshes" / "link.stl", LINK, s, open_faces=2 if open_mesh else 0)
    _box_stl(root / "meshes" / "tip.stl", TIP, s)
    parts = ['<link name="base"><inertial><mass value="0.1"/>'
             '<inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>'
             '</link>',
             _link("palm", "palm.stl", PALM, mass=0.2),
             _joint("wrist", "base", "palm", (0, 0, 0.05), limits=(-0.5, 0.5))]
    fingers = {"index": FINGERS["index"]} if single_chain else FINGERS
    for name, (xyz, rpy, (l1, l2)) in fingers.items():
        if inverted_limits and name == "middle":
            l2 = (l2[1], l2[0])
        bad = None
        if zero_inertia and name == "index":
            bad = (0.0, 0.0, 0.0)
        if negative_inertia and name == "index":
            bad = (-1e-6, 1e-6, 1e-6)
        axis1 = (0, 0, 1) if name == "thumb" else (0, 1, 0)
        parts += [_link(f"{name}_link1", "link.stl", LINK, (0.02, 0, 0)),
                  _link(f"{name}_link2", "link.stl", LINK, (0.02, 0, 0), inertia=bad),
                  _link(f"{name}_tip", "tip.stl", TIP, (0.006, 0, 0), mass=None),
                  _joint(f"{name}_j1", "palm", f"{name}_link1", xyz, rpy, l1, axis1),
                  _joint(f"{name}_j2", f"{name}_link1", f"{name}_link2", (0.04, 0, 0),
                         limits=l2),
                  _joint(f"{name}_tip_fixed", f"{name}_link2", f"{name}_tip", (0.04, 0, 0))]
    text = '<?xml version="1.0"?><robot name="testhand">' + "".join(parts) + "</robot>"
    if missing_mesh:
        text = text.replace("meshes/tip.stl", "meshes/no_such_tip.stl", 1)
    if bad_package:
        text = text.replace("package://testhand/", "package://otherhand/")
    if malformed:
        text = text.replace("</robot>", "</robt>")
    path = root / "urdf" / "hand.urdf"
    path.write_text(text)
    return path
