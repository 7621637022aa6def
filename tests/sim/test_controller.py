"""HomController's update against the formulas it was restructured from (one update, open loop).

A closed-loop comparison of two implementations diverges whatever they do (the simulation
amplifies a 1e-15 change of u_ref to 1e-9 in ~20 updates while the pinch closes), so the
update is checked on one state: the same witness pairs as hom.sim.queries, the GCF and eq. 1
terms from the 6x6 adjoints, eq. 2 by the planner, the torques from M, C and tau_g.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable

from hom.commands import Command, FingerCommand, Phase, Timeline
from hom.experiments import free_motion
from hom.gcf import SEP, gcf_from_witness
from hom.geometry.convex_distance import KIND_CYLINDER
from hom.hands.search import load_hand
from hom.sim import controller_kernels
from hom.sim.controller import CONTROL_PERIOD
from hom.sim.queries import min_distance, witness_pair
from hom.sim.runner import advance, build_run
from hom.spatial import adjoint, exp_twist, inv_T


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """custom_a in experiment 1, finger 2 free and watched, 0.36 s in (past the settle)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOM_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "hom-cache"))
        r = build_run(load_hand("custom_a"), free_motion.timeline(), watch_fingers=(2,))
        advance(r, 0.36, progress=False)
    yield r
    r.close()


def _frozen(r):
    """The controller, its context and a copy of its discrete state, plant context set."""
    c = r.controller
    cctx = c.GetMyContextFromRoot(r.simulator.get_context())
    x = c.state_port.Eval(cctx)
    c._set_state(x)
    return c, cctx, cctx.get_discrete_state().Clone(), x


def _capsule_cylinder_distance(X_WC, capsule, X_WY, R, h) -> float:
    """The exact distance of a capsule (pose X_WC, segment along z) from a solid cylinder
    (pose X_WY, radius R, half-length h): the cylinder's point distance, least along the
    capsule's segment (20001 samples: ~1e-10 m), less the capsule's radius."""
    V, r = capsule[1], capsule[2][2]
    t = np.linspace(0.0, 1.0, 20001)[:, None]
    P = (V[0] + t * (V[1] - V[0])) @ X_WC[:3, :3].T + X_WC[:3, 3]  # world
    Q = (P - X_WY[:3, 3]) @ X_WY[:3, :3]  # in the cylinder's frame
    dr, dz = np.hypot(Q[:, 0], Q[:, 1]) - R, np.abs(Q[:, 2]) - h
    d = np.where((dr <= 0) & (dz <= 0), np.maximum(dr, dz),
                 np.hypot(np.maximum(dr, 0), np.maximum(dz, 0)))
    return float(d.min() - r)


def test_witness_pairs_and_clearance(run):
    """The witness pairs (compiled GJK / EPA) against the exact capsule-cylinder distance and
    Drake's query (whose capsule distances are off by up to ~50 um), and the clearance."""
    c, cctx, _, _ = _frozen(run)
    query = c.query_port.Eval(cctx)
    X_WO = c.plant.EvalBodyPoseInWorld(c.ctx, c.obj_body).GetAsMatrix4()
    (o, X_OG), = c._obj_geoms
    (kind, _, (R, h, _), curved), = c._obj_shapes
    assert kind == KIND_CYLINDER and curved
    for f in c.fingers:
        d: dict = {}
        w = c._witness(query, f.number, X_WO, d)
        (capsule,) = f.shapes  # custom_a: one capsule a fingertip, the cylinder whole
        exact = _capsule_cylinder_distance(c._body_pose(f) @ f.geom_poses[0], capsule,
                                           X_WO @ X_OG, R, h)
        assert w.distance == pytest.approx(exact, abs=1e-9)
        np.testing.assert_allclose(w.p_W1 - w.p_W0, -w.distance * w.n_W, atol=1e-12)
        assert np.linalg.norm(w.n_W) == pytest.approx(1.0, abs=1e-12)
        ref = witness_pair(query, f.geom_ids, c.obj_id)  # Drake's
        assert w.distance == pytest.approx(ref.distance, abs=1e-4)
        assert float(w.n_W @ ref.n_W) > np.cos(0.05)
        clear = min_distance(query, f.all_ids, c.obj_id)
        assert c._clearance(query, f.number, {}) == clear  # Drake's, every link
        # reusing the witness distances: the fingertip's is the kernel's
        assert c._clearance(query, f.number, d) == pytest.approx(clear, abs=1e-4)
        assert d[f.geom_ids[0]] == w.distance


