"""Tests of the generated hands custom A and custom B (hom.hands.custom)."""

from __future__ import annotations

import itertools
import xml.etree.ElementTree as ET
from functools import cache
from importlib import resources

import numpy as np
import pytest
import yaml
from pydrake.geometry import HydroelasticContactRepresentation, Role, SceneGraphConfig
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import BodyIndex, SpatialInertia
from pydrake.systems.framework import DiagramBuilder
from scipy.optimize import minimize

from hom.hands.custom import (
    DENSITY,
    HANDS,
    FingerSpec,
    HandSpec,
    capsule_mass_inertia,
    generate_custom_a,
    generate_custom_b,
    write_custom_hand,
)

NAMES = ["custom_a", "custom_b"]
GENERATORS = {"custom_a": generate_custom_a, "custom_b": generate_custom_b}
N_FINGERS = {"custom_a": 3, "custom_b": 5}


class Hand:
    """A generated hand in a diagram: palm welded to the world at the identity."""

    def __init__(self, name: str, hydroelastic: bool = False):
        self.spec: HandSpec = HANDS[name]
        builder = DiagramBuilder()
        plant_config = MultibodyPlantConfig(time_step=0.0)
        sg_config = SceneGraphConfig()
        if hydroelastic:
            plant_config.contact_model = "hydroelastic"
            sg_config.default_proximity_properties.compliance_type = "compliant"
        self.plant, self.scene_graph = AddMultibodyPlant(plant_config, sg_config, builder)
        Parser(self.plant).AddModelsFromString(GENERATORS[name](), "urdf")
        self.plant.WeldFrames(self.plant.world_frame(), self.plant.GetFrameByName("palm"),
                              RigidTransform())
        self.plant.Finalize()
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.context)

    def set(self, q: dict[str, float]) -> None:
        for k, v in q.items():
            self.plant.GetJointByName(k).set_angle(self.plant_context, v)

    def set_zero(self) -> None:
        self.set({j.name: 0.0 for f in self.spec.fingers for j in f.joints})

    def set_healthy(self) -> None:
        self.set({j.name: j.healthy for f in self.spec.fingers for j in f.joints})

    def pad(self, f: FingerSpec) -> tuple[np.ndarray, np.ndarray]:
        """Pad point (palm frame) and pad normal of a finger's distal link."""
        seg = f.segments[-1]
        X = self.plant.GetFrameByName(seg.link).CalcPoseInWorld(self.plant_context)
        return X.multiply([seg.length, 0.0, seg.radius]), X.rotation().matrix()[:, 2]

    def tip(self, f: FingerSpec) -> np.ndarray:
        """Centre of the pad hemisphere (end of the distal segment), palm frame."""
        seg = f.segments[-1]
        X = self.plant.GetFrameByName(seg.link).CalcPoseInWorld(self.plant_context)
        return X.multiply([seg.length, 0.0, 0.0])

    def collision_geometries(self) -> dict[str, list]:
        """Body name -> its collision geometry ids."""
        inspector = self.scene_graph.model_inspector()
        out = {}
        for i in range(1, self.plant.num_bodies()):
            body = self.plant.get_body(BodyIndex(i))
            ids = self.plant.GetCollisionGeometriesForBody(body)
            if ids:
                out[body.name()] = [g for g in ids if inspector.GetProximityProperties(g)]
        return out

    def query(self):
        return self.scene_graph.get_query_output_port().Eval(
            self.scene_graph.GetMyContextFromRoot(self.context))


@cache
def hand(name: str) -> Hand:
    return Hand(name)


def config(name: str) -> dict:
    text = resources.files("hom.hands").joinpath("configs", f"{name}.yaml").read_text()
    return yaml.safe_load(text)


def finger_of(spec: HandSpec) -> dict[str, str]:
    """Link name -> finger name (palm -> 'palm')."""
    out = {"palm": "palm"}
    for f in spec.fingers:
        if f.knuckle:
            out[f.knuckle] = f.name
        for s in f.segments:
            out[s.link] = f.name
    return out


# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_urdf_root_is_palm_and_generation_is_deterministic(name, tmp_path):
    text = GENERATORS[name]()
    assert text == GENERATORS[name]()
    root = ET.fromstring(text)
    links = {e.get("name") for e in root.findall("link")}
    children = {j.find("child").get("link") for j in root.findall("joint")}
    assert links - children == {"palm"}
    path = write_custom_hand(name, tmp_path / "out")
    assert path == tmp_path / "out" / f"{name}.urdf"
    assert path.read_text() == text
    plant_builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), plant_builder)
    (model,) = Parser(plant).AddModels(str(path))
    plant.Finalize()
    assert plant.num_positions(model) == 7 + sum(len(f.joints) for f in HANDS[name].fingers)
    with pytest.raises(ValueError):
        write_custom_hand("custom_z", tmp_path)


