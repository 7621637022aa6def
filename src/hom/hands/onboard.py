"""Onboarding a vendor's hand: detect palm, fingers and thumb, and write a hand config.

``hom hand init PATH`` takes a URDF or MJCF as the vendor ships it. The description is
prepared for Drake (:func:`hom.hands.description.prepare_description`), parsed into a
``MultibodyPlant``, and the hand's structure is read from the plant, so both formats go
through the same detection:

* **palm**: the lowest common ancestor of every chain that ends in a leaf and has a
  moving joint, lifted to the top of its welded group (so the palm need not be the root,
  e.g. a wrist above it, and fingers may hang from a plate welded to it);
* **fingers**: the kinematic chains from the palm to the leaves; a finger's *body* (the
  paper's ``L1``, Methods B) is the last body moved by a joint that has collision geometry
  (welded tip links belong to it);
* **thumb**: the finger whose base is farthest from the other bases, its score raised by
  how much its direction opposes theirs; the others are ordered thumb→pinky by their base
  positions along the palm's lateral axis;
* **healthy pose** (``θ_healthy`` of eq. 2): mid-flexion, 35 % of the way from zero to
  the farther limit, zero for joints whose range is symmetric (abduction);
* **pregrasp**: :func:`hom.hands.pregrasp.suggest_pregrasp` on the written config.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from hom.errors import HomError
from hom.hands.description import Prepared, parse_urdf, prepare_description

FINGER_NAMES = {2: ["thumb", "index"], 3: ["thumb", "index", "middle"],
                4: ["thumb", "index", "middle", "ring"],
                5: ["thumb", "index", "middle", "ring", "pinky"]}
HEALTHY_FRACTION = 0.35  # of the way from 0 to the farther limit
SYMMETRIC = 0.25  # |lo + hi| < SYMMETRIC * (hi - lo): an abduction-like joint, healthy 0


@dataclass
class DetectedFinger:
    """One finger chain: body, joints (proximal first), limits, base and tip in the palm frame."""

    name: str
    body: str
    joints: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    axes_P: np.ndarray  # joint axes in the palm frame at q = 0, one row per joint
    base_P: np.ndarray
    tip_P: np.ndarray


@dataclass
class Detection:
    """What :func:`detect_hand` found in a description."""

    source: Path
    prepared: Prepared
    palm: str
    fingers: list[DetectedFinger]
    healthy: dict[str, float]
    effort_limit: float
    thumb_scores: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def load_plant(path: Path):
    """Parse a prepared description into a finalized plant with geometry; ``(plant, inst)``."""
    from pydrake.multibody.parsing import Parser

    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
    try:
        insts = Parser(plant, sg).AddModels(str(path))
    except RuntimeError as e:
        raise HomError(f"{path}: Drake could not load it: {str(e).splitlines()[0]}") from None
    if len(insts) != 1:
        raise HomError(f"{path}: holds {len(insts)} models; pass a file with one hand")
    plant.Finalize()
    return plant, insts[0]


def _tree(plant, inst):
    """Parent joint of each body and children of each body (world-attached joints skipped)."""
    parent_joint, children = {}, {}
    world = plant.world_body().index()
    for ji in plant.GetJointIndices(inst):
        j = plant.get_joint(ji)
        if j.parent_body().index() == world:
            continue
        parent_joint[j.child_body().index()] = j
        children.setdefault(j.parent_body().index(), []).append(j.child_body().index())
    return parent_joint, children


def _path_to_root(b, parent_joint) -> list:
    out = [b]
    while b in parent_joint:
        b = parent_joint[b].parent_body().index()
        out.append(b)
    return out[::-1]


def find_palm(plant, inst, source: Path):
    """The palm body: where the moving chains to the leaves branch (see module docstring)."""
    parent_joint, children = _tree(plant, inst)
    bodies = list(plant.GetBodyIndices(inst))
    leaves = [b for b in bodies if b not in children]
    paths = []
    for leaf in leaves:
        p = _path_to_root(leaf, parent_joint)
        if any(parent_joint[b].num_velocities() > 0 for b in p[1:]):
            paths.append(p)
    if len(paths) < 2:
        raise HomError(f"{source}: found {len(paths)} moving chain(s) and no branching fingers; "
                       "hom needs a hand with two or more fingers branching from a palm (is "
                       "this a single finger or an arm?)")
    lca = None
    for k in range(min(len(p) for p in paths)):
        if len({p[k] for p in paths}) == 1:
            lca = paths[0][k]
        else:
            break
    if lca is None:
        raise HomError(f"{source}: the moving chains share no body; cannot find the palm")
    # Lift to the top of the welded group: the palm proper, above a welded plate.
    while lca in parent_joint and parent_joint[lca].num_velocities() == 0:
        lca = parent_joint[lca].parent_body().index()
    return plant.get_body(lca), paths


def _has_collision(plant, body) -> bool:
    return any(plant.GetCollisionGeometriesForBody(b) for b in plant.GetBodiesWeldedTo(body))


def detect_chains(plant, inst, palm, paths, source: Path) -> list[dict]:
    """Moving chains from the palm to the leaves: joints, finger body, leaf body."""
    parent_joint, _ = _tree(plant, inst)
    chains = []
    for p in paths:
        if palm.index() not in p:
            continue
        below = p[p.index(palm.index()) + 1:]
        joints = [parent_joint[b] for b in below if parent_joint[b].num_velocities() > 0]
        if not joints:
            continue
        bad = [j.name() for j in joints if j.num_velocities() != 1]
        if bad:
            raise HomError(f"{source}: joints {bad} are not revolute or prismatic; hom "
                           "fingers need 1-DoF joints")
        movers = [b for b in below if parent_joint[b].num_velocities() > 0]
        body = next((plant.get_body(b) for b in reversed(movers)
                     if _has_collision(plant, plant.get_body(b))), None)
        if body is None:
            raise HomError(f"{source}: the chain to {plant.get_body(p[-1]).name()!r} has no "
                           "collision geometry; add <collision> elements to its links")
        keep = joints[:[j.child_body().index() for j in joints].index(body.index()) + 1]
        chains.append({"joints": keep, "body": body, "leaf": plant.get_body(p[-1])})
    # Side branches (a sensor frame off a finger link) repeat a finger's joints: keep the
    # longest chain of each set.
    chains.sort(key=lambda c: -len(c["joints"]))
    out: list[dict] = []
    for c in chains:
        names = [j.name() for j in c["joints"]]
        if any(names == [j.name() for j in o["joints"]][:len(names)] for o in out):
            continue
        shared = [n for o in out for n in names if n in {j.name() for j in o["joints"]}]
        if shared:
            raise HomError(f"{source}: finger chains share joints {shared}; hom needs fingers "
                           "that are separate chains from the palm (set palm and fingers by "
                           "hand in the config)")
        out.append(c)
    if len(out) < 2:
        raise HomError(f"{source}: below palm {palm.name()!r} there is {len(out)} finger chain; "
                       "hom needs a hand with two or more branching fingers")
    return out


def _joint_axis_P(plant, ctx, joint, X_WP) -> np.ndarray:
    from pydrake.multibody.tree import RevoluteJoint

    a = np.asarray(joint.revolute_axis() if isinstance(joint, RevoluteJoint)
                   else joint.translation_axis(), float)
    R_WJ = joint.frame_on_child().CalcPoseInWorld(ctx).rotation().matrix()
    return X_WP.rotation().matrix().T @ (R_WJ @ a)


def order_fingers(chains: list[dict], plant, ctx, palm) -> tuple[list[DetectedFinger], dict]:
    """Identify the thumb and order the fingers thumb→pinky (module docstring)."""
    X_WP = palm.EvalPoseInWorld(ctx)
    X_PW = X_WP.inverse()
    fingers = []
    for c in chains:
        j0 = c["joints"][0]
        base = X_PW.multiply(j0.frame_on_child().CalcPoseInWorld(ctx).translation())
        tip = X_PW.multiply(c["leaf"].EvalPoseInWorld(ctx).translation())
        if np.linalg.norm(tip - base) < 1e-6:
            tip = X_PW.multiply(c["body"].EvalPoseInWorld(ctx).translation())
        fingers.append(DetectedFinger(
            name="", body=c["body"].name(), joints=tuple(j.name() for j in c["joints"]),
            lower=np.array([j.position_lower_limits()[0] for j in c["joints"]]),
            upper=np.array([j.position_upper_limits()[0] for j in c["joints"]]),
            axes_P=np.array([_joint_axis_P(plant, ctx, j, X_WP) for j in c["joints"]]),
            base_P=base, tip_P=tip))
    n = len(fingers)
    B = np.array([f.base_P for f in fingers])
    D = np.array([(f.tip_P - f.base_P) / (np.linalg.norm(f.tip_P - f.base_P) + 1e-12)
                  for f in fingers])
    scores = {}
    for i in range(n):
        others = [k for k in range(n) if k != i]
        spread = np.linalg.norm(B[i] - B[others].mean(axis=0))
        scale = np.median([np.linalg.norm(B[a] - B[b]) for a in others for b in others
                           if a < b]) if n > 2 else spread
        d_o = D[others].mean(axis=0)
        d_o /= np.linalg.norm(d_o) + 1e-12
        opposition = 1.0 - float(D[i] @ d_o)  # 0 parallel to the others, 2 opposite
        scores[i] = float(spread / (scale + 1e-9) * (1.0 + opposition))
    thumb = max(scores, key=scores.get)
    rest = [k for k in range(n) if k != thumb]
    if len(rest) > 1:
        x_f = D[rest].mean(axis=0)
        x_f /= np.linalg.norm(x_f) + 1e-12
        Bp = B[rest] - np.outer(B[rest] @ x_f, x_f)
        Bc = Bp - Bp.mean(axis=0)
        lateral = np.linalg.svd(Bc, full_matrices=False)[2][0]
        if (B[thumb] - B[rest].mean(axis=0)) @ lateral > 0:
            lateral = -lateral
        rest.sort(key=lambda k: float(B[k] @ lateral))
    order = [thumb, *rest]
    names = FINGER_NAMES.get(n, ["thumb", *(f"finger{k}" for k in range(2, n + 1))])
    out = []
    for name, k in zip(names, order, strict=True):
        fingers[k].name = name
        out.append(fingers[k])
    return out, {fingers[k].name: scores[k] for k in order}


def healthy_pose(fingers: list[DetectedFinger]) -> dict[str, float]:
    """Mid-flexion within the limits: ``HEALTHY_FRACTION`` toward the farther limit."""
    out = {}
    for f in fingers:
        for name, lo, hi in zip(f.joints, f.lower, f.upper, strict=True):
            if not np.isfinite(lo) or not np.isfinite(hi):
                q = 0.0
            elif abs(lo + hi) < SYMMETRIC * (hi - lo):
                q = 0.0
            else:
                far = hi if abs(hi) >= abs(lo) else lo
                q = HEALTHY_FRACTION * far
            out[name] = float(np.clip(q, lo, hi))
    return out


def urdf_effort_limit(source: Path, joints: list[str]) -> float | None:
    """The largest ``<limit effort>`` over the finger joints of a URDF (None if absent)."""
    root = parse_urdf(source).getroot()
    if root.tag != "robot":
        return None
    eff = []
    for j in root.findall("joint"):
        lim = j.find("limit")
        if j.get("name") in joints and lim is not None and lim.get("effort"):
            try:
                eff.append(float(lim.get("effort")))
            except ValueError:
                pass
    eff = [e for e in eff if 0 < e < 100]
    return max(eff) if eff else None


def detect_hand(source: Path, mesh_units: str = "auto") -> Detection:
    """Prepare a vendor description and detect palm, fingers, thumb and healthy pose."""
    source = Path(source).resolve()
    if not source.is_file():
        raise HomError(f"{source}: no such file; pass the hand's .urdf or MuJoCo .xml")
    full = prepare_description(source, None, mesh_units=mesh_units)
    plant, inst = load_plant(full.path)
    palm, paths = find_palm(plant, inst, source)
    prepared = full
    if full.fmt == "urdf":
        prepared = prepare_description(source, palm.name(), mesh_units=mesh_units)
        plant, inst = load_plant(prepared.path)
        palm = plant.GetBodyByName(palm.name(), inst)
        _, paths = find_palm(plant, inst, source)
    chains = detect_chains(plant, inst, palm, paths, source)
    ctx = plant.CreateDefaultContext()
    fingers, scores = order_fingers(chains, plant, ctx, palm)
    notes = []
    effort = urdf_effort_limit(source, [j for f in fingers for j in f.joints])
    if effort is None:
        effort = 2.0
        notes.append("no joint effort limits in the description; effort_limit 2.0 N*m assumed")
    return Detection(source=source, prepared=prepared, palm=palm.name(), fingers=fingers,
                     healthy=healthy_pose(fingers), effort_limit=float(effort),
                     thumb_scores=scores, notes=notes)


def _description_ref(source: Path, config_path: Path) -> str:
    """The description path as the config writes it: relative if under the config's folder."""
    folder = config_path.resolve().parent
    try:
        return str(source.relative_to(folder))
    except ValueError:
        return str(source)