def test_point_jacobian_from_the_chain_is_drakes(run):
    """The impedance's point Jacobian (finger columns) from the finger chain's body Jacobian
    equals Drake's CalcJacobianTranslationalVelocity."""
    c, _, _, _ = _frozen(run)
    rng = np.random.default_rng(3)
    checked = 0
    for f in c.fingers:
        X = c._body_pose(f)
        for _ in range(3):
            p_W = X[:3, 3] + rng.normal(size=3) * 0.01
            p_B = X[:3, :3].T @ (p_W - X[:3, 3])
            ref = c.plant.CalcJacobianTranslationalVelocity(
                c.ctx, JacobianWrtVariable.kV, f.frame, p_B, c._world, c._world)[:, f.v_idx]
            np.testing.assert_allclose(c._jac_point(f, p_W), ref, atol=1e-12)
        checked += bool(c._chains.exact[f.number - 1])
    assert checked  # the chain path was the one tested


def test_impedance_terms_are_the_numpy_formulas(run):
    """The impedance's compiled terms equal the numpy formulas to the bit: ``g = J_C1ᵀ n``
    (:meth:`_normal_direction`), the released tracking error and the torques
    (:meth:`_release_normal`, :meth:`_impedance`), for pinch (released) and other fingers."""
    c, _, _, x = _frozen(run)
    rng = np.random.default_rng(5)
    theta = x[c.hand_q].copy()
    for trial in range(5):
        theta_ref = theta + rng.normal(size=theta.shape) * 0.01
        imp, forces, release = {}, {}, {}
        for f in c.fingers:
            X = c._body_pose(f)
            p_W = X[:3, 3] + rng.normal(size=3) * 0.01
            n_W = rng.normal(size=3)
            n_W /= np.linalg.norm(n_W)
            g = c._normal_direction(f, p_W, n_W)
            np.testing.assert_array_equal(g, c._jac_point(f, p_W).T @ n_W)
            if trial == 4 and f.number == 1:
                g = np.zeros_like(g)  # a finger without a normal direction: nothing released
            imp[f.number] = (0.0, g)
            forces[f.number] = float(rng.uniform(0.5, 3.0))
            release[f.number] = bool(f.number % 2)
        ref_theta_ref = theta_ref.copy()
        c._release_normal({k: v for k, v in imp.items() if release[k]}, theta, ref_theta_ref)
        ref_tau = c._impedance(imp, forces)
        tau = np.zeros(len(c.hand_q))
        for k, (_, g) in imp.items():
            controller_kernels.impedance_terms(g, c.fingers[k - 1].hand_pos, forces[k],
                                               release[k], theta, theta_ref, tau)
        np.testing.assert_array_equal(theta_ref, ref_theta_ref)
        np.testing.assert_array_equal(tau, ref_tau)


def test_which_fingers_have_their_normal_released():
    """Pinch and tripod fingers always; a free finger under a force command only while it
    touches (out of contact it approaches under its position loop); a pusher never."""
    from hom.sim.controller import releases_normal

    assert releases_normal("pinch", False) and releases_normal("tripod", True)
    assert releases_normal("free", True) and not releases_normal("free", False)
    assert not releases_normal("pusher", True) and not releases_normal("hold", True)


