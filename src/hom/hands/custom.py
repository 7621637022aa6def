"""The project's own hands, generated as URDF: custom A and custom B.

The paper (Results, first paragraph) names them: "custom A, a three-finger hand designed for
power grasps, and custom B, a five-finger hand designed based on the human hand's anatomy".
Both are built here from a few numbers per finger (:class:`FingerSpec`), so they are
parametric and the generated text is deterministic. Kinematics tables: ``docs/hands.md``.

Palm frame ``P`` (the link ``palm``, the URDF root): origin at the palm centre, +x from the
wrist toward the fingers, +z the palm normal out of the palmar face (the side the fingers
flex toward), +y = z × x. Both hands are right hands, so +y points to the little-finger
side and the thumb sits at −y.

Every finger is a serial chain: an optional abduction joint at the base, then three flexion
joints, one at the proximal end of each of its three segments. A segment is a capsule along
its link's +x from the joint to the next joint (the distal segment ends at the centre of its
rounded pad). At q = 0 every finger points straight along its base frame's +x; for the four
fingers that is the palm's +x, and positive flexion (axis −y) curls them toward +z. Collision
and visual geometry are primitives (box, capsule, sphere), which Drake's hydroelastic contact
accepts as compliant or rigid geometry. Inertias are those of the primitives at
:data:`DENSITY`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

Vec3 = tuple[float, float, float]

DENSITY = 1100.0
"""Mass density of every link, kg/m^3 (about that of soft tissue over bone)."""

FLEX_AXIS: Vec3 = (0.0, -1.0, 0.0)
"""Flexion axis in a finger's link frames: rotation about −y turns +x toward +z."""

ABD_AXIS: Vec3 = (0.0, 0.0, 1.0)
"""Abduction axis in a finger's base frame: positive angles turn the finger toward +y."""


@dataclass(frozen=True)
class Joint:
    """A revolute joint: name, axis in its joint frame, limits (rad) and the healthy angle."""

    name: str
    axis: Vec3
    lower: float
    upper: float
    healthy: float
    effort: float = 1.0
    velocity: float = 6.0


@dataclass(frozen=True)
class Segment:
    """A phalanx (or metacarpal): link name, joint-to-joint length and capsule radius (m).

    The distal segment's length runs from its joint to the centre of the pad's hemisphere.
    """

    link: str
    length: float
    radius: float


@dataclass(frozen=True)
class FingerSpec:
    """One finger: where it sits on the palm and its joints and segments, proximal first.

    ``base_xyz``/``base_rpy`` place the finger's base frame in the palm frame (URDF fixed-axis
    roll-pitch-yaw). ``abduction`` (optional) turns the whole finger at the base and is
    followed by the small ``knuckle`` link (a visual-only sphere); ``flexion[i]`` sits at the
    proximal end of ``segments[i]``.
    """

    name: str
    base_xyz: Vec3
    base_rpy: Vec3
    abduction: Joint | None
    flexion: tuple[Joint, Joint, Joint]
    segments: tuple[Segment, Segment, Segment]
    knuckle: str = ""
    knuckle_radius: float = 0.006

    @property
    def joints(self) -> tuple[Joint, ...]:
        """All joints, proximal to distal."""
        return ((self.abduction,) if self.abduction else ()) + self.flexion

    @property
    def distal(self) -> str:
        """The finger body: the distal link, whose pad touches the object."""
        return self.segments[-1].link


@dataclass(frozen=True)
class HandSpec:
    """A hand: name, palm box (size and centre in the palm frame) and fingers thumb first."""

    name: str
    palm_size: Vec3
    palm_center: Vec3
    fingers: tuple[FingerSpec, ...]


# --------------------------------------------------------------------------------------------
# The two hands.


def _flex(name: str, lower: float, upper: float, healthy: float, effort: float) -> Joint:
    return Joint(name, FLEX_AXIS, lower, upper, healthy, effort)


