# SPDX-License-Identifier: GPL-3.0-or-later
"""The per-frame retargeting pose (thesis Eq. 6.3-6.8) on the toy hand (no bpy).

A motion generated from known poses (object points = the posed hand's pad
points, normals = -hand normals, markers = posed marker points) retargeted
onto the SAME hand recovers the poses; pass 1 chains its seeds; the process
pool equals the inline run; the table term pushes a penetrating hand out;
a stop flag stops; the baselines miss contacts on a longer-fingered target
that the full method meets."""
import threading

import numpy as np
import pytest

from contact_edit_ext.contact_edit import ContactEditError
from contact_edit_ext.solvers.retarget import baselines, passes, pose
from contact_edit_ext.solvers.retarget.problem import Box, FrameContacts, KeyVectors, RetargetProblem, ObjectMotion

from toyhand import (grasp_thetas, marker_points, pad_points, palm_point, tip_points, toy_hand,
                     transfer_points)

F = 5


def _motion(source, thetas, target=None, segments=(2, 3)):
    """(problem on the target, source tips (F,k,3), source palm (F,3)):
    contacts on the pads of the phalanges ``segments``."""
    target = target or source
    mf, mb = marker_points(source)
    tf, tb = (mf, mb) if target is source else marker_points(target)
    pf, pb, groups = pad_points(source, segments=segments)
    hf, hb = (pf, pb) if target is source else transfer_points(source, target, pf, pb)
    contacts = []
    for th in thetas:
        X, U = source.points(th, pf, pb)
        contacts.append(FrameContacts(hf, hb, X, -U, groups=groups))
    mx = np.stack([source.points(th, mf, mb)[0] for th in thetas])
    prob = RetargetProblem(target, 120.0, tf, tb, mx, np.ones(len(tf)), contacts)
    sf, sb = tip_points(source)
    pf1, pb1 = palm_point(source)
    tips = np.stack([source.points(th, sf, sb)[0] for th in thetas])
    palm = np.stack([source.points(th, pf1, pb1)[0][0] for th in thetas])
    return prob, tips, palm


@pytest.fixture(scope="module")
def hand():
    return toy_hand()


@pytest.fixture(scope="module")
def identity(hand):
    thetas = grasp_thetas(hand, F)
    prob, _, _ = _motion(hand, thetas)
    roots = passes.pass1_root(prob)
    return prob, thetas, roots


def test_box_sdf_and_gradient():
    c, s = np.cos(0.4), np.sin(0.4)
    M = np.eye(4)
    M[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    M[:3, 3] = (0.1, -0.2, 0.3)
    box = Box(M, np.array([0.3, 0.2, 0.05]))
    local = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.15], [0.5, 0.0, 0.0], [0.4, 0.3, 0.0], [0.29, 0.0, 0.0]])
    world = local @ M[:3, :3].T + M[:3, 3]
    assert box.sdf(world) == pytest.approx([-0.05, 0.1, 0.2, np.hypot(0.1, 0.1), -0.01], abs=1e-12)
    rng = np.random.default_rng(0)
    P = world[[1, 2, 3, 4]] + rng.normal(scale=1e-3, size=(4, 3))
    g = box.sdf_grad(P)
    e = 1e-7
    num = np.stack([(box.sdf(P + e * ax) - box.sdf(P - e * ax)) / (2 * e) for ax in np.eye(3)], axis=1)
    assert np.abs(g - num).max() < 1e-6
    with pytest.raises(ContactEditError, match="rigid"):
        Box(np.diag([2.0, 1, 1, 1]), np.ones(3))
    with pytest.raises(ContactEditError, match="positive"):
        Box(np.eye(4), np.array([1.0, 0.0, 1.0]))