@pytest.mark.parametrize("bias_and_gravity", [False, True])
def test_update_matches_the_formulas_it_replaced(run, monkeypatch, bias_and_gravity):
    """``bias_and_gravity``: C - tau_g from CalcBiasTerm and CalcGravityGeneralizedForces (the
    path for plants with damped joints or force elements besides gravity), else from one
    inverse-dynamics call at zero acceleration."""
    c, cctx, ds, x = _frozen(run)
    assert c._forces is not None  # custom_a: gravity is the only force element, no damping
    if bias_and_gravity:
        monkeypatch.setattr(c, "_forces", None)
    plant, ctx = c.plant, c.ctx
    xd_before = ds.get_vector(0).value().copy()
    c._update(cctx, ds)
    rec = c.log[-1]
    xd = ds.get_vector(0).value()
    assert rec.phase.startswith("wx") and rec.n_solves == 1 and not rec.contact[2]
    q, v = x[:c.nq], x[c.nq:]
    f = c.fingers[1]
    fc = c.commanded.finger(2)
    # The GCF from the witness pair and eq. 1 through the 6x6 adjoints, palm frame included.
    query = c.query_port.Eval(cctx)
    pose = lambda body: plant.EvalBodyPoseInWorld(ctx, body).GetAsMatrix4()  # noqa: E731
    X_WP, X_WO, X_WB1 = pose(c.scene.palm_body), pose(c.obj_body), pose(f.body)
    w = c._witness(query, f.number, X_WO, {})  # checked in test_witness_pairs_and_clearance
    gcf = gcf_from_witness(w.p_W1, w.p_W0, w.n_W, X_WB1[:3, :3] @ f.axis_B, X_WB1, X_WO,
                           w.distance)
    T_PW = inv_T(X_WP)
    kV = JacobianWrtVariable.kV
    J1 = plant.CalcJacobianSpatialVelocity(ctx, kV, f.frame, np.zeros(3), c.palm_frame, f.frame)
    J0 = plant.CalcJacobianSpatialVelocity(ctx, kV, c.obj_frame, np.zeros(3), c.palm_frame,
                                           c.obj_frame)
    Ad1 = adjoint(gcf.T_L1B1)
    Ad0 = adjoint(gcf.T_L1B0(T_PW @ X_WB1, T_PW @ X_WO))
    np.testing.assert_allclose(rec.object_twist, J0 @ v, atol=1e-14)
    np.testing.assert_allclose(rec.v_meas[2], Ad1 @ (J1 @ v) - Ad0 @ (J0 @ v), atol=1e-12)
    v_ref = fc.v_ref.copy()
    if w.distance < c.gains.antiwindup_distance and v_ref[SEP] > 0.0:
        v_ref[SEP] = 0.0
    np.testing.assert_array_equal(rec.v_ref[2], v_ref)
    # Eq. 2 by the planner on those terms; the other fingers hold (u_ref = 0).
    theta = q[c.hand_q]
    u = f.planner.solve(Ad1 @ J1[:, f.v_idx], -Ad0 @ c.commanded.object_twist, v_ref,
                        theta[f.hand_pos], f.healthy, c.weights_for(fc.zero_weights))
    u_ref = np.zeros(len(c.hand_q))
    u_ref[f.hand_pos] = u
    np.testing.assert_allclose(rec.u_ref, u_ref, rtol=1e-9, atol=1e-12)
    # theta_ref integrated in the limits; tau = M a + C - tau_g on the fingers, C - tau_g palm.
    nh = len(c.hand_q)
    theta_ref = np.clip(xd_before[:nh] + CONTROL_PERIOD * rec.u_ref, c.lower, c.upper)
    np.testing.assert_array_equal(rec.theta_ref, theta_ref)
    hv, pv = c.hand_v, c.scene.palm_v_idx
    M = plant.CalcMassMatrix(ctx)
    Cv, g = plant.CalcBiasTerm(ctx), plant.CalcGravityGeneralizedForces(ctx)
    a = c.gains.kp * (theta_ref - theta) + c.gains.kd * (rec.u_ref - v[hv])
    tau = np.zeros(c.n_act)
    tau[c.scene.hand_actuator_idx] = M[np.ix_(hv, hv)] @ a + Cv[hv] - g[hv]
    tau[c.scene.palm_actuator_idx] = Cv[pv] - g[pv]
    np.testing.assert_allclose(xd[c._sl["tau"]], tau, rtol=1e-10, atol=1e-10)
    np.testing.assert_array_equal(xd[c._sl["theta"]], rec.theta_ref)
    np.testing.assert_array_equal(xd[c._sl["u"]], rec.u_ref)
    np.testing.assert_array_equal(xd[c._sl["palm_v"]], np.zeros(6))  # the palm holds
    c.log.pop()


