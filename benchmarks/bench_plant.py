"""Cost of one plant step (Drake MultibodyPlant, SAP at 1 ms, hydroelastic contact), split
into geometry (contact surfaces) and the rest (contact problem, SAP solve, dynamics), per
contact case and per candidate contact setting. A table and JSON.

    .venv/bin/python benchmarks/bench_plant.py [--hands custom_a wuji] \
        [--candidates default rigid_cylinder ...] [--repeats 3] [--steps 60] \
        [--experiments] [--json out.json]

For each hand and candidate it first runs the pinch pick-up (``pinch_twist.pick_phases`` and
the ``w_x`` doublet) with the HOM controller in the loop, and keeps three states:

* ``free``: the hand at the moment of ``near``, the object 1 m above it (hand in free air);
* ``near``: both pinching fingers 0.5-4 mm from the cylinder, which stands on the table;
* ``pinch``: 0.15 s into ``hold``: the cylinder lifted, squeezed by two fingers.

*Frozen* timings step the plant alone (no controller; its inputs fixed to the controller's
outputs at that state) from each state ``--steps`` times, resetting the state before every
step: ``step_us`` is one ``Simulator.AdvanceTo`` over one 1 ms step, ``geometry_us`` one
``ComputeContactSurfacesWithFallback`` (the query the step makes, poses updated), the
difference the contact problem, SAP and dynamics. Each candidate is measured from its *own*
states: a state from another setting is not in equilibrium under this one, and SAP then needs
several Newton iterations instead of one or two.

*In situ* timings come from the same controller run: per phase group, the median of
(wall time between two controller updates − the update) / 2 plant steps: ``approach``
(settle, close: no finger contact, cylinder on the table), ``squeeze`` (squeeze, grip, lift),
``twist`` (hold and the w_x doublet, lifted).

``--experiments`` also runs ``free-motion`` and ``pinch-twist`` through the experiments' own
code with the candidate's settings as defaults (real-time factor, success, key metrics).

Candidates are interleaved and repeated (``--repeats``): medians, and the spread (max − min)
as the noise. The machine is shared: numbers move with its load (reported in the JSON).
Not a test: it measures.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from _report import emit, machine, with_allocator
from pydrake.geometry import HydroelasticContactRepresentation
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

import hom.sim.runner as runner
from hom.commands import Timeline
from hom.experiments import pinch_twist
from hom.hands.search import load_hand
from hom.objects.cylinder import CylinderSpec
from hom.sim.queries import min_distance
from hom.sim.scene import ContactSettings, build_scene, finger_geometries

CASES = ("free", "near", "pinch")
GROUPS = {"approach": ("settle", "close"), "squeeze": ("squeeze", "grip", "lift"),
          "twist": ("hold", "twist_wx+0", "twist_wx-1", "twist_rest_wx")}
PAIR = pinch_twist.PAIR


@dataclass(frozen=True)
class Candidate:
    """A contact setting to time: scene settings and the cylinder's contact parameters."""

    name: str
    settings: ContactSettings = field(default_factory=ContactSettings)
    cylinder: CylinderSpec = field(default_factory=CylinderSpec)


def candidates() -> dict[str, Candidate]:
    """Each candidate changes one thing (or two) from ``previous``, the settings before
    issue 7 (SAP, compliant cylinder at 4 mm, hand primitives at 5 mm); ``default`` is
    whatever the defaults are now."""
    s = ContactSettings(discrete_approximation="sap", hand_resolution_hint=0.005)
    c = CylinderSpec(compliant=True, resolution_hint=0.004)
    out = [
        Candidate("default"),
        Candidate("previous", s, c),
        Candidate("lagged", replace(s, discrete_approximation="lagged"), c),
        Candidate("similar", replace(s, discrete_approximation="similar"), c),
        Candidate("rigid_cylinder", s, replace(c, compliant=False)),
        Candidate("cylinder_6mm", s, replace(c, resolution_hint=0.006)),
        Candidate("cylinder_8mm", s, replace(c, resolution_hint=0.008)),
        Candidate("hand_10mm", replace(s, hand_resolution_hint=0.010), c),
        Candidate("lagged_6mm", replace(s, discrete_approximation="lagged"),
                  replace(c, resolution_hint=0.006)),
        Candidate("rigid_lagged", replace(s, discrete_approximation="lagged"),
                  replace(c, compliant=False)),
        Candidate("rigid_6mm", s, replace(c, compliant=False, resolution_hint=0.006)),
        Candidate("rigid_lagged_6mm", replace(s, discrete_approximation="lagged"),
                  replace(c, compliant=False, resolution_hint=0.006)),
    ]
    return {k.name: k for k in out}