def test_jacobian_matches_central_differences(hand, identity):
    prob, thetas, _ = identity
    # a table under the hand and two key vectors: every residual block present
    mf, mb = marker_points(hand)
    z = hand.skin(thetas[2])[0][:, 2].min()
    table = Box(np.array([[1, 0, 0, 0.1], [0, 1, 0, 0.05], [0, 0, 1, z + 0.004 - 0.05], [0, 0, 0, 1.0]]),
                np.array([0.5, 0.5, 0.05]))
    kv = KeyVectors(mf[:2], mb[:2], mf[2:4], mb[2:4], np.full((F, 2, 3), 0.01), np.ones((F, 2)))
    p = prob.variant(table=table, key_vectors=kv)
    rng = np.random.default_rng(3)
    th = thetas[2] + rng.normal(scale=0.05, size=hand.n_dofs)
    obj = pose.PoseObjective(p, 2, th, thetas[2] * 0.5)
    x = th[obj.free]
    r, J = obj.residual_jacobian(x)
    assert (obj._parts(th, *hand.skin(th, obj.bind))["table"] > 0).sum() >= 3
    e = 1e-6
    num = np.stack([(obj.residuals(x + e * ax) - obj.residuals(x - e * ax)) / (2 * e) for ax in np.eye(len(x))], 1)
    assert np.allclose(r, obj.residuals(x))
    assert np.abs(J - num).max() < 1e-4 * max(1.0, np.abs(J).max())


def test_identity_recovery_and_pass1_seeds(hand, identity):
    prob, thetas, roots = identity
    rest = hand.rest_theta
    nonroot = prob.free_prior
    assert np.array_equal(roots[:, nonroot], np.broadcast_to(rest[nonroot], (F, nonroot.sum())))
    # pass 1 seeds each frame from the previous solution: re-solving a frame from that seed is the same
    f = 3
    th0 = rest.copy()
    th0[prob.root_dofs] = roots[f - 1, prob.root_dofs]
    again = pose.solve_frame(prob, f, th0, th0, free=prob.root_dofs, **passes.PASS1)
    assert np.abs(again.theta - roots[f]).max() < 1e-12
    # the root from rest fingers is close already (within a few cm / a few tenths of a radian)
    assert np.abs(roots[:, :3] - thetas[:, :3]).max() < 0.05
    res = passes.pass2(prob, roots, result=True)
    err = np.abs(res.thetas - thetas)
    assert err[:, 3:].max() < 0.02, err.max(axis=0)
    assert err[:, :3].max() < 5e-4                                 # metres
    assert np.nanmax(res.contact_mean) < 5e-4
    assert (res.iterations < 30).all()


def test_pool_equals_inline_and_reports_progress(identity, monkeypatch):
    prob, thetas, roots = identity
    inline = passes.pass2(prob, roots, workers=1)
    seen = []
    monkeypatch.setattr(passes, "IN_PROCESS_FRAMES", 0)          # the pool even for these few frames
    pooled = passes.pass2(prob, roots, workers=2, chunk=2, progress=lambda d, t: seen.append((d, t)), result=True)
    assert pooled.workers == 2
    pooled = pooled.thetas
    assert np.abs(pooled - inline).max() < 1e-9
    assert [d for d, _ in seen] == sorted(d for d, _ in seen) and seen[-1] == (F, F) and len(seen) == 3
    # resolve (refinement) from perturbed seeds converges back near the truth
    frames = np.array([1, 3])
    seeds = thetas[frames] + 0.05
    seeds[:, prob.root_dofs] = thetas[frames][:, prob.root_dofs]
    again = passes.resolve(prob, frames, seeds)
    assert np.abs(again - thetas[frames]).max() < 0.02
    # a few frames asked of a pool are solved in this process (a pool costs seconds to start): same result
    monkeypatch.setattr(passes, "IN_PROCESS_FRAMES", 48)
    few = passes.run_frames(prob, frames, seeds, seeds, workers=2)
    assert few.workers == 1 and np.array_equal(few.thetas, passes.run_frames(prob, frames, seeds, seeds).thetas)


