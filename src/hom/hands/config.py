"""Hand configs (YAML): fingers thumb→pinky, each finger's body and joints, poses.

A config names a hand description (URDF) and says, in the paper's terms, which link of
each finger is the *finger body* that carries the GCF ``L1`` (Methods B) and which joints
move it. It also holds the healthy pose ``θ_healthy`` of the motion planner (eq. 2) and a
pregrasp near pinching the cylinder with fingers 1 and 2 (Results A).

Configs are read with ``yaml.safe_load``; every problem is a :class:`~hom.errors.HomError`
naming the file and what to change.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from hom.errors import HomError


@dataclass(frozen=True)
class FingerConfig:
    """One finger: name, finger body (the GCF ``L1`` link) and joints, proximal first."""

    name: str
    body: str
    joints: tuple[str, ...]


@dataclass(frozen=True)
class Pregrasp:
    """Joint positions near pinching the cylinder, and the palm pose in the object frame.

    ``palm_in_object`` is ``(xyz, rpy)`` of the palm frame in the cylinder's body frame
    (origin at the cylinder centre, z along its axis).
    """

    joints: dict[str, float]
    palm_xyz: tuple[float, float, float]
    palm_rpy: tuple[float, float, float]


@dataclass(frozen=True)
class HandConfig:
    """A hand: description, palm link, fingers, healthy pose and pregrasp."""

    name: str
    path: Path
    description: str
    palm: str
    fingers: tuple[FingerConfig, ...]
    healthy: dict[str, float]
    pregrasp: Pregrasp | None = None
    effort_limit: float = 2.0
    velocity_limit: float = 6.0
    armature: float = 1e-3
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def joint_names(self) -> list[str]:
        """All finger joints, finger by finger, proximal to distal."""
        return [j for f in self.fingers for j in f.joints]

    def finger(self, key: int | str) -> FingerConfig:
        """A finger by 1-based number (paper numbering, thumb = 1) or by name."""
        if isinstance(key, int):
            if not 1 <= key <= len(self.fingers):
                raise HomError(f"{self.path}: hand {self.name!r} has no finger {key}")
            return self.fingers[key - 1]
        for f in self.fingers:
            if f.name == key:
                return f
        raise HomError(f"{self.path}: hand {self.name!r} has no finger named {key!r}")


def _require(data: dict, key: str, path: Path, kind: type | tuple[type, ...]) -> Any:
    if key not in data:
        raise HomError(f"{path}: missing key '{key}'; add it (see docs/hands.md for the schema)")
    value = data[key]
    if not isinstance(value, kind):
        kind_name = getattr(kind, "__name__", kind)
        raise HomError(f"{path}: '{key}' must be a {kind_name}, got {value!r}")
    return value


def _float_map(value: Any, path: Path, what: str) -> dict[str, float]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise HomError(f"{path}: '{what}' must map joint names to radians")
    out: dict[str, float] = {}
    for k, v in value.items():
        try:
            out[str(k)] = float(v)
        except (TypeError, ValueError):
            raise HomError(f"{path}: '{what}.{k}' must be a number, got {v!r}") from None
    return out


def _triple(value: Any, path: Path, what: str) -> tuple[float, float, float]:
    try:
        x, y, z = (float(v) for v in value)
    except (TypeError, ValueError):
        raise HomError(f"{path}: '{what}' must be three numbers, got {value!r}") from None
    return (x, y, z)


def parse_hand_config(data: Any, path: Path) -> HandConfig:
    """Validate a loaded YAML document and build a :class:`HandConfig`."""
    if not isinstance(data, dict):
        raise HomError(f"{path}: a hand config must be a YAML mapping "
                       "(name, description, palm, fingers, ...)")
    name = str(_require(data, "name", path, str))
    description = str(_require(data, "description", path, str))
    palm = str(_require(data, "palm", path, str))
    raw_fingers = _require(data, "fingers", path, list)
    if len(raw_fingers) < 2:
        raise HomError(f"{path}: 'fingers' lists {len(raw_fingers)} finger(s); "
                       "a hand needs two or more")
    fingers = []
    for i, f in enumerate(raw_fingers, start=1):
        if not isinstance(f, dict):
            raise HomError(f"{path}: finger {i} must be a mapping with name, body, joints")
        joints = f.get("joints")
        if not isinstance(joints, list) or not joints:
            raise HomError(f"{path}: finger {i} needs a non-empty 'joints' list")
        if "body" not in f:
            raise HomError(f"{path}: finger {i} needs a 'body' (the link that touches the object)")
        fingers.append(
            FingerConfig(name=str(f.get("name", f"finger{i}")), body=str(f["body"]),
                         joints=tuple(str(j) for j in joints))
        )
    all_joints = [j for f in fingers for j in f.joints]
    dup = {j for j in all_joints if all_joints.count(j) > 1}
    if dup:
        raise HomError(f"{path}: joints listed in more than one finger: {sorted(dup)}")
    healthy = _float_map(data.get("healthy"), path, "healthy")
    unknown = set(healthy) - set(all_joints)
    if unknown:
        raise HomError(f"{path}: 'healthy' names joints that no finger lists: {sorted(unknown)}")
    pregrasp = None
    if data.get("pregrasp") is not None:
        pg = data["pregrasp"]
        if not isinstance(pg, dict):
            raise HomError(f"{path}: 'pregrasp' must be a mapping with joints and palm_in_object")
        pio = pg.get("palm_in_object") or {}
        pregrasp = Pregrasp(
            joints=_float_map(pg.get("joints"), path, "pregrasp.joints"),
            palm_xyz=_triple(pio.get("xyz", (0, 0, 0)), path, "pregrasp.palm_in_object.xyz"),
            palm_rpy=_triple(pio.get("rpy", (0, 0, 0)), path, "pregrasp.palm_in_object.rpy"),
        )
    known = {"name", "description", "palm", "fingers", "healthy", "pregrasp",
             "effort_limit", "velocity_limit", "armature"}
    return HandConfig(
        name=name, path=path, description=description, palm=palm, fingers=tuple(fingers),
        healthy=healthy, pregrasp=pregrasp,
        effort_limit=float(data.get("effort_limit", 2.0)),
        velocity_limit=float(data.get("velocity_limit", 6.0)),
        armature=float(data.get("armature", 1e-3)),
        extra={k: v for k, v in data.items() if k not in known},
    )


def load_hand_config(path: Path) -> HandConfig:
    """Read and validate one hand config file."""
    path = Path(path)
    if not path.is_file():
        raise HomError(f"{path}: no such hand config file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise HomError(f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
    return parse_hand_config(data, path)