def test_update_falls_back_when_the_kernel_solve_does_not_finish(run, monkeypatch):
    """An active-set status other than optimal: the planner's solve (with DAQP) decides."""
    c, cctx, ds, _ = _frozen(run)
    c._update(cctx, ds.Clone())
    expected = c.log.pop().u_ref.copy()
    real = controller_kernels.finger_step

    def unfinished(*args):
        real(*args[:-1], np.zeros_like(args[-1]))  # A, b, v_meas written; u_ref not
        return -4  # iteration limit

    monkeypatch.setattr(controller_kernels, "finger_step", unfinished)
    c._update(cctx, ds)
    rec = c.log.pop()
    np.testing.assert_allclose(rec.u_ref, expected, rtol=1e-12, atol=1e-15)
    assert np.any(rec.u_ref != 0.0)


def test_plan_follows_the_command_object(run):
    c = run.controller
    cmd = Command(fingers={3: FingerCommand("pusher"), 2: FingerCommand("free"),
                           1: FingerCommand("pinch")}, palm_twist=np.ones(6))
    plan = c._plan(cmd)
    assert c._plan(cmd) is plan  # kept while the command is the same object
    assert [f.number for f, _, _ in plan.active] == [1, 2, 3]  # pinch, free, pusher
    assert plan.pushers == (3,) and plan.pinch == (1,) and plan.free == (2,)
    assert plan.guided == (3, 2) and plan.palm_moves
    other = Command(fingers={2: FingerCommand("free")})
    assert c._plan(other) is not plan and not c._plan(other).palm_moves
    # A new command with the very same finger commands (a steering function's new twist):
    # the plan's fingers are kept, the palm's flag and the command follow the new one.
    plan = c._plan(cmd)
    still = Command(fingers=dict(cmd.fingers), object_twist=np.ones(6), s=0.3)
    kept = c._plan(still)
    assert kept.cmd is still and not kept.palm_moves
    assert kept.active == plan.active and kept.guided == plan.guided
    assert kept.contact_owner is plan.contact_owner
    # the same modes but other command objects, or another order: derived anew
    fresh = {k: FingerCommand(fc.mode) for k, fc in cmd.fingers.items()}
    assert c._plan(Command(fingers=fresh)).active[0][1] is fresh[1]
    reordered = dict(sorted(cmd.fingers.items()))
    assert c._plan(Command(fingers=reordered)).guided == (2, 3)


def test_palm_pose_integrates_the_twist_and_holds_without_one(tmp_path):
    twist = np.array([0.1, -0.2, 0.3, 0.01, 0.02, -0.03])
    tl = Timeline([Phase("hold", Command(), 0.01), Phase("move", Command(palm_twist=twist),
                                                         0.01)])
    r = build_run(load_hand("custom_a"), tl)
    try:
        c = r.controller
        T0 = c.T_palm_des
        advance(r, 0.007, progress=False)  # updates at 0, 2, 4, 6 ms: the palm holds
        assert c.T_palm_des is T0
        q_hold = c._palm_coordinates(T0)
        advance(r, 0.0161, progress=False)  # 0.010 ... 0.016 s: four updates of motion
        np.testing.assert_allclose(
            c.T_palm_des, T0 @ np.linalg.matrix_power(exp_twist(twist * CONTROL_PERIOD), 4),
            atol=1e-14)
        x = c.GetMyContextFromRoot(r.simulator.get_context()).get_discrete_state(0).value()
        palm_q = c._palm_coordinates(c.T_palm_des)
        np.testing.assert_allclose(x[c._sl["palm_q"]], palm_q, atol=1e-15)
        assert np.abs(x[c._sl["palm_v"]]).max() > 0
        assert not np.allclose(palm_q, q_hold)
    finally:
        r.close()