# ----------------------------------------------------------------------------- states
def controller_run(cfg, cand: Candidate) -> dict:
    """Run the pick-up with the controller; the three states, in-situ timings, contacts."""
    phases = pinch_twist.pick_phases(cfg) + pinch_twist.timeline(cfg).phases[6:9]
    tl = Timeline(phases)
    r = runner.build_run(cfg, tl, obj=cand.cylinder, settings=cand.settings,
                         align_object_to_pinch=PAIR)
    sim, root, ctrl = r.sim, r.simulator.get_mutable_context(), r.controller
    plant, sg = sim.plant, sim.scene_graph
    ids = [finger_geometries(sim, sim.fingers[k - 1].body_name) for k in PAIR]
    states: dict = {}
    contacts: dict = {}
    t0 = time.perf_counter()
    t = 0.0
    while t < tl.total_duration - 1e-9 and not ctrl.timeline.finished:
        t = min(t + 0.005, tl.total_duration)
        r.simulator.AdvanceTo(t)
        if "near" in states and "pinch" in states:
            continue
        pc = plant.GetMyContextFromRoot(root)
        cc = ctrl.GetMyContextFromRoot(root)
        state = {"x": plant.GetPositionsAndVelocities(pc).copy(),
                 "tau": ctrl.GetOutputPort("actuation").Eval(cc).copy(),
                 "palm": ctrl.GetOutputPort("palm_desired_state").Eval(cc).copy(), "t": t}
        query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(root))
        d = [min_distance(query, g, sim.object_ids) for g in ids]
        if "near" not in states and all(0.0005 < di < 0.004 for di in d):
            states["near"] = state
        phase = ctrl.timeline.phase.name
        if "pinch" not in states and phase == "hold" and t - ctrl.timeline.t_start > 0.15:
            states["pinch"] = state
            contacts = contact_pairs(sim, plant.get_contact_results_output_port().Eval(pc))
    wall = time.perf_counter() - t0
    log = ctrl.log
    r.close()
    missing = [c for c in ("near", "pinch") if c not in states]
    if missing:
        raise RuntimeError(f"{cfg.name}/{cand.name}: the pick-up never reached {missing}")
    free = dict(states["near"])
    x = free["x"].copy()
    x[sim.object_q_idx[4:7]] += np.array([0.0, 0.0, 1.0])
    free["x"] = x
    states["free"] = free
    return {"states": states, "in_situ_us": in_situ(log), "contacts": contacts,
            "rtf": float(t / wall)}


def in_situ(log) -> dict:
    """Median plant time per step (us) between controller updates, per phase group."""
    w = np.array([x.wall for x in log])
    u = np.array([x.update_s for x in log])
    ph = np.array([x.phase for x in log])
    per_step = (w[1:] - w[:-1] - u[:-1]) / 2.0
    out = {}
    for g, names in GROUPS.items():
        m = np.isin(ph[:-1], names)
        out[g] = float(np.median(per_step[m]) * 1e6) if m.any() else None
    return out


def contact_pairs(sim, results) -> dict:
    """Which geometry pairs are in contact and how: hydroelastic (faces) or point pairs."""
    insp = sim.scene_graph.model_inspector()
    hydro = []
    for i in range(results.num_hydroelastic_contacts()):
        s = results.hydroelastic_contact_info(i).contact_surface()
        hydro.append((insp.GetName(s.id_M()), insp.GetName(s.id_N()), s.num_faces()))
    point = []
    for i in range(results.num_point_pair_contacts()):
        pp = results.point_pair_contact_info(i).point_pair()
        point.append((insp.GetName(pp.id_A), insp.GetName(pp.id_B)))
    obj = set(sim.object_ids)
    finger_point = [p for i, p in enumerate(point) if {
        results.point_pair_contact_info(i).point_pair().id_A,
        results.point_pair_contact_info(i).point_pair().id_B} & obj]
    return {"hydroelastic": hydro, "point_pairs": point,
            "object_point_pairs": len(finger_point)}


# ----------------------------------------------------------------------------- frozen
@dataclass
class Frozen:
    """The plant and SceneGraph alone, with a simulator, for one candidate."""

    info: object
    context: object
    simulator: Simulator