@pytest.mark.parametrize("name", NAMES)
def test_config_matches_urdf(name):
    cfg, h = config(name), hand(name)
    plant, spec = h.plant, h.spec
    assert cfg["name"] == name and cfg["description"] == f"generated:{name}"
    assert cfg["palm"] == "palm" and plant.HasBodyNamed("palm")
    assert len(cfg["fingers"]) == N_FINGERS[name] == len(spec.fingers)
    assert cfg["fingers"][0]["name"] == "thumb"
    n_dof = 0
    for fc, fs in zip(cfg["fingers"], spec.fingers, strict=True):
        assert fc["name"] == fs.name
        assert fc["body"] == fs.distal and plant.HasBodyNamed(fc["body"])
        assert fc["joints"] == [j.name for j in fs.joints]
        assert len(fc["joints"]) == 4
        for jn in fc["joints"]:
            assert plant.HasJointNamed(jn)
            assert plant.GetJointByName(jn).num_positions() == 1
        # the joints form a chain from the palm to the finger body, in order
        body = plant.GetBodyByName(fc["body"])
        chain = []
        while body.name() != "palm":
            j = next(plant.get_joint(i) for i in plant.GetJointIndices()
                     if plant.get_joint(i).child_body().index() == body.index())
            chain.append(j.name())
            body = j.parent_body()
        assert chain[::-1] == fc["joints"]
        n_dof += len(fc["joints"])
    assert plant.num_positions() == n_dof
    healthy = {j.name: j.healthy for f in spec.fingers for j in f.joints}
    assert set(cfg["healthy"]) == set(healthy)
    for k, v in cfg["healthy"].items():
        assert v == pytest.approx(healthy[k], abs=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_joint_limits(name):
    cfg, plant = config(name), hand(name).plant
    for fc in cfg["fingers"]:
        for jn in fc["joints"]:
            j = plant.GetJointByName(jn)
            lo, hi = j.position_lower_limits()[0], j.position_upper_limits()[0]
            assert lo < 0.0 < hi  # q = 0 (straight fingers) is inside the limits
            assert lo < cfg["healthy"][jn] < hi
            assert j.velocity_upper_limits()[0] == pytest.approx(6.0)
            assert j.velocity_lower_limits()[0] == pytest.approx(-6.0)
            if jn.endswith("_abd") and fc["name"] != "thumb":
                assert (lo, hi) == pytest.approx((-0.35, 0.35))
            else:
                assert -0.35 <= lo and hi <= 1.8
    root = ET.fromstring(GENERATORS[name]())
    for e in root.iter("limit"):
        assert float(e.get("effort")) > 0 and float(e.get("velocity")) > 0


def test_capsule_inertia_matches_drake():
    for r, length in [(0.01, 0.04), (0.0085, 0.016), (0.02, 0.001)]:
        m, axial, transverse = capsule_mass_inertia(r, length)
        M = SpatialInertia.SolidCapsuleWithDensity(DENSITY, r, length, [1.0, 0.0, 0.0])
        assert m == pytest.approx(M.get_mass(), rel=1e-12)
        Idrake = M.CalcRotationalInertia().CopyToFullMatrix3()
        assert np.diag(Idrake) == pytest.approx([axial, transverse, transverse], rel=1e-9)
    m, axial, transverse = capsule_mass_inertia(0.02, 0.0)  # a sphere
    assert axial == pytest.approx(transverse) and axial == pytest.approx(0.4 * m * 0.02**2)


@pytest.mark.parametrize("name", NAMES)
def test_inertias_are_physical(name):
    plant = hand(name).plant
    total = 0.0
    for i in range(1, plant.num_bodies()):
        body = plant.get_body(BodyIndex(i))
        M = body.default_spatial_inertia()
        assert M.IsPhysicallyValid()
        m = M.get_mass()
        assert m > 1e-4
        I_com = M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        eig = np.linalg.eigvalsh(I_com)
        assert eig.min() > 0
        a, b, c = eig
        assert a + b >= c * (1 - 1e-9) and a + c >= b and b + c >= a
        total += m
    # a human hand is ~0.4 kg; custom A is larger
    assert 0.2 < total < 1.0


def _cross_finger_distances(h: Hand) -> dict[tuple[str, str], float]:
    """Signed distance between collision geometries of bodies of different fingers."""
    q = h.query()
    owner = finger_of(h.spec)
    geoms = h.collision_geometries()
    out = {}
    for (ba, ga), (bb, gb) in itertools.combinations(
            [(b, g) for b, gs in geoms.items() for g in gs], 2):
        fa, fb = owner[ba], owner[bb]
        if fa == fb or "palm" in (fa, fb):
            continue
        out[(ba, bb)] = q.ComputeSignedDistancePairClosestPoints(ga, gb).distance
    return out


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("pose", ["zero", "healthy"])
def test_fingers_are_separated(name, pose):
    h = hand(name)
    h.set_zero() if pose == "zero" else h.set_healthy()
    d = _cross_finger_distances(h)
    assert len(d) > 0
    worst = min(d, key=d.get)
    print(f"{name} {pose}: closest cross-finger pair {worst} at {d[worst] * 1e3:.1f} mm")
    assert d[worst] > 1e-3, f"{worst} at {d[worst]:.4f} m"
    # distal bodies, pairwise, by Drake and by capsule geometry (segment-segment distance)
    for fa, fb in itertools.combinations(h.spec.fingers, 2):
        key = (fa.distal, fb.distal) if (fa.distal, fb.distal) in d else (fb.distal, fa.distal)
        seg = [_segment(h, f) for f in (fa, fb)]
        ref = _segment_distance(*seg[0], *seg[1]) - fa.segments[-1].radius - fb.segments[-1].radius
        assert d[key] == pytest.approx(ref, abs=1e-5)
        assert d[key] > 1e-3


def _segment(h: Hand, f: FingerSpec) -> tuple[np.ndarray, np.ndarray]:
    seg = f.segments[-1]
    X = h.plant.GetFrameByName(seg.link).CalcPoseInWorld(h.plant_context)
    return X.translation(), X.multiply([seg.length, 0.0, 0.0])


def _segment_distance(p1, q1, p2, q2) -> float:
    """Closest distance between segments [p1, q1] and [p2, q2] (dense search, then refine)."""
    s = np.linspace(0.0, 1.0, 201)
    a = p1 + s[:, None] * (q1 - p1)
    b = p2 + s[:, None] * (q2 - p2)
    i, j = np.unravel_index(np.argmin(np.linalg.norm(a[:, None] - b[None], axis=2)), (201, 201))

    def f(x):
        u, v = np.clip(x, 0.0, 1.0)
        return np.linalg.norm(p1 + u * (q1 - p1) - p2 - v * (q2 - p2))

    res = minimize(f, [s[i], s[j]], method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-12})
    return float(res.fun)