def _finger(
    name: str,
    base_xyz: Vec3,
    lengths: Vec3,
    radii: Vec3,
    healthy: tuple[float, float, float, float],
    effort: float,
) -> FingerSpec:
    """A long finger (index..pinky): MCP abduction, MCP flexion, PIP, DIP."""
    abd, mcp, pip, dip = healthy
    return FingerSpec(
        name=name,
        base_xyz=base_xyz,
        base_rpy=(0.0, 0.0, 0.0),
        abduction=Joint(f"{name}_mcp_abd", ABD_AXIS, -0.35, 0.35, abd, effort),
        flexion=(
            _flex(f"{name}_mcp_flex", -0.30, 1.60, mcp, effort),
            _flex(f"{name}_pip", -0.10, 1.75, pip, effort),
            _flex(f"{name}_dip", -0.10, 1.40, dip, effort),
        ),
        segments=(
            Segment(f"{name}_proximal", lengths[0], radii[0]),
            Segment(f"{name}_middle", lengths[1], radii[1]),
            Segment(f"{name}_distal", lengths[2], radii[2]),
        ),
        knuckle=f"{name}_knuckle",
        knuckle_radius=0.6 * radii[0],
    )


def _thumb(
    base_xyz: Vec3,
    base_rpy: Vec3,
    lengths: Vec3,
    radii: Vec3,
    healthy: tuple[float, float, float, float],
    effort: float,
) -> FingerSpec:
    """A thumb: CMC abduction, CMC flexion, MCP, IP.

    Its base frame is rotated (``base_rpy``) so that +x runs along the metacarpal, and +z, the
    side it flexes toward (the pad), faces across the palm toward the fingers. CMC abduction
    (about the base frame's −z) lifts the thumb out of the palm plane toward the palm's +z
    (palmar abduction); CMC flexion, MCP and IP curl it toward its pad (opposition).
    """
    abd, cmc, mcp, ip = healthy
    return FingerSpec(
        name="thumb",
        base_xyz=base_xyz,
        base_rpy=base_rpy,
        abduction=Joint("thumb_cmc_abd", (0.0, 0.0, -1.0), -0.35, 1.20, abd, effort),
        flexion=(
            _flex("thumb_cmc_flex", -0.30, 1.00, cmc, effort),
            _flex("thumb_mcp", -0.20, 1.20, mcp, effort),
            _flex("thumb_ip", -0.20, 1.40, ip, effort),
        ),
        segments=(
            Segment("thumb_metacarpal", lengths[0], radii[0]),
            Segment("thumb_proximal", lengths[1], radii[1]),
            Segment("thumb_distal", lengths[2], radii[2]),
        ),
        knuckle="thumb_cmc",
        knuckle_radius=0.6 * radii[0],
    )


_DEG = math.pi / 180.0

CUSTOM_A = HandSpec(
    name="custom_a",
    palm_size=(0.100, 0.096, 0.034),
    palm_center=(0.0, 0.0, 0.0),
    fingers=(
        _thumb(
            base_xyz=(-0.008, -0.036, 0.019),
            base_rpy=(-120.0 * _DEG, -27.0 * _DEG, -42.0 * _DEG),
            lengths=(0.052, 0.042, 0.030),
            radii=(0.014, 0.012, 0.010),
            healthy=(0.60, 0.30, 0.20, 0.20),
            effort=2.0,
        ),
        _finger("index", (0.050, -0.022, 0.0), (0.056, 0.036, 0.024), (0.013, 0.012, 0.010),
                (0.0, 0.40, 0.50, 0.30), effort=2.0),
        _finger("middle", (0.050, 0.022, 0.0), (0.056, 0.036, 0.024), (0.013, 0.012, 0.010),
                (0.0, 0.40, 0.50, 0.30), effort=2.0),
    ),
)
"""Custom A: three large fingers (thumb, index, middle), 4 joints each, for power grasps."""

CUSTOM_B = HandSpec(
    name="custom_b",
    palm_size=(0.090, 0.086, 0.028),
    palm_center=(0.0, 0.0, 0.0),
    fingers=(
        _thumb(
            base_xyz=(-0.010, -0.028, 0.017),
            base_rpy=(-115.0 * _DEG, -27.0 * _DEG, -47.0 * _DEG),
            lengths=(0.048, 0.037, 0.026),
            radii=(0.011, 0.0100, 0.0090),
            healthy=(0.60, 0.40, 0.20, 0.20),
            effort=1.0,
        ),
        _finger("index", (0.045, -0.0325, 0.0), (0.044, 0.025, 0.016), (0.0095, 0.0090, 0.0085),
                (0.0, 0.35, 0.45, 0.25), effort=1.0),
        _finger("middle", (0.047, -0.011, 0.0), (0.048, 0.029, 0.017), (0.0095, 0.0090, 0.0085),
                (0.0, 0.35, 0.45, 0.25), effort=1.0),
        _finger("ring", (0.045, 0.011, 0.0), (0.045, 0.027, 0.016), (0.0095, 0.0090, 0.0085),
                (0.0, 0.35, 0.45, 0.25), effort=1.0),
        _finger("pinky", (0.039, 0.0325, 0.0), (0.036, 0.020, 0.014), (0.0090, 0.0085, 0.0080),
                (0.0, 0.35, 0.45, 0.25), effort=1.0),
    ),
)
"""Custom B: five fingers after the human hand (adult sizes), 4 joints each."""