def test_stop_flag_stops(identity):
    prob, _, roots = identity
    stop = threading.Event()
    stop.set()
    with pytest.raises(passes.Stopped) as e:
        passes.pass2(prob, roots, stop=stop)
    assert not e.value.solved.any()
    stop.clear()

    def progress(done, total):
        if done >= 2:
            stop.set()
    with pytest.raises(passes.Stopped, match="after 2 of 5") as e:
        passes.pass2(prob, roots, chunk=1, progress=progress, stop=stop)
    assert e.value.solved.tolist() == [True, True, False, False, False]
    assert np.array_equal(e.value.thetas[2:], roots[2:])
    stop.set()
    with pytest.raises(passes.Stopped, match="pass 1"):
        passes.pass1_root(prob, stop=stop)


def test_table_term_pushes_the_hand_out(hand):
    th = grasp_thetas(hand, 3)[1:2]
    prob, _, _ = _motion(hand, th)
    V = hand.skin(th[0])[0]
    top = V[:, 2].min() + 0.005                       # the generating pose sinks 5 mm into the table
    table = Box(np.array([[1, 0, 0, V[:, 0].mean()], [0, 1, 0, V[:, 1].mean()], [0, 0, 1, top - 0.05],
                          [0, 0, 0, 1.0]]), np.array([0.3, 0.3, 0.05]))
    free = pose.solve_frame(prob, 0, th[0], th[0])
    pen0 = -table.sdf(hand.skin(free.theta)[0]).min()
    assert pen0 == pytest.approx(0.005, abs=5e-4)
    p = prob.variant(table=table)
    r = pose.solve_frame(p, 0, th[0], th[0])
    pen = -table.sdf(hand.skin(r.theta)[0]).min()
    assert pen < 1e-3 and r.terms["table"] > 0
    assert r.contact_distance["mean"] < 0.005


def _box_solid(center, half, frames):
    import trimesh
    b = trimesh.creation.box(extents=2 * np.asarray(half, float))
    M = np.tile(np.eye(4), (frames, 1, 1))
    M[:, :3, 3] = center
    return ObjectMotion(np.asarray(b.vertices), np.asarray(b.faces), M)


def test_object_term_pushes_the_hand_out_of_the_object(hand):
    """The (optional) object term: vertices found inside the object join
    Gamma_O against their nearest surface plane; the Jacobian matches."""
    th = grasp_thetas(hand, 3)[1:2]
    prob, _, _ = _motion(hand, th)
    V = hand.skin(th[0])[0]
    top = V[:, 2].min() + 0.005                       # the generating pose sinks 5 mm into a box under it
    solid = _box_solid((V[:, 0].mean(), V[:, 1].mean(), top - 0.05), (0.3, 0.3, 0.05), 1)
    idx, C, n = solid.penetration(0, V)
    assert len(idx) and np.allclose(n, (0, 0, 1)) and np.allclose(C[:, 2], top)
    depth = lambda t: max(0.0, top - hand.skin(t)[0][:, 2].min())              # noqa: E731
    off = pose.solve_frame(prob.variant(solid=solid), 0, th[0], th[0])          # weight 0 (default): no term
    assert "object" not in off.terms and depth(off.theta) == pytest.approx(0.005, abs=5e-4)
    p = prob.variant(solid=solid, weights={**prob.weights, "object": 1000.0})
    r = pose.solve_frame(p, 0, th[0], th[0])
    assert r.terms["object"] > 0 and depth(r.theta) < 1e-3
    assert r.contact_distance["mean"] < 0.005
    # the Jacobian of the object rows, by central differences
    obj = pose.PoseObjective(p, 0, th[0] + 0.01, th[0], object_rows=(idx, C, n))
    x = obj.theta0[obj.free]
    res, J = obj.residual_jacobian(x)
    assert (obj._parts(obj.full(x), *hand.skin(obj.full(x), obj.bind))["object"] > 0).sum() >= 3
    e = 1e-6
    num = np.stack([(obj.residuals(x + e * ax) - obj.residuals(x - e * ax)) / (2 * e) for ax in np.eye(len(x))], 1)
    assert np.abs(J - num).max() < 1e-4 * max(1.0, np.abs(J).max())
    with pytest.raises(ContactEditError, match="one matrix per frame"):
        prob.variant(solid=_box_solid((0, 0, 0), (1, 1, 1), 2))