@pytest.mark.parametrize("name", NAMES)
def test_collision_overlaps_only_within_a_finger_or_with_the_palm(name):
    """Overlaps at q = 0 are limited to what the lead filters: a finger with itself or palm."""
    h = hand(name)
    h.set_zero()
    owner = finger_of(h.spec)
    inspector = h.scene_graph.model_inspector()
    for pair in h.query().ComputePointPairPenetration():
        fa = owner[h.plant.GetBodyFromFrameId(inspector.GetFrameId(pair.id_A)).name()]
        fb = owner[h.plant.GetBodyFromFrameId(inspector.GetFrameId(pair.id_B)).name()]
        assert fa == fb or "palm" in (fa, fb)


@pytest.mark.parametrize("name", NAMES)
def test_primitives_are_hydroelastic_compliant(name):
    """Every collision shape gets a compliant hydroelastic mesh; contact surfaces compute."""
    h = Hand(name, hydroelastic=True)
    h.set_healthy()
    inspector = h.scene_graph.model_inspector()
    ids = inspector.GetAllGeometryIds(Role.kProximity)
    assert len(ids) == 1 + 3 * len(h.spec.fingers)
    kinds = {inspector.GetShape(g).__class__.__name__ for g in ids}
    assert kinds == {"Box", "Capsule"}
    surfaces = h.query().ComputeContactSurfaces(HydroelasticContactRepresentation.kPolygon)
    # the only unfiltered overlaps are palm/proximal and knuckle-crossing pairs
    assert all(s.total_area() > 0 for s in surfaces)


def _fd(h: Hand, f: FingerSpec, joint: str, q0: float, eps: float = 1e-6) -> np.ndarray:
    h.set({joint: q0 + eps})
    a = h.tip(f)
    h.set({joint: q0 - eps})
    b = h.tip(f)
    h.set({joint: q0})
    return (a - b) / (2 * eps)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("pose", ["zero", "healthy"])