HANDS: dict[str, HandSpec] = {CUSTOM_A.name: CUSTOM_A, CUSTOM_B.name: CUSTOM_B}


# --------------------------------------------------------------------------------------------
# Inertia of primitives about their centre of mass (axes of the primitive).


def capsule_mass_inertia(radius: float, length: float, density: float = DENSITY
                         ) -> tuple[float, float, float]:
    """Mass, axial and transverse moments of a capsule (cylinder ``length`` plus two caps).

    Transverse moment: cylinder ``m_c (L²/12 + r²/4)`` plus the two hemispheres
    ``m_s (2r²/5 + L²/4 + 3Lr/8)`` (each hemisphere's moment about its flat face, moved to the
    capsule centre by the parallel-axis theorem through its centroid at 3r/8).
    """
    m_c = density * math.pi * radius**2 * length
    m_s = density * 4.0 / 3.0 * math.pi * radius**3
    axial = m_c * radius**2 / 2.0 + m_s * 2.0 * radius**2 / 5.0
    transverse = (m_c * (length**2 / 12.0 + radius**2 / 4.0)
                  + m_s * (2.0 * radius**2 / 5.0 + length**2 / 4.0 + 3.0 * length * radius / 8.0))
    return m_c + m_s, axial, transverse


def box_mass_inertia(size: Vec3, density: float = DENSITY) -> tuple[float, Vec3]:
    """Mass and principal moments of a solid box."""
    a, b, c = size
    m = density * a * b * c
    return m, (m * (b * b + c * c) / 12.0, m * (a * a + c * c) / 12.0, m * (a * a + b * b) / 12.0)


def sphere_mass_inertia(radius: float, density: float = DENSITY) -> tuple[float, float]:
    """Mass and moment of a solid sphere."""
    m = density * 4.0 / 3.0 * math.pi * radius**3
    return m, 0.4 * m * radius**2


# --------------------------------------------------------------------------------------------
# URDF text.

_CAPSULE_ALONG_X = f"0 {math.pi / 2:.12g} 0"  # a capsule's axis is its frame's z; turn z to x

_COLORS = {
    "palm": "0.55 0.57 0.62 1",
    "knuckle": "0.25 0.25 0.28 1",
    0: "0.85 0.72 0.58 1",
    1: "0.78 0.64 0.50 1",
    2: "0.92 0.55 0.45 1",
}


def _num(v: float) -> str:
    s = f"{v:.9g}"
    return "0" if s in ("-0", "0") else s


def _vec(v: tuple[float, ...]) -> str:
    return " ".join(_num(x) for x in v)


def _inertial(mass: float, com: Vec3, moments: Vec3) -> list[str]:
    ixx, iyy, izz = moments
    return [
        "    <inertial>",
        f'      <origin xyz="{_vec(com)}" rpy="0 0 0"/>',
        f'      <mass value="{_num(mass)}"/>',
        f'      <inertia ixx="{_num(ixx)}" ixy="0" ixz="0" iyy="{_num(iyy)}" iyz="0"'
        f' izz="{_num(izz)}"/>',
        "    </inertial>",
    ]


def _shape(kind: str, name: str, xyz: Vec3, rpy: str, geometry: str, color: str | None
           ) -> list[str]:
    lines = [
        f'    <{kind} name="{name}">',
        f'      <origin xyz="{_vec(xyz)}" rpy="{rpy}"/>',
        f"      <geometry>{geometry}</geometry>",
    ]
    if color is not None:
        lines.append(f'      <material name="{name}_color"><color rgba="{color}"/></material>')
    lines.append(f"    </{kind}>")
    return lines