def test_authors_setup_runs_mma_with_forward_differences(identity):
    prob, thetas, roots = identity
    r = pose.solve_frame(prob, 2, roots[2], roots[2], method="authors")
    obj = pose.PoseObjective(prob, 2, roots[2], roots[2], max_pairs=None)
    f0 = obj.value_grad(roots[2][obj.free])[0]
    f1 = obj.value_grad(r.theta[obj.free])[0]
    assert np.isfinite(r.theta).all() and f1 < f0         # their prior (50 per rad, L1) barely lets it move
    assert r.iterations > 100                      # 100 MMA evaluations, each with D forward differences
    lm = pose.solve_frame(prob, 2, roots[2], roots[2])
    assert lm.contact_distance["mean"] < r.contact_distance["mean"]


def test_baselines_miss_contacts_on_longer_fingers(hand):
    target = toy_hand(finger_scale=1.2)
    thetas = grasp_thetas(hand, 4, seed=2)
    prob, tips, palm = _motion(hand, thetas, target, segments=(3,))      # fingertip pads
    # the source's markers disagree with the contacts on longer fingers: weigh them down (an artist's setting)
    prob = prob.variant(weights={"marker": 0.3})
    roots = passes.pass1_root(prob)
    ours = passes.pass2(prob, roots, result=True)
    # the baselines get our root, fingers at rest as seeds
    seeds = np.tile(target.rest_theta, (len(thetas), 1))
    seeds[:, prob.root_dofs] = ours.thetas[:, prob.root_dofs]
    tf, tb = tip_points(target)
    pf, pb = palm_point(target)
    tip = baselines.fingertip_problem(prob, tips, tf, tb)
    scale = baselines.hand_scale(tips, palm, target.points(target.rest_theta, tf, tb)[0],
                                 target.points(target.rest_theta, pf, pb)[0][0])
    assert 1.0 < scale < 1.3
    dex = baselines.dexpilot_problem(prob, tips, palm, tf, tb, pf, pb, scaling=scale)
    errors = {}
    for name, p in (("tips", tip), ("dexpilot", dex)):
        th = passes.pass2(p, seeds)
        assert np.abs(th[:, p.root_dofs] - seeds[:, p.root_dofs]).max() == 0.0      # the root stays given
        errors[name] = np.mean([pose.contact_error(target, c, t)[0]["mean"] for c, t in zip(prob.contacts, th)])
    mine = np.nanmean(ours.contact_mean)
    assert mine < 1e-3
    assert errors["tips"] > 3 * mine and errors["dexpilot"] > 3 * mine, (mine, errors)


def test_dexpilot_projection_hysteresis():
    # one S1 vector whose source length goes 4 cm -> 2 cm -> 4 cm -> 6 cm: projected from frame 1 to 2
    origin, task, n1, n2 = baselines.key_vector_pairs(2)
    assert (n1, n2) == (1, 0) and origin.tolist() == [2, 0, 0] and task.tolist() == [1, 1, 2]
    L = np.array([0.04, 0.02, 0.04, 0.06])
    V = np.zeros((4, 3, 3))
    V[:, 0, 0] = L
    V[:, 1:, 1] = 0.1
    T, W = baselines.dexpilot_targets(V, n1, n2, scaling=1.5)
    assert W[:, 0].tolist() == [1.0, 200.0, 200.0, 1.0] and (W[:, 1:] == 10.0).all()
    assert T[:, 0, 0] == pytest.approx([0.06, 1e-4, 1e-4, 0.09], rel=1e-6)
    assert T[:, 1, 1] == pytest.approx(0.15)


