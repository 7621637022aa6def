"""Preparing a hand description for simulation.

Vendor URDFs are rarely ready for a floating palm: the palm may not be the root (the Orca
V2 hangs from a stand through a wrist joint), and mesh URIs may be relative or ROS
``package://`` URIs. :func:`prepare_urdf` writes a copy into the user cache (keyed by the
content of its inputs) that keeps only the palm's subtree and names every mesh by an
absolute path. The vendor's files are never modified.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from hom.cache import content_key, entry_dir
from hom.errors import HomError

PREP_VERSION = "2"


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


def prepare_urdf(urdf_path: Path, palm: str, max_hull_vertices: int = 64) -> Path:
    """Write the palm-rooted, absolute-path copy of a URDF into the cache; return its path.

    With ``max_hull_vertices`` (0 keeps the vendor's meshes), each link's collision meshes
    become one simplified convex hull (:mod:`hom.geometry.collision`).
    """
    urdf_path = Path(urdf_path).resolve()
    tree = parse_urdf(urdf_path)
    root = tree.getroot()
    keep = palm_subtree(root, palm, urdf_path)
    for link in list(root.findall("link")):
        if link.get("name") not in keep:
            root.remove(link)
    for joint in list(root.findall("joint")):
        ends = (joint.find("parent").get("link"), joint.find("child").get("link"))
        if not set(ends) <= keep:
            root.remove(joint)
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename")
        if fn is None:
            raise HomError(f"{urdf_path}: a <mesh> element has no filename attribute")
        resolved = resolve_uri(fn, urdf_path)
        if not resolved.is_file():
            raise HomError(f"{urdf_path}: mesh file {resolved} (from {fn!r}) does not exist; "
                           "restore it or fix the filename")
        mesh.set("filename", str(resolved))
    meshes = sorted({m.get("filename") for m in root.iter("mesh")})
    key = content_key(PREP_VERSION, palm, str(max_hull_vertices), urdf_path.read_bytes(),
                      *(Path(m).read_bytes() for m in meshes))
    folder = entry_dir("hands", key)
    out = folder / f"{urdf_path.stem}.palm.urdf"
    if out.is_file():
        return out
    if max_hull_vertices:
        simplify_collisions(root, folder, max_hull_vertices, urdf_path)
    out.write_text(ET.tostring(root, encoding="unicode"))
    return out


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