def test_positive_flexion_moves_fingertip_toward_palm_normal(name, pose):
    """Fingers curl toward +z and stay in their x-z plane; the thumb curls toward the index.

    (The thumb rests above the palm plane, so its flexion points across the palm, toward the
    fingers, with a -z part; it is checked against the index fingertip instead.)
    """
    h = hand(name)
    h.set_zero() if pose == "zero" else h.set_healthy()
    thumb, index = h.spec.fingers[:2]
    for f in h.spec.fingers:
        for j in f.flexion:
            q0 = 0.0 if pose == "zero" else j.healthy
            v = _fd(h, f, j.name, q0)
            if f is thumb:
                d = h.tip(index) - h.tip(thumb)
                assert v @ d > 0.4 * np.linalg.norm(v) * np.linalg.norm(d), (j.name, v, d)
                assert v[1] > 0.4 * np.linalg.norm(v)  # across the palm, toward +y
            else:
                assert v[2] > 0.2 * np.linalg.norm(v), (f.name, j.name, v)
                base_y = f.base_xyz[1] if pose == "zero" else h.tip(f)[1]
                assert abs(v[1]) < 1e-6 and h.tip(f)[1] == pytest.approx(base_y, abs=1e-12)
    if pose == "zero":  # straight fingers: every flexion joint moves the tip exactly along +z
        for f in h.spec.fingers[1:]:
            for k, j in enumerate(f.flexion):
                lever = sum(s.length for s in f.segments[k:])
                assert _fd(h, f, j.name, 0.0) == pytest.approx([0, 0, lever], abs=1e-7)


@pytest.mark.parametrize("name", NAMES)
def test_frame_conventions_at_zero(name):
    """Fingers straight along +x at q = 0; abduction toward +y; thumb at -y (right hand)."""
    h = hand(name)
    h.set_zero()
    thumb, *fingers = h.spec.fingers
    for f in fingers:
        tip = h.tip(f)
        base = np.array(f.base_xyz)
        length = sum(s.length for s in f.segments)
        assert tip == pytest.approx(base + [length, 0.0, 0.0], abs=1e-12)
        v = _fd(h, f, f.abduction.name, 0.0)
        assert v == pytest.approx([0.0, length, 0.0], abs=1e-7)
        assert h.tip(thumb)[1] < f.base_xyz[1] - 0.03  # right hand: the thumb is at -y
    assert [f.base_xyz[1] for f in fingers] == sorted(f.base_xyz[1] for f in fingers)
    # thumb: palmar abduction lifts the tip out of the palm plane (+z)
    v = _fd(h, thumb, thumb.abduction.name, 0.0)
    assert v[2] > 0.5 * np.linalg.norm(v)
    # distal pads: rounded, 8-10 mm
    for f in h.spec.fingers:
        assert 0.008 <= f.segments[-1].radius <= 0.010


@pytest.mark.parametrize("name", NAMES)
def test_thumb_opposes_each_finger(name):
    """Pad to pad: within limits, the thumb pad reaches each finger pad with opposed normals.

    The finger stays in a moderate range (no fist), the meeting point is in front of the palm.
    """
    h = Hand(name)
    thumb, *fingers = h.spec.fingers
    palm_top = h.spec.palm_size[2] / 2
    natural = [(-0.3, 0.3), (0.2, 1.2), (0.2, 1.3), (0.1, 0.9)]
    for f in fingers:
        names = [j.name for j in thumb.joints] + [j.name for j in f.joints]
        bounds = [(j.lower, j.upper) for j in thumb.joints] + natural

        def cost(x, f=f, names=names):
            h.set(dict(zip(names, x, strict=True)))
            (pa, na), (pb, nb) = h.pad(thumb), h.pad(f)
            return (np.sum((pa - pb) ** 2) / 0.002**2 + (1 + na @ nb) ** 2 / 0.3**2
                    + max(0.0, palm_top + 0.01 - pa[2]) ** 2 / 0.002**2)

        best = None
        starts = ([0.6, 0.5, 0.2, 0.2, 0.0, 0.8, 0.6, 0.3],
                  [1.0, 0.6, 0.0, 0.0, 0.2, 1.0, 0.4, 0.2])
        for x0 in starts:
            r = minimize(cost, x0, bounds=bounds, method="L-BFGS-B")
            best = r if best is None or r.fun < best.fun else best
        cost(best.x)
        (pa, na), (pb, nb) = h.pad(thumb), h.pad(f)
        gap = np.linalg.norm(pa - pb)
        angle = np.degrees(np.arccos(np.clip(-na @ nb, -1.0, 1.0)))
        assert gap < 0.002, (f.name, gap)
        assert angle < 50.0, (f.name, angle)
        assert pa[2] > palm_top
        print(f"{name} thumb-{f.name}: pad gap {gap * 1e3:.2f} mm, normals {angle:.1f} deg off")