def config_yaml(det: Detection, name: str, config_path: Path) -> str:
    """The hand config text, with comments on what a person may want to adjust."""
    desc = _description_ref(det.source, config_path)
    thumb_alt = sorted(det.thumb_scores.items(), key=lambda t: -t[1])
    lines = [
        f"# Hand config generated by `hom hand init` from {det.source}",
        f"# on {time.strftime('%Y-%m-%d')}. Check it with `hom hand check {config_path.name}`.",
        "# Everything below was detected; the comments say what to adjust if it is wrong.",
        f"name: {name}",
        f"description: {desc}",
        f"palm: {det.palm}   # where the finger chains branch; set another link if wrong",
    ]
    for w in det.prepared.warnings:
        lines.append(f"# WARNING (prepare): {w}")
    if det.prepared.fmt == "urdf":
        lines.append(f"mesh_units: {det.prepared.mesh_units}   # detected from the mesh sizes "
                     "(auto); m or mm if the hand looks 1000x too big or small")
    lines.append(f"effort_limit: {det.effort_limit:g}   # N*m per finger joint (the "
                 "description's largest <limit effort>); the controller's torque bound")
    for note in det.notes:
        lines.append(f"# note: {note}")
    lines.append("fingers:   # thumb first, then along the palm; body = the link touching the "
                 "object (the last link moved by a joint; welded tip links belong to it)")
    lines.append(f"  # thumb = the finger whose base is farthest from the others' and whose "
                 f"direction opposes theirs (scores: "
                 f"{', '.join(f'{k} {v:.2f}' for k, v in thumb_alt)}); reorder if wrong")
    for f in det.fingers:
        lims = ", ".join(f"[{lo:.3g}, {hi:.3g}]" for lo, hi in zip(f.lower, f.upper, strict=True))
        lines += [f"  - name: {f.name}",
                  f"    body: {f.body}",
                  f"    joints: [{', '.join(f.joints)}]   # limits {lims}"]
    lines.append("healthy:   # rad; the planner's gentle pull (eq. 2, w_healthy): mid-flexion, 0 "
                 "for symmetric (abduction) joints; adjust to a relaxed hand")
    for f in det.fingers:
        for j in f.joints:
            lines.append(f"  {j}: {det.healthy[j]:.3f}")
    return "\n".join(lines) + "\n"