def test_bad_input(hand, identity):
    prob, thetas, roots = identity
    mf, mb = marker_points(hand)
    good = dict(rig=hand, fps=120.0, marker_faces=mf, marker_bary=mb, marker_xyz=prob.marker_xyz,
                marker_weights=np.ones(len(mf)), contacts=prob.contacts)
    for change, msg in (({"marker_xyz": prob.marker_xyz[:, :3]}, "marker_xyz must have shape"),
                        ({"contacts": prob.contacts[:2]}, "one FrameContacts per frame"),
                        ({"fps": 0.0}, "fps"),
                        ({"rig": "hand"}, "solvers rig"),
                        ({"weights": {"contact": 1.0}}, "Unknown weight 'contact'"),
                        ({"weights": {"table": -1.0}}, "weight 'table'"),
                        ({"marker_faces": mf + 10 ** 6}, "marker_faces must be indices"),
                        ({"marker_xyz": np.full_like(prob.marker_xyz, np.nan)}, "NaN")):
        with pytest.raises(ContactEditError, match=msg):
            RetargetProblem(**{**good, **change})
    with pytest.raises(ContactEditError, match="zero length"):
        FrameContacts([0], [[1, 0, 0]], [[0, 0, 0]], [[0, 0, 0]])
    with pytest.raises(ContactEditError, match="frame must be an integer in"):
        pose.solve_frame(prob, F, roots[0], roots[0])
    with pytest.raises(ContactEditError, match="Pose vector has"):
        pose.solve_frame(prob, 0, roots[0][:3], roots[0])
    with pytest.raises(ContactEditError, match="method must be one of"):
        pose.solve_frame(prob, 0, roots[0], roots[0], method="SLSQP")
    with pytest.raises(ContactEditError, match="root_thetas must have shape"):
        passes.pass2(prob, roots[:2])
    with pytest.raises(ContactEditError, match="workers must be an integer"):
        passes.pass2(prob, roots, workers=0)
    with pytest.raises(ContactEditError, match="progress must be callable"):
        passes.pass2(prob, roots, progress=3)
    with pytest.raises(ContactEditError, match="source_tips must have shape"):
        baselines.fingertip_problem(prob, np.zeros((F, 2, 3)), *tip_points(hand))


def test_pass1_finds_a_root_facing_elsewhere(hand):
    """The source motion faces away from the target's rest pose (root turned
    by 180 degrees about Y): from rest, frame 0 runs into the edge of its
    +-pi window; restarting from other root orientations lands nearer, and
    pass 2 then recovers the motion, its root unwrapped through +-pi."""
    thetas = grasp_thetas(hand, 3)
    thetas[:, 4] += np.pi
    thetas[:, 3:6] = (thetas[:, 3:6] + np.pi) % (2 * np.pi) - np.pi
    prob, _, _ = _motion(hand, thetas)
    plain = passes.pass1_root(prob, restarts=False)
    roots = passes.pass1_root(prob)

    def turn(th):                   # angle (rad) between the solved and the true root rotation, frame 0
        R = hand.skin_matrices(th)[0][0][:3, :3] @ hand.skin_matrices(thetas[0])[0][0][:3, :3].T
        return np.arccos(np.clip(0.5 * (np.trace(R) - 1), -1, 1))
    assert turn(roots[0]) < turn(plain[0]) and abs(plain[0, 5]) == pytest.approx(np.pi)   # plain: stuck at -pi
    th = passes.pass2(prob, roots)
    assert np.abs(th - thetas)[:, 6:].max() < 0.02
    # the root turns through +-pi: followed continuously (unwrapped), the same rotations as the source
    assert np.abs(np.diff(th[:, 3:6], axis=0)).max() < 0.5 and np.abs(th[:, 4]).max() > np.pi
    K, K0 = (np.stack([hand.skin_matrices(t)[0][0] for t in a]) for a in (th, thetas))
    assert np.abs(K - K0).max() < 5e-3