def plant_only(cfg, cand: Candidate) -> Frozen:
    b = DiagramBuilder()
    X = runner.palm_start_pose(cfg, cand.cylinder)
    info = build_scene(b, cfg, X, cand.cylinder, cand.settings)
    diagram = b.Build()
    ctx = diagram.CreateDefaultContext()
    simulator = Simulator(diagram, ctx)
    pc = info.plant.GetMyMutableContextFromRoot(ctx)
    info.plant.get_actuation_input_port().FixValue(pc, np.zeros(info.plant.num_actuators()))
    info.plant.get_desired_state_input_port(info.palm_base).FixValue(pc, np.zeros(12))
    simulator.Initialize()
    return Frozen(info, ctx, simulator)


def time_frozen(fz: Frozen, state: dict, steps: int) -> dict:
    """Median step and geometry time (us) from ``state``, and what the contact looks like."""
    plant, sg = fz.info.plant, fz.info.scene_graph
    pc = plant.GetMyMutableContextFromRoot(fz.context)
    sgc = sg.GetMyContextFromRoot(fz.context)
    plant.get_actuation_input_port().FixValue(pc, state["tau"])
    plant.get_desired_state_input_port(fz.info.palm_base).FixValue(pc, state["palm"])
    x = state["x"]
    geo, step, port = [], [], []
    surfaces = points = ()
    for _ in range(steps):
        plant.SetPositionsAndVelocities(pc, x)
        t0 = time.perf_counter()
        query = sg.get_query_output_port().Eval(sgc)
        surfaces, points = query.ComputeContactSurfacesWithFallback(
            HydroelasticContactRepresentation.kPolygon)
        geo.append(time.perf_counter() - t0)
    h = plant.time_step()
    for _ in range(steps):
        plant.SetPositionsAndVelocities(pc, x)
        t1 = fz.context.get_time() + h
        t0 = time.perf_counter()
        fz.simulator.AdvanceTo(t1)
        step.append(time.perf_counter() - t0)
        # The contact results the controller reads: sampled at the step, or recomputed?
        t0 = time.perf_counter()
        plant.get_contact_results_output_port().Eval(pc)
        port.append(time.perf_counter() - t0)
    return {"step_us": float(np.median(step) * 1e6), "geometry_us": float(np.median(geo) * 1e6),
            "contact_results_port_us": float(np.median(port) * 1e6),
            "surfaces": len(surfaces), "faces": int(sum(s.num_faces() for s in surfaces)),
            "point_pairs": len(points)}


# ----------------------------------------------------------------------------- experiments
@contextlib.contextmanager
def candidate_defaults(cand: Candidate):
    """Make the candidate's settings and cylinder the defaults of ``runner.build_run`` (the
    experiments build their scenes with the defaults); no snapshot strip, no animation."""
    original = runner.build_scene

    def build(builder, config, X, obj, settings, hand_path):
        if isinstance(obj, CylinderSpec) and obj == CylinderSpec():
            obj = cand.cylinder
        return original(builder, config, X, obj, settings or cand.settings, hand_path)

    import hom.sim.animation as animation
    import hom.sim.snapshots as snapshots

    saved = animation.try_write_animation, snapshots.render_strip
    runner.build_scene = build
    # Skip the pictures and the animation (they do not change the run, and take long).
    animation.try_write_animation = lambda *a, **k: None
    snapshots.render_strip = lambda *a, **k: None
    try:
        yield
    finally:
        runner.build_scene = original
        animation.try_write_animation, snapshots.render_strip = saved


def run_experiments(cfg, cand: Candidate) -> dict:
    from hom.experiments import free_motion

    out = {}
    with candidate_defaults(cand), tempfile.TemporaryDirectory() as tmp:
        for name, mod in (("free-motion", free_motion), ("pinch-twist", pinch_twist)):
            if name == "free-motion" and cfg.name != "custom_a":
                continue
            res = mod.run(cfg, Path(tmp) / name, progress=False)
            m = res.metrics
            row = {"success": res.success, "rtf": res.real_time_factor,
                   "rmse_ratio_mean": float(np.mean(list(m["rmse_ratio"].values()))),
                   "rmse_ratio_max": float(np.max(list(m["rmse_ratio"].values())))}
            if name == "pinch-twist":
                for k in PAIR:
                    f = m.get(f"finger{k}", {})
                    row[f"f{k}_force_N"] = f.get("mean_force_N")
                    row[f"f{k}_max_slide_mps"] = f.get("max_slide_speed_mps")
                row["lifted"] = m["lifted"]
                row["dropped"] = m["dropped"]
            else:
                row["min_clearance_m"] = m["min_clearance_m"]
            out[name] = row
    return out