@dataclass
class InitResult:
    """What ``hom hand init`` did."""

    config_path: Path
    detection: Detection
    pregrasp: object | None
    seconds: float


def init_hand(source: Path, out: Path, name: str | None = None, mesh_units: str = "auto",
              pregrasp: bool = True, hand_path: list[str] | None = None) -> InitResult:
    """Detect a vendor hand, write its config to ``out`` and, if asked, its pregrasp."""
    from hom.hands.config import load_hand_config

    t0 = time.perf_counter()
    out = Path(out)
    det = detect_hand(Path(source), mesh_units)
    if name is None:
        name = Path(source).resolve().stem.replace(" ", "_")
        parent = Path(source).resolve().parent
        if name in ("right", "left", "hand", "model", "robot") or parent.name == "urdf":
            name = f"{parent.parent.name if parent.name == 'urdf' else parent.name}_{name}"
    if out.parent and not out.parent.exists():
        os.makedirs(out.parent, exist_ok=True)
    out.write_text(config_yaml(det, name, out))
    result = None
    if pregrasp:
        if det.prepared.fmt != "urdf":
            det.notes.append("pregrasp not computed: the simulation scene loads URDF hands only")
        else:
            from hom.hands.pregrasp import suggest_pregrasp, write_pregrasp

            cfg = load_hand_config(out)
            result = suggest_pregrasp(cfg, hand_path=hand_path)
            write_pregrasp(out, result)
    return InitResult(out, det, result, time.perf_counter() - t0)


__all__ = ["DetectedFinger", "Detection", "InitResult", "detect_hand", "find_palm",
           "detect_chains", "order_fingers", "healthy_pose", "config_yaml", "init_hand",
           "load_plant"]