def test_rigid_parts_target(hand):
    """A rigid multi-part hand (one part per bone, the skin as its wrapper) is
    solved the same way; a table 3 mm into the middle frame's pose pushes
    that frame out."""
    from contact_edit_ext.solvers.wrapper import Part, RigidPartsRig
    dom = hand.dominant_bone()[hand.faces[:, 0]]
    parts = [Part(hand.X, hand.faces[dom == b], b) for b in np.unique(dom)]
    rr = RigidPartsRig(hand.names, hand.parent, hand.rest, hand.order, hand.loc0, hand.rot0, hand.scale0,
                       hand.dofs, hand.lower, hand.upper, hand.rest_theta, hand.arm_world, hand.X, hand.faces, parts)
    thetas = grasp_thetas(rr, 3)
    prob, _, _ = _motion(rr, thetas)
    z = rr.skin(thetas[1])[0][:, 2].min()
    table = Box(np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, z + 0.003 - 0.05], [0, 0, 0, 1.0]]),
                np.array([1.0, 1.0, 0.05]))
    prob = prob.variant(table=table)
    res = passes.pass2(prob, passes.pass1_root(prob), result=True)
    assert np.abs(res.thetas - thetas)[[0, 2]].max() < 0.02
    pen = [-table.sdf(rr.skin(t)[0]).min() for t in res.thetas]
    assert pen[1] < 1e-3 and max(pen[0], pen[2]) < 0
    assert res.contact_mean[1] < 2e-3


def test_frames_without_markers_or_contacts_keep_their_seed(identity):
    prob, _, roots = identity
    empty = [FrameContacts.empty()] + prob.contacts[1:]
    p = prob.variant(marker_faces=np.zeros(0, np.int64), marker_bary=np.zeros((0, 3)),
                     marker_xyz=np.zeros((F, 0, 3)), marker_weights=np.zeros(0), contacts=empty)
    r = pose.solve_frame(p, 0, roots[0], roots[0])
    assert r.status == "nothing to solve" and np.array_equal(r.theta, roots[0])
    assert pose.solve_frame(p, 1, roots[1], roots[1]).contact_distance["mean"] < 1e-3


@pytest.fixture(scope="module")
def longer(hand):
    """The source grasp on a target with 1.2x longer fingers, markers at
    full weight: the contacts cannot all be met (the markers disagree)."""
    target = toy_hand(finger_scale=1.2)
    prob, _, _ = _motion(hand, grasp_thetas(hand, 12, seed=2), target, segments=(2, 3))
    return prob, passes.pass1_root(prob)


def test_l1_contact_loss_lowers_the_mean_distance(longer):
    """The L1 loss (IRLS, the default) minimises the sum of the distances,
    so the mean distance the metric reports is lower than with the
    thesis' L2 (measured on this toy: 1.6 vs 1.9 mm, about -15 %); the
    reweighting keeps the L2 solve's root window and bounds."""
    prob, roots = longer
    assert prob.contact_loss == "l1"
    mean = {}
    for loss in ("l2", "l1"):
        r = [pose.solve_frame(prob, f, roots[f], roots[f], loss=loss) for f in (3, 6, 9)]
        mean[loss] = np.mean([x.contact_distance["mean"] for x in r])
        for x in r:
            assert (x.theta >= prob.rig.lower - 1e-12).all() and (x.theta <= prob.rig.upper + 1e-12).all()
    print({k: round(v * 1e3, 3) for k, v in mean.items()})
    assert mean["l1"] < 0.93 * mean["l2"], mean
    u = prob.length_unit
    assert pose.irls_scale(np.array([0.02, 0.001, 0.0]), u) == pytest.approx([0.5, 10.0, 1 / pose.IRLS_EPS])
    assert pose.solve_frame(prob, 6, roots[6], roots[6], loss="l1", irls=0).theta == pytest.approx(
        pose.solve_frame(prob, 6, roots[6], roots[6], loss="l2").theta)
    with pytest.raises(ContactEditError, match="contact_loss must be one of"):
        prob.variant(contact_loss="huber")
    with pytest.raises(ContactEditError, match="loss must be one of"):
        pose.solve_frame(prob, 6, roots[6], roots[6], loss="L1")