def _palm_link(spec: HandSpec) -> list[str]:
    mass, moments = box_mass_inertia(spec.palm_size)
    box = f'<box size="{_vec(spec.palm_size)}"/>'
    return [
        '  <link name="palm">',
        *_inertial(mass, spec.palm_center, moments),
        *_shape("visual", "palm_visual", spec.palm_center, "0 0 0", box, _COLORS["palm"]),
        *_shape("collision", "palm_collision", spec.palm_center, "0 0 0", box, None),
        "  </link>",
    ]


def _knuckle_link(name: str, radius: float) -> list[str]:
    """The small link between the abduction and the first flexion joint (visual only)."""
    mass, moment = sphere_mass_inertia(radius)
    sphere = f'<sphere radius="{_num(radius)}"/>'
    return [
        f'  <link name="{name}">',
        *_inertial(mass, (0.0, 0.0, 0.0), (moment, moment, moment)),
        *_shape("visual", f"{name}_visual", (0.0, 0.0, 0.0), "0 0 0", sphere, _COLORS["knuckle"]),
        "  </link>",
    ]


def _segment_link(seg: Segment, index: int) -> list[str]:
    mass, axial, transverse = capsule_mass_inertia(seg.radius, seg.length)
    center = (seg.length / 2.0, 0.0, 0.0)
    capsule = f'<capsule radius="{_num(seg.radius)}" length="{_num(seg.length)}"/>'
    return [
        f'  <link name="{seg.link}">',
        *_inertial(mass, center, (axial, transverse, transverse)),
        *_shape("visual", f"{seg.link}_visual", center, _CAPSULE_ALONG_X, capsule,
                _COLORS[index]),
        *_shape("collision", f"{seg.link}_collision", center, _CAPSULE_ALONG_X, capsule, None),
        "  </link>",
    ]


def _joint(j: Joint, parent: str, child: str, xyz: Vec3, rpy: Vec3) -> list[str]:
    return [
        f'  <joint name="{j.name}" type="revolute">',
        f'    <parent link="{parent}"/>',
        f'    <child link="{child}"/>',
        f'    <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>',
        f'    <axis xyz="{_vec(j.axis)}"/>',
        f'    <limit lower="{_num(j.lower)}" upper="{_num(j.upper)}" effort="{_num(j.effort)}"'
        f' velocity="{_num(j.velocity)}"/>',
        "  </joint>",
    ]


def _finger_xml(f: FingerSpec) -> list[str]:
    zero: Vec3 = (0.0, 0.0, 0.0)
    lines: list[str] = [f"  <!-- finger {f.name} -->"]
    parent, xyz, rpy = "palm", f.base_xyz, f.base_rpy
    if f.abduction is not None:
        lines += _knuckle_link(f.knuckle, f.knuckle_radius)
        lines += _joint(f.abduction, parent, f.knuckle, xyz, rpy)
        parent, xyz, rpy = f.knuckle, zero, zero
    for i, (j, seg) in enumerate(zip(f.flexion, f.segments, strict=True)):
        lines += _segment_link(seg, i)
        lines += _joint(j, parent, seg.link, xyz, rpy)
        parent, xyz, rpy = seg.link, (seg.length, 0.0, 0.0), zero
    return lines


def generate_urdf(spec: HandSpec) -> str:
    """The URDF text of a hand spec; the same spec always gives the same text."""
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- {spec.name}: generated by hom.hands.custom; do not edit, change the spec. -->",
        f'<robot name="{spec.name}">',
        *_palm_link(spec),
    ]
    for f in spec.fingers:
        lines += _finger_xml(f)
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def generate_custom_a() -> str:
    """URDF of custom A: a three-finger hand for power grasps (thumb opposing two fingers)."""
    return generate_urdf(CUSTOM_A)


def generate_custom_b() -> str:
    """URDF of custom B: a five-finger hand after the human hand's anatomy."""
    return generate_urdf(CUSTOM_B)


def write_custom_hand(name: str, out_dir: Path) -> Path:
    """Write ``<out_dir>/<name>.urdf`` for ``name`` in {custom_a, custom_b}; return its path."""
    if name not in HANDS:
        raise ValueError(f"unknown custom hand {name!r}; choose one of {sorted(HANDS)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{name}.urdf"
    path.write_text(generate_urdf(HANDS[name]))
    return path