class _SphereQuery:
    """A stand-in for Drake's QueryObject over spheres: exact signed distances, counted."""

    def __init__(self, centers: dict, radii: dict):
        self.c, self.r, self.calls = centers, radii, 0

    def ComputeSignedDistancePairClosestPoints(self, a, b):  # noqa: N802 (Drake's name)
        self.calls += 1
        d = float(np.linalg.norm(self.c[a] - self.c[b]) - self.r[a] - self.r[b])
        return type("Pair", (), {"distance": d})()


@pytest.mark.parametrize("seed", range(6))
def test_pruned_closest_pair_is_the_brute_force_one(seed):
    """Many object parts: the bounding-sphere pruning picks the pair the full loop picks
    (first in geometry-major order among equal distances) and queries fewer pairs."""
    from types import SimpleNamespace

    from hom.sim.controller import HomController

    rng = np.random.default_rng(seed)
    n1, n0 = 3, 14
    X_WB1, X_WO = exp_twist(rng.uniform(-1, 1, 6) * 0.2), exp_twist(rng.uniform(-1, 1, 6) * 0.2)
    s1 = np.column_stack([rng.uniform(-0.02, 0.02, (n1, 3)), rng.uniform(0.003, 0.01, n1)])
    s0 = np.column_stack([rng.uniform(-0.08, 0.08, (n0, 3)), rng.uniform(0.003, 0.01, n0)])
    if seed == 0:
        s0[7] = s0[3]  # two identical parts: a tie, the first (part 3) must win
    g_ids, o_ids = [f"g{i}" for i in range(n1)], [f"o{j}" for j in range(n0)]
    centers = {g: (X_WB1 @ [*s1[i, :3], 1])[:3] for i, g in enumerate(g_ids)}
    centers.update({o: (X_WO @ [*s0[j, :3], 1])[:3] for j, o in enumerate(o_ids)})
    radii = {**dict(zip(g_ids, s1[:, 3], strict=True)), **dict(zip(o_ids, s0[:, 3],
                                                                    strict=True))}
    query = _SphereQuery(centers, radii)  # the brute force's distances
    sphere = lambda row: (0, np.ascontiguousarray(row[None, :3]),  # noqa: E731
                          np.array([0.0, 0.0, row[3]]), True)
    f = SimpleNamespace(geom_ids=g_ids, geom_poses=[np.eye(4)] * n1, spheres=s1,
                        shapes=[sphere(r) for r in s1])
    calls = []

    def pair_distance(q, f, a, j, X_WO, out):
        calls.append((a, j))
        return HomController._pair_distance(fake, q, f, a, j, X_WO, out)

    fake = SimpleNamespace(_obj_geoms=[(o, np.eye(4)) for o in o_ids], _obj_spheres=s0,
                           _obj_shapes=[sphere(r) for r in s0], _body_pose=lambda _: X_WB1,
                           _pair_distance=pair_distance)
    distances: dict = {}
    d_best, out = HomController._closest_pruned(fake, query, f, X_WO, distances)
    full = [[query.ComputeSignedDistancePairClosestPoints(a, b).distance for b in o_ids]
            for a in g_ids]
    flat = np.array(full).ravel()
    i = int(np.argmin(flat))  # the first minimum
    assert d_best == pytest.approx(flat[i], abs=1e-15) and out[0] == d_best
    assert len(calls) < n1 * n0  # pruned some
    ref = np.empty(10)  # the winner's witness is that pair's
    HomController._pair_distance(fake, query, f, i // n0, i % n0, X_WO, ref)
    np.testing.assert_array_equal(out, ref)
    assert min(distances.values()) == pytest.approx(flat[i], abs=1e-15)
    for a, gid in enumerate(g_ids):  # each queried geometry: an upper bound of its minimum
        if gid in distances:
            assert distances[gid] >= min(full[a]) - 1e-15


def test_a_settling_finger_takes_its_measured_joints_as_its_reference(tmp_path, monkeypatch):
    """FingerCommand.settle: at the phase's start the joint reference is the measured joints
    (the tracking error built up before is dropped); without it the error carries over."""
    monkeypatch.setenv("HOM_CACHE_DIR", str(tmp_path / "hom-cache"))
    from hom.gcf import contact_velocity

    move = FingerCommand("free", v_ref=contact_velocity(slide_y=0.02))
    tl = Timeline([Phase("settle", Command(), 0.1), Phase("move", Command(fingers={2: move}), 0.2),
                   Phase("keep", Command(fingers={2: FingerCommand("free")}), 0.01),
                   Phase("settled", Command(fingers={2: FingerCommand("free", settle=True)}),
                         0.01)])
    import gc

    r = build_run(load_hand("custom_a"), tl)
    try:
        advance(r, tl.total_duration, progress=False)
        log = r.controller.log
        hp = np.array(r.controller.fingers[1].hand_pos)
        hand_q = np.array(r.controller.hand_q)
    finally:
        r.close()
    del r  # the diagram goes now, not in a later test (a late collection crashed one)
    gc.collect()

    def error(rec):  # the reference before this update's integration, less the measurement
        before = rec.theta_ref[hp] - CONTROL_PERIOD * rec.u_ref[hp]
        return np.abs(before - rec.q[hand_q][hp]).max()

    first = {p: next(x for x in log if x.phase == p) for p in ("keep", "settled")}
    assert error(first["keep"]) > 1e-3  # the move left a tracking error
    assert error(first["settled"]) < 1e-9


@pytest.mark.parametrize("mode", ["pusher", "free"])
def test_a_pusher_under_a_force_command_comes_down_until_contact(run, monkeypatch, mode):
    """Out of contact, a pusher (or a free finger, as the screwdriver's finger 2 going with
    the freed tool) commanded a force approaches along its normal at
    ``pusher_approach_speed`` (past the anti-windup clamp), under its position loop: its
    joint reference is not released, and the planned joint velocities move it."""
    c, cctx, ds, x = _frozen(run)
    cmd = Command(fingers={2: FingerCommand(mode, force=0.006)})
    monkeypatch.setattr(c.timeline, "update", lambda obs_fn, t: cmd)
    xd_before = ds.get_vector(0).value().copy()
    c._update(cctx, ds)
    rec = c.log.pop()
    assert not rec.contact[2]
    assert rec.v_ref[2][SEP] == c.gains.pusher_approach_speed > 0.0
    f = c.fingers[1]
    assert np.linalg.norm(rec.u_ref[f.hand_pos]) > 0.0
    nh = len(c.hand_q)
    theta_ref = np.clip(xd_before[:nh] + CONTROL_PERIOD * rec.u_ref, c.lower, c.upper)
    np.testing.assert_array_equal(rec.theta_ref, theta_ref)  # integrated, not released


def test_a_held_finger_goes_back_to_its_mark(tmp_path, monkeypatch):
    """FingerCommand.mark keeps the finger's joints at its phase's start; a later "hold" with
    to_mark brings it back there (within a hundredth of a radian), its joint reference
    moving at no more than mark_speed."""
    monkeypatch.setenv("HOM_CACHE_DIR", str(tmp_path / "hom-cache"))
    import gc

    from hom.gcf import contact_velocity

    move = FingerCommand("free", v_ref=contact_velocity(slide_y=0.02), mark=True)
    back = FingerCommand("hold", to_mark=True)
    tl = Timeline([Phase("settle", Command(), 0.1), Phase("move", Command(fingers={2: move}), 0.3),
                   Phase("back", Command(fingers={2: back}), 0.6)])
    r = build_run(load_hand("custom_a"), tl)
    try:
        advance(r, tl.total_duration, progress=False)
        c = r.controller
        log, hp, hand_q = c.log, np.array(c.fingers[1].hand_pos), np.array(c.hand_q)
        mark, speed = c.marks[2].copy(), c.gains.mark_speed
    finally:
        r.close()
    del r
    gc.collect()
    start = next(x for x in log if x.phase == "move")
    np.testing.assert_allclose(mark, start.q[hand_q][hp], atol=1e-12)  # measured at its start
    moved = [x for x in log if x.phase == "move"][-1]
    assert np.abs(moved.q[hand_q][hp] - mark).max() > 0.05  # the slide took it away
    backs = [x for x in log if x.phase == "back"]
    rates = [np.abs(x.u_ref[hp]).max() for x in backs]
    assert max(rates) <= speed + 1e-12 and max(rates) > 0.5 * speed
    end = backs[-1]
    assert np.abs(end.q[hand_q][hp] - mark).max() < 0.01
    assert np.abs(end.theta_ref[hp] - mark).max() < 1e-3


def test_tool_axis_observations_point_a_free_finger_across_to_the_axis():
    """``axis_offset_*_k``: from the finger's witness point straight across to the tool's long
    axis, in the finger's GCF L1 axes (x the normal toward the tool); ``axis_distance_k`` its
    length. A tool tilted about world x, a finger 3 mm beside its axis and 8 mm above a
    point on it, facing down the axis."""
    from types import SimpleNamespace

    from hom.gcf import frame_from_normal
    from hom.sim.controller import HomController
    from hom.sim.queries import WitnessPair
    from hom.spatial import exp_so3

    R_WO = exp_so3(np.array([0.2, 0.0, 0.0]))
    X_WO = np.eye(4)
    X_WO[:3, :3] = R_WO
    X_WO[:3, 3] = [0.01, -0.02, 0.05]
    z = R_WO[:, 2]
    side = R_WO[:, 0]
    p0 = X_WO[:3, 3] + 0.1 * z + 0.003 * side  # on the cap's top, 3 mm off the axis
    p1 = p0 + 0.008 * z
    n = -z  # from the finger toward the tool
    X_WB = np.eye(4)
    finger = SimpleNamespace(number=2, axis_B=np.array([0.0, 1.0, 0.0]))
    stub = SimpleNamespace(fingers=[None, finger], _body_pose=lambda f: X_WB, log=[])
    plan = SimpleNamespace(free=(2,), pinch=())
    out = HomController._tool_axis_observations(stub, {2: WitnessPair(0.008, p1, p0, n)}, X_WO,
                                                plan)
    R = frame_from_normal(n, X_WB[:3, :3] @ finger.axis_B)
    off = np.array([out[f"axis_offset_{c}_2"] for c in "xyz"])
    assert np.allclose(R @ off, -0.003 * side, atol=1e-12)
    assert off[0] == pytest.approx(0.0, abs=1e-12)  # across: no part along the normal
    assert out["axis_distance_2"] == pytest.approx(0.003)
    assert "circ_y_2" in out and "azimuth_2" not in out
    out = HomController._azimuth_observations(stub, {2: WitnessPair(0.008, p1, p0, n)}, X_WO,
                                              plan)
    assert set(out) == {"azimuth_2"}


def test_a_touching_finger_s_azimuth_is_where_it_touches_not_its_witness():
    """In contact the azimuth about the tool's axis comes from the finger's action point of
    the last update's record (a many-part object's witness in penetration is the deepest
    point of one convex part); out of contact from its witness point."""
    from types import SimpleNamespace

    from hom.sim.controller import HomController
    from hom.sim.queries import WitnessPair

    X_WO = np.eye(4)
    finger = SimpleNamespace(number=1, axis_B=np.array([0.0, 1.0, 0.0]))
    stub = SimpleNamespace(fingers=[finger], _body_pose=lambda f: np.eye(4), log=[])
    plan = SimpleNamespace(free=(), pinch=(1,))
    r = 0.006
    p0 = np.array([r * np.cos(0.3), r * np.sin(0.3), 0.05])  # witness at 0.3 rad
    w = {1: WitnessPair(-0.001, p0, p0, -p0 / np.linalg.norm(p0))}
    out = HomController._azimuth_observations(stub, w, X_WO, plan)
    assert out["azimuth_1"] == pytest.approx(0.3)
    touched = np.array([r * np.cos(-0.2), r * np.sin(-0.2), 0.04])
    stub.log.append(SimpleNamespace(action_point={1: touched}))  # the last update's record
    out = HomController._azimuth_observations(stub, w, X_WO, plan)
    assert out["azimuth_1"] == pytest.approx(-0.2)


def test_an_updates_witness_pairs_make_no_reference_cycle():
    """The views of an update's witness pairs point at them, not the other way round: when the
    update ends they go at once (not at the garbage collector's next pass, with the update's
    query object and the controller)."""
    import gc

    from hom.sim.controller import _LazyWitness

    lazy = _LazyWitness(object(), object(), np.eye(4))
    views = (lazy.distances, lazy.contacts)
    assert all(v.lazy is lazy for v in views)
    assert not any(lazy is r2 for r in gc.get_referents(lazy) for r2 in gc.get_referents(r))


def test_pair_distance_takes_drakes_query_where_the_kernel_is_not_better():
    """Two polytopes: Drake's query (exact there; the experiments were tuned with its choice of
    witness points); a curved shape: the compiled kernel; a case the kernel cannot settle
    (overlapping capsule cores): Drake's query, counted."""
    from types import SimpleNamespace

    from hom.sim.controller import HomController

    class Query:
        calls = 0

        def ComputeSignedDistancePairClosestPoints(self, g, o):  # noqa: N802 (Drake's name)
            Query.calls += 1
            return SimpleNamespace(distance=0.25, p_ACa=np.array([0.0, 0.0, 0.1]),
                                   p_BCb=np.zeros(3), nhat_BA_W=np.array([0.0, 0.0, 1.0]),
                                   id_A=g)

    box = (0, np.array([[x, y, z] for x in (-.01, .01) for y in (-.01, .01) for z in (-.01, .01)]),
           np.zeros(3), False)
    capsule = (0, np.array([[0, 0, -0.01], [0, 0, 0.01]]), np.array([0, 0, 0.005]), True)
    X_WO = np.eye(4)
    X_WO[:3, 3] = [0.0, 0.0, -0.05]
    X_rot = np.eye(4)
    X_rot[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    for shape_f, shape_o, X_obj, drake in ((box, box, X_WO, True), (capsule, box, X_WO, False),
                                           (capsule, capsule, X_rot, True)):
        f = SimpleNamespace(geom_ids=["g"], geom_poses=[np.eye(4)], shapes=[shape_f])
        fake = SimpleNamespace(_obj_geoms=[("o", np.eye(4))], _obj_shapes=[shape_o],
                               _body_pose=lambda _: np.eye(4), witness_fallbacks=0)
        Query.calls = 0
        out = np.empty(10)
        d = HomController._pair_distance(fake, Query(), f, 0, 0, X_obj, out)
        assert Query.calls == int(drake)
        if drake:  # placed from the query's result: finger point, object point, nhat_BA
            assert d == 0.25
            np.testing.assert_allclose(out[1:4], [0, 0, 0.1])
            np.testing.assert_allclose(out[4:7], X_obj[:3, 3])
            np.testing.assert_allclose(out[7:10], [0, 0, 1.0])
        else:  # the kernel: a capsule 5 mm above a box of 10 mm half-size, 50 mm below
            assert d == pytest.approx(0.05 - 0.01 - 0.01 - 0.005, abs=1e-12)
        assert fake.witness_fallbacks == int(shape_f[3] and drake)