def test_correct_brings_the_fitted_curve_onto_the_contacts(longer):
    """``refine.correct``: the control points of the fitted curve solved for
    Eq. 6.3 over all frames: the curve closes much of the contact distance
    that the fit (4 control points for 12 frames) adds to the per-frame
    solves (measured 2.10 -> 2.57 -> 2.37 mm), stays inside the bounds and
    under the acceleration threshold (also one the plain fit just meets)."""
    from contact_edit_ext.solvers.retarget import refine, spline
    prob, roots = longer
    th = passes.pass2(prob, roots)
    rig = prob.rig
    lo, hi = rig.lower.copy(), rig.upper.copy()
    lo[3:6], hi[3:6] = -np.inf, np.inf                       # the free root rotation (pipeline.fit_bounds)
    fit = spline.fit(th, 4, lo, hi)
    F = prob.n_frames

    def dist(curve):
        t = curve.evaluate(np.arange(F))
        return np.mean([pose.contact_error(rig, c, x)[0]["mean"] for c, x in zip(prob.contacts, t)])
    kinds = [d.kind for d in rig.dofs]
    acc0 = refine.acceleration(fit.evaluate(np.arange(F)), prob.fps, kinds).max()
    for threshold in (1e5, acc0):
        cor = refine.correct(prob, fit, lo, hi, threshold=threshold, iterations=10)
        t = cor.evaluate(np.arange(F))
        acc = refine.acceleration(t, prob.fps, kinds).max()
        print(threshold, round(dist(fit) * 1e3, 3), round(dist(cor) * 1e3, 3), acc0, acc, cor.info["correction"])
        gap = dist(fit) - np.mean([pose.contact_error(rig, c, x)[0]["mean"] for c, x in zip(prob.contacts, th)])
        assert gap > 3e-4 and dist(cor) < dist(fit) - 0.3 * gap
        assert (cor.control >= lo - 1e-12).all() and (cor.control <= hi + 1e-12).all()
        obj = cor.info["correction"]["objective"]
        assert obj[-1] < obj[0] and cor.info["correction"]["iterations"] >= 2
        if threshold < 1e5:
            assert acc <= threshold * 1.001
    with pytest.raises(ContactEditError, match="DOFs over"):
        refine.correct(prob, spline.fit(th[:, :6], 4), lo, hi)


def test_root_follows_a_motion_past_its_location_bounds(hand):
    """The rig's root location box (the grasp solver's workspace about the
    armature's rest: here +-25 cm) does not hold a source motion back that
    travels 80 cm: the pose solves slide a window of the box's width with
    the root (``pose.root_window``) and the spline fit leaves the root's
    location unbounded (``pipeline.fit_bounds``).  Before, pass 1 stayed on
    the bound until the contacts pulled the hand off it in one jump, and
    the fit clipped the curve to the box."""
    import copy
    from contact_edit_ext.solvers.retarget import pipeline, spline
    tight = copy.copy(hand)
    tight.lower, tight.upper = hand.lower.copy(), hand.upper.copy()
    tight.lower[:3], tight.upper[:3] = -0.25, 0.25
    F = 11
    thetas = grasp_thetas(hand, F)
    thetas[:, 0] += np.linspace(0.0, 0.8, F)                    # 8 cm per frame, to x = 0.9 m
    prob, _, _ = _motion(tight, thetas)
    roots = passes.pass1_root(prob)
    assert np.abs(roots[:, :3] - thetas[:, :3]).max() < 0.05
    th = passes.pass2(prob, roots)
    assert np.abs(th[:, :3] - thetas[:, :3]).max() < 5e-4        # metres
    assert np.abs(th - thetas)[:, 3:].max() < 0.02
    lo, hi = pipeline.fit_bounds(tight, prob.root_dofs)
    assert np.isinf(lo[:6]).all() and np.isinf(hi[:6]).all()
    assert np.array_equal(lo[6:], tight.lower[6:]) and np.array_equal(hi[6:], tight.upper[6:])
    curve = spline.fit(th, F, lo, hi).evaluate(np.arange(F))
    assert np.abs(curve[:, 0] - thetas[:, 0]).max() < 1e-3
    # the window slides with the start and keeps the box's width
    w_lo, w_hi = pose.root_window(prob, th[-1], np.arange(tight.n_dofs))
    np.testing.assert_allclose([w_lo[0], w_hi[0]], [th[-1, 0] - 0.25, th[-1, 0] + 0.25])
    assert np.array_equal(w_lo[6:], tight.lower[6:])