# ----------------------------------------------------------------------------- main
def _median(vals):
    vals = [v for v in vals if v is not None]
    return float(np.median(vals)) if vals else None


def _spread(vals):
    vals = [v for v in vals if v is not None]
    return float(max(vals) - min(vals)) if vals else None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--hands", nargs="*", default=["custom_a", "wuji"])
    p.add_argument("--candidates", nargs="*", default=["previous", "default", "lagged",
                                                         "rigid_cylinder", "cylinder_6mm"])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--experiments", action="store_true")
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)
    known = candidates()
    bad = [c for c in a.candidates if c not in known]
    if bad:
        p.error(f"unknown candidates {bad}; known: {sorted(known)}")
    rows = []
    for hand in a.hands:
        cfg = load_hand(hand)
        cands = [known[c] for c in a.candidates]
        runs = {c.name: [] for c in cands}
        frozen = {c.name: {k: [] for k in CASES} for c in cands}
        exps = {c.name: [] for c in cands}
        states, plants = {}, {}
        for rep in range(a.repeats):  # interleaved: every candidate once per round
            for c in cands:
                run = controller_run(cfg, c)
                runs[c.name].append(run)
                states.setdefault(c.name, run["states"])
                if c.name not in plants:
                    plants[c.name] = plant_only(cfg, c)
                for case in CASES:
                    frozen[c.name][case].append(
                        time_frozen(plants[c.name], states[c.name][case], a.steps))
                if a.experiments:
                    exps[c.name].append(run_experiments(cfg, c))
                print(f"  {hand} {c.name} round {rep + 1}/{a.repeats} done", file=sys.stderr,
                      flush=True)
        for c in cands:
            row = {"hand": hand, "candidate": c.name, "settings": c.settings.__dict__,
                   "cylinder": c.cylinder.to_dict(), "repeats": a.repeats,
                   "contacts_at_pinch": runs[c.name][0]["contacts"]}
            for case in CASES:
                ms = frozen[c.name][case]
                row[case] = {k: _median([m[k] for m in ms]) for k in ms[0]}
                row[case]["step_spread_us"] = _spread([m["step_us"] for m in ms])
            row["in_situ_us"] = {g: _median([r["in_situ_us"][g] for r in runs[c.name]])
                                 for g in GROUPS}
            row["in_situ_spread_us"] = {g: _spread([r["in_situ_us"][g] for r in runs[c.name]])
                                        for g in GROUPS}
            if a.experiments:
                row["experiments"] = {}
                for name in exps[c.name][0]:
                    rs = [e[name] for e in exps[c.name]]
                    agg = {k: (_median([r[k] for r in rs]) if isinstance(rs[0][k], float)
                               else rs[0][k]) for k in rs[0]}
                    agg["rtf_spread"] = _spread([r["rtf"] for r in rs])
                    agg["success"] = all(r["success"] for r in rs)
                    row["experiments"][name] = agg
            rows.append(row)
            print_row(row)
    emit({"benchmark": "plant step (geometry vs solver), per contact case", **machine(),
          "steps": a.steps, "results": rows}, str(a.json) if a.json else None)
    return 0


def print_row(r: dict) -> None:
    cells = []
    for case in CASES:
        m = r[case]
        cells.append(f"{case} {m['step_us']:5.0f}±{m['step_spread_us'] / 2:3.0f} "
                     f"(geo {m['geometry_us']:4.0f}, {m['faces']:3.0f}f)")
    ins = " ".join(f"{g} {v:5.0f}" for g, v in r["in_situ_us"].items() if v is not None)
    print(f"{r['hand']:<9} {r['candidate']:<15} {'  '.join(cells)}  | in situ {ins}",
          flush=True)
    hyd = ", ".join(f"{a.split('::')[-1]}-{b.split('::')[-1]} {n}f"
                    for a, b, n in r["contacts_at_pinch"]["hydroelastic"])
    print(f"{'':<26}pinch contacts: hydroelastic [{hyd}], point pairs "
          f"{r['contacts_at_pinch']['point_pairs']}", flush=True)
    for name, e in r.get("experiments", {}).items():
        rest = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                         for k, v in e.items() if k not in ("rtf", "rtf_spread"))
        print(f"{'':<26}{name}: rtf {e['rtf']:.3f}±{(e['rtf_spread'] or 0) / 2:.3f}  {rest}",
              flush=True)


if __name__ == "__main__":
    with_allocator()
    sys.exit(main())
