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

from hom.cache import content_key, entry_dir
from hom.errors import HomError

PREP_VERSION = "1"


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


def prepare_urdf(urdf_path: Path, palm: str) -> Path:
    """Write the palm-rooted, absolute-path copy of a URDF into the cache; return its path."""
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
    text = ET.tostring(root, encoding="unicode")
    key = content_key(PREP_VERSION, palm, urdf_path.read_bytes(), text)
    out = entry_dir("hands", key) / f"{urdf_path.stem}.palm.urdf"
    if not out.is_file():
        out.write_text(text)
    return out
