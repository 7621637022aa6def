"""Preparing a hand description for simulation.

Vendor URDFs are rarely ready for a floating palm: the palm may not be the root (the Orca
V2 hangs from a stand through a wrist joint), and mesh URIs may be relative or ROS
``package://`` URIs. :func:`prepare_urdf` writes a copy into the user cache (keyed by the
content of its inputs) that keeps only the palm's subtree and names every mesh by an
absolute path. The vendor's files are never modified.

Preparing also makes the description usable as vendors ship it: millimetre meshes are
scaled, zero or non-physical inertias replaced by the mesh's (with a warning), STL/DAE
visuals converted to OBJ with normals, inverted joint limits reported. An MJCF file is
passed through (Drake's parser reads it).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hom.cache import content_key, entry_dir, write_atomic
from hom.errors import HomError

PREP_VERSION = "3"
MM_EXTENT = 1.0  # m: a hand mesh larger than this at scale 1 is in millimetres
DENSITY = 1100.0  # kg/m^3, for a link whose inertia is computed from its mesh


def parse_urdf(path: Path) -> ET.ElementTree:
    """Parse a URDF, turning XML errors into one clear message."""
    try:
        return ET.parse(path)
    except ET.ParseError as e:
        raise HomError(f"{path}: malformed XML ({e}); fix the file or re-export it") from None
    except OSError as e:
        raise HomError(f"{path}: cannot read ({e.strerror})") from None


def find_package_root(start: Path, package: str) -> Path | None:
    """The folder of the nearest ``package.xml`` declaring ``package``, searching upward."""
    for d in [start, *start.parents]:
        pkg = d / "package.xml"
        if pkg.is_file():
            try:
                name = ET.parse(pkg).getroot().findtext("name")
            except ET.ParseError:
                name = None
            if name is not None and name.strip() == package:
                return d
            if d.name == package:
                return d
    return None


def resolve_uri(uri: str, urdf_path: Path) -> Path:
    """An absolute path for a mesh ``filename`` as a URDF writes it."""
    if uri.startswith("package://"):
        rest = uri[len("package://"):]
        package, _, rel = rest.partition("/")
        root = find_package_root(urdf_path.parent, package)
        if root is None:
            raise HomError(
                f"{urdf_path}: cannot resolve {uri!r}: no package.xml for package {package!r} in "
                f"{urdf_path.parent} or above; keep the vendor folder intact (with its package.xml)"
            )
        return (root / rel).resolve()
    if uri.startswith("file://"):
        return Path(uri[len("file://"):]).resolve()
    p = Path(uri)
    return p if p.is_absolute() else (urdf_path.parent / p).resolve()


def palm_subtree(root: ET.Element, palm: str, path: Path) -> set[str]:
    """Names of the links in the subtree rooted at the palm link."""
    links = {e.get("name") for e in root.findall("link")}
    if palm not in links:
        raise HomError(f"{path}: no link named {palm!r}; links are {sorted(links)[:12]}...")
    children: dict[str, list[str]] = {}
    for j in root.findall("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            raise HomError(f"{path}: joint {j.get('name')!r} lacks a parent or child element")
        children.setdefault(parent.get("link"), []).append(child.get("link"))
    keep, stack = set(), [palm]
    while stack:
        link = stack.pop()
        if link in keep:
            continue
        keep.add(link)
        stack.extend(children.get(link, []))
    return keep


@dataclass
class Prepared:
    """A prepared description: the Drake-ready file and what preparing it changed."""

    path: Path
    mesh_units: str = "m"  # the units the vendor's meshes were found (or declared) in
    warnings: list[str] = field(default_factory=list)
    fmt: str = "urdf"  # "urdf" or "mjcf"


def description_format(path: Path) -> str:
    """``"mjcf"`` for a MuJoCo XML file (root ``<mujoco>``), else ``"urdf"``."""
    root = parse_urdf(path).getroot()
    if root.tag == "mujoco":
        return "mjcf"
    if root.tag != "robot":
        raise HomError(f"{path}: root element <{root.tag}> is neither a URDF <robot> nor an "
                       "MJCF <mujoco>; pass the hand's .urdf or MuJoCo .xml file")
    return "urdf"


def root_link(root: ET.Element, path: Path) -> str:
    """The URDF's root link: the one that is no joint's child."""
    links = [e.get("name") for e in root.findall("link")]
    children = {j.find("child").get("link") for j in root.findall("joint")
                if j.find("child") is not None}
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise HomError(f"{path}: expected one root link, found {roots}; every link but one "
                       "must be the child of a joint")
    return roots[0]


def prepare_urdf(urdf_path: Path, palm: str | None, max_hull_vertices: int = 64,
                 mesh_units: str = "auto") -> Path:
    """Write the palm-rooted, absolute-path copy of a URDF into the cache; return its path.

    See :func:`prepare_description` (this returns only the prepared file's path).
    """
    return prepare_description(urdf_path, palm, max_hull_vertices, mesh_units).path


def prepare_description(path: Path, palm: str | None, max_hull_vertices: int = 64,
                        mesh_units: str = "auto") -> Prepared:
    """Make a vendor's hand description ready for Drake, cached by content.

    For a URDF: keep the palm's subtree (``palm=None`` keeps the whole tree), resolve
    ``package://`` URIs and relative paths, check joint limits, scale millimetre meshes
    (``mesh_units``: ``"auto"`` detects them, or ``"m"`` / ``"mm"``), replace zero or
    non-physical inertias by the mesh's (with a warning), convert STL/DAE visuals to OBJ
    with normals (Drake's renderer ignores others), and, with ``max_hull_vertices`` (0
    keeps the vendor's meshes), make each link's collision meshes one simplified convex
    hull (:mod:`hom.geometry.collision`). An MJCF file is returned as is (Drake's parser
    reads it and resolves its meshes itself).
    """
    if mesh_units not in ("auto", "m", "mm"):
        raise HomError(f"mesh_units must be auto, m or mm, got {mesh_units!r}")
    path = Path(path).resolve()
    if description_format(path) == "mjcf":
        return Prepared(path, "m", [], "mjcf")
    tree = parse_urdf(path)
    root = tree.getroot()
    palm = palm or root_link(root, path)
    keep = palm_subtree(root, palm, path)
    for link in list(root.findall("link")):
        if link.get("name") not in keep:
            root.remove(link)
    for joint in list(root.findall("joint")):
        ends = (joint.find("parent").get("link"), joint.find("child").get("link"))
        if not set(ends) <= keep:
            root.remove(joint)
    check_joint_limits(root, path)
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename")
        if fn is None:
            raise HomError(f"{path}: a <mesh> element has no filename attribute")
        resolved = resolve_uri(fn, path)
        if not resolved.is_file():
            raise HomError(f"{path}: mesh file {resolved} (from {fn!r}) does not exist; "
                           "restore it or fix the filename")
        mesh.set("filename", str(resolved))
    meshes = sorted({m.get("filename") for m in root.iter("mesh")})
    key = content_key(PREP_VERSION, palm, str(max_hull_vertices), mesh_units, path.read_bytes(),
                      *(Path(m).read_bytes() for m in meshes))
    folder = entry_dir("hands", key)
    out = folder / f"{path.stem}.palm.urdf"
    notes = folder / "notes.json"
    if out.is_file() and notes.is_file():
        d = json.loads(notes.read_text())
        return Prepared(out, d["mesh_units"], d["warnings"])
    warnings: list[str] = []
    units = apply_mesh_units(root, mesh_units, path, warnings)
    fix_inertials(root, path, warnings)
    convert_meshes(root, folder, convert_collisions=not max_hull_vertices)
    if max_hull_vertices:
        simplify_collisions(root, folder, max_hull_vertices, path)
    text = ET.tostring(root, encoding="unicode")
    write_atomic(out, lambda p: p.write_text(text))
    write_atomic(notes, lambda p: p.write_text(json.dumps({"mesh_units": units,
                                                           "warnings": warnings})))
    return Prepared(out, units, warnings)


def check_joint_limits(root: ET.Element, path: Path) -> None:
    """Inverted limits (lower > upper) of a revolute or prismatic joint are an error."""
    for j in root.findall("joint"):
        lim = j.find("limit")
        if j.get("type") not in ("revolute", "prismatic") or lim is None:
            continue
        try:
            lo, hi = float(lim.get("lower", "0")), float(lim.get("upper", "0"))
        except ValueError:
            raise HomError(f"{path}: joint {j.get('name')!r} has a non-numeric <limit>") from None
        if lo > hi:
            raise HomError(f"{path}: joint {j.get('name')!r} has inverted limits (lower {lo} > "
                           f"upper {hi}); swap them in its <limit> element")


def _mesh_scale(m: ET.Element) -> np.ndarray:
    return np.array([float(v) for v in m.get("scale", "1 1 1").split()])


def mesh_extent(path: Path) -> float:
    """The largest side of a mesh file's bounding box, in the file's own units."""
    from hom.geometry.collision import load_vertices

    V = load_vertices(path, np.ones(3))
    return float((V.max(axis=0) - V.min(axis=0)).max())


def apply_mesh_units(root: ET.Element, mesh_units: str, path: Path,
                     warnings: list[str]) -> str:
    """Scale every mesh by 0.001 if the meshes are in millimetres; return ``"m"`` or ``"mm"``.

    ``"auto"``: a hand's link is far smaller than a metre, so a mesh whose extent (at its
    URDF scale) exceeds :data:`MM_EXTENT` is taken to be in millimetres.
    """
    elems = list(root.iter("mesh"))
    if mesh_units == "auto":
        sizes = {}
        for m in elems:
            fn = m.get("filename")
            if fn not in sizes:
                sizes[fn] = mesh_extent(Path(fn))
        big = [(fn, sizes[fn] * float(_mesh_scale(m).max())) for m in elems
               for fn in [m.get("filename")]]
        big = [(fn, e) for fn, e in big if e > MM_EXTENT]
        mesh_units = "mm" if big else "m"
        if big:
            fn, e = max(big, key=lambda t: t[1])
            warnings.append(f"meshes are in millimetres (e.g. {Path(fn).name} is {e:.0f} units "
                            "across); scaled by 0.001")
    if mesh_units == "mm":
        for m in elems:
            m.set("scale", " ".join(f"{v * 1e-3:g}" for v in _mesh_scale(m)))
    return mesh_units


def _inertia_ok(mass: float, J: np.ndarray) -> bool:
    """Positive mass, positive definite inertia satisfying the triangle inequality."""
    if not mass > 0 or not np.all(np.isfinite(J)):
        return False
    ev = np.linalg.eigvalsh(0.5 * (J + J.T))
    if ev.min() <= 0:
        return False
    a, b, c = ev
    return bool(a + b >= c * (1 - 1e-9))


def _read_inertial(inertial: ET.Element | None) -> tuple[float, np.ndarray]:
    if inertial is None:
        return 0.0, np.zeros((3, 3))
    m = inertial.find("mass")
    mass = float(m.get("value", "0")) if m is not None else 0.0
    e = inertial.find("inertia")
    g = (lambda k: float(e.get(k, "0"))) if e is not None else (lambda k: 0.0)
    J = np.array([[g("ixx"), g("ixy"), g("ixz")],
                  [g("ixy"), g("iyy"), g("iyz")],
                  [g("ixz"), g("iyz"), g("izz")]])
    return mass, J


def fix_inertials(root: ET.Element, path: Path, warnings: list[str]) -> None:
    """Replace a moving link's missing, zero or non-physical inertia by its mesh's.

    The mesh's volume integrals need a closed (watertight) mesh; a link without one is an
    error. The vendor's mass is kept if positive, else the mesh volume at
    :data:`DENSITY` gives it.
    """
    moving = {j.find("child").get("link") for j in root.findall("joint")
              if j.get("type") not in ("fixed", None)}
    for link in root.findall("link"):
        name = link.get("name")
        inertial = link.find("inertial")
        mass, J = _read_inertial(inertial)
        if name not in moving and (inertial is None or (mass == 0 and not J.any())):
            continue  # a massless welded link (a tip frame, a sensor) is fine
        if _inertia_ok(mass, J):
            continue
        new_mass, com, I_com, src = mesh_inertia(link, mass, path)
        if inertial is not None:
            link.remove(inertial)
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "origin", {"xyz": " ".join(f"{v:.9g}" for v in com),
                                           "rpy": "0 0 0"})
        ET.SubElement(inertial, "mass", {"value": f"{new_mass:.9g}"})
        keys = {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2), "iyy": (1, 1), "iyz": (1, 2),
                "izz": (2, 2)}
        ET.SubElement(inertial, "inertia", {k: f"{I_com[i, j]:.9g}" for k, (i, j) in keys.items()})
        warnings.append(f"link {name!r}: mass {mass:g} kg / inertia not physical; replaced by "
                        f"the inertia of {src} ({new_mass * 1e3:.1f} g); check it")


def mesh_inertia(link: ET.Element, mass: float, path: Path):
    """Mass, centre of mass and inertia about it (link frame) of a link's meshes."""
    import trimesh

    name = link.get("name")
    elems = [(e, e.find("geometry").find("mesh")) for tag in ("collision", "visual")
             for e in link.findall(tag)
             if e.find("geometry") is not None and e.find("geometry").find("mesh") is not None]
    if not elems:
        raise HomError(f"{path}: link {name!r} has zero or non-physical inertia (mass {mass:g}) "
                       "and no mesh to compute it from; give it a valid <inertial>")
    tag = elems[0][0].tag
    elems = [(e, m) for e, m in elems if e.tag == tag]
    parts = []
    for e, m in elems:
        fn = Path(m.get("filename"))
        tm = load_mesh(fn)
        tm.merge_vertices()
        if not tm.is_watertight:
            raise HomError(f"{fn}: mesh of link {name!r} is not watertight, but the link's "
                           "inertia is zero or non-physical and must be computed from a closed "
                           "mesh; repair the mesh (close its holes) or give the link a valid "
                           "<inertial>")
        T = _origin(e)
        tm.vertices = (np.asarray(tm.vertices) * _mesh_scale(m)) @ T[:3, :3].T + T[:3, 3]
        if tm.volume < 0:
            tm.invert()
        parts.append(tm)
    whole = trimesh.util.concatenate(parts)
    vol = float(whole.volume)
    if not vol > 0:
        raise HomError(f"{path}: link {name!r}: its mesh encloses no volume; give it a valid "
                       "<inertial>")
    new_mass = mass if mass > 0 else DENSITY * vol
    com = np.asarray(whole.center_mass, float)
    I_com = np.asarray(whole.moment_inertia, float) * (new_mass / vol)  # trimesh: density 1
    return new_mass, com, I_com, f"its {tag} mesh at {new_mass / vol:.0f} kg/m^3"


def convert_meshes(root: ET.Element, folder: Path, convert_collisions: bool) -> None:
    """Convert visual (and, if asked, collision) meshes Drake cannot use to OBJ with normals.

    Drake's VTK renderer ignores ``.stl``/``.dae`` and rejects OBJ without normals; its
    convex hulls need OBJ, VTK or glTF.
    """
    tags = ("visual", "collision") if convert_collisions else ("visual",)
    done: dict[str, str] = {}
    for tag in tags:
        for e in root.iter(tag):
            geom = e.find("geometry")
            m = geom.find("mesh") if geom is not None else None
            if m is None:
                continue
            fn = m.get("filename")
            if not _needs_conversion(Path(fn)):
                continue
            if fn not in done:
                out = folder / f"{Path(fn).stem}_{content_key(fn)[:8]}.obj"
                tm = load_mesh(Path(fn))
                tm.merge_vertices()
                write_atomic(out, lambda p, tm=tm: p.write_text(_obj_with_normals(tm)))
                done[fn] = str(out)
            m.set("filename", done[fn])


def load_mesh(path: Path):
    """A mesh file as one ``trimesh.Trimesh`` (STL, OBJ, PLY; DAE needs pycollada)."""
    import trimesh

    try:
        tm = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for bad files
        raise HomError(f"{path}: cannot read mesh ({e}); re-export it as OBJ or STL") from None
    if len(tm.vertices) == 0 or len(tm.faces) == 0:
        raise HomError(f"{path}: mesh has no triangles; re-export it as OBJ or STL")
    return tm


def _needs_conversion(fn: Path) -> bool:
    suffix = fn.suffix.lower()
    if suffix in (".gltf", ".glb", ".vtk"):
        return False
    if suffix == ".obj":
        with open(fn, errors="ignore") as f:
            return not any(line.startswith("vn ") for line in f)
    return True


def _obj_with_normals(tm) -> str:
    V = np.asarray(tm.vertices, float)
    N = np.asarray(tm.vertex_normals, float)
    F = np.asarray(tm.faces, int)
    lines = [f"v {x:.7g} {y:.7g} {z:.7g}" for x, y, z in V]
    lines += [f"vn {x:.5f} {y:.5f} {z:.5f}" for x, y, z in N]
    lines += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}" for a, b, c in F]
    return "\n".join(lines) + "\n"


def _origin(elem) -> np.ndarray:
    """The 4x4 transform of a URDF ``<origin xyz rpy>`` child (identity if absent)."""
    from hom.spatial import make_T, rotation_from_rpy

    o = elem.find("origin")
    if o is None:
        return np.eye(4)
    xyz = [float(v) for v in o.get("xyz", "0 0 0").split()]
    rpy = [float(v) for v in o.get("rpy", "0 0 0").split()]
    return make_T(rotation_from_rpy(rpy), xyz)


def simplify_collisions(root: ET.Element, folder: Path, max_vertices: int, urdf: Path) -> None:
    """Replace each link's collision meshes by one convex hull of at most ``max_vertices``.

    Primitive collision shapes are kept. The hull OBJ files go next to the prepared URDF.
    """
    from hom.geometry.collision import load_vertices, simplified_hull, write_obj

    for link in root.findall("link"):
        mesh_cols = [c for c in link.findall("collision")
                     if c.find("geometry") is not None and c.find("geometry").find("mesh")
                     is not None]
        if not mesh_cols:
            continue
        pts = []
        for c in mesh_cols:
            m = c.find("geometry").find("mesh")
            scale = np.array([float(v) for v in m.get("scale", "1 1 1").split()])
            V = load_vertices(Path(m.get("filename")), scale)
            T = _origin(c)
            pts.append(V @ T[:3, :3].T + T[:3, 3])
            link.remove(c)
        try:
            V, F = simplified_hull(np.vstack(pts), max_vertices)
        except HomError as e:
            raise HomError(f"{urdf}: link {link.get('name')!r}: {e}") from None
        name = f"{link.get('name')}_hull.obj".replace("/", "_")
        write_obj(folder / name, V, F)
        col = ET.SubElement(link, "collision", {"name": f"{link.get('name')}_hull"})
        geom = ET.SubElement(col, "geometry")
        ET.SubElement(geom, "mesh", {"filename": str(folder / name)})
