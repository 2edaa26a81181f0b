# SPDX-License-Identifier: GPL-3.0-or-later
"""Rig kinematics and the grasp solver on a numpy-only finger (no bpy)."""
import numpy as np
import pytest

from contact_edit_ext.contact_edit import ContactEditError
from contact_edit_ext.solvers import grasp
from contact_edit_ext.solvers.rig import Binding
from contact_edit_ext.solvers.session import SolveSession
from rigs import finger_rig, random_points


def _bent(rig, flex, abduction=0.2):
    th = np.zeros(rig.n_dofs)
    for k, name in enumerate(rig.dof_names()):
        if name.endswith("rot.X") and not name.startswith("root"):
            th[k] = flex
        elif name == "p1.rot.Z":
            th[k] = abduction
    return th


def _skew_world():
    A = np.eye(4)
    c, s = np.cos(0.7), np.sin(0.7)
    A[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.diag([1.2, 0.9, 1.1])
    A[:3, 3] = (0.1, -0.2, 0.05)
    return A


@pytest.fixture(scope="module")
def rig():
    return finger_rig(arm_world=_skew_world())


def test_jacobians_match_central_differences(rig):
    th = np.random.default_rng(3).uniform(rig.lower, rig.upper) * 0.6
    bnd = rig.binding(*random_points(rig, 60))
    P, U, JP, JU = rig.jacobians(th, bnd)
    eps = 1e-6
    for k in range(rig.n_dofs):
        d = np.zeros(rig.n_dofs)
        d[k] = eps
        Pp, Up = rig.skin(th + d, bnd)
        Pm, Um = rig.skin(th - d, bnd)
        assert np.abs((Pp - Pm) / (2 * eps) - JP[:, k]).max() <= 1e-6 * np.abs(JP).max()
        assert np.abs((Up - Um) / (2 * eps) - JU[:, k]).max() <= 1e-6 * np.abs(JU).max()


def test_objective_gradient_matches_central_differences(rig):
    f, b = random_points(rig, 200)
    th_true = np.random.default_rng(4).uniform(rig.lower, rig.upper) * 0.5
    q, n = rig.points(th_true, f, b)
    obj = grasp.GraspObjective(rig, f, b, q + 0.002, -n, weights={"prior": 0.5})
    x = np.random.default_rng(5).uniform(rig.lower, rig.upper) * 0.3
    fx, g = obj.value_grad(x)
    eps = 1e-6
    gd = np.array([(obj.value_grad(x + eps * e, False)[0] - obj.value_grad(x - eps * e, False)[0]) / (2 * eps)
                   for e in np.eye(len(x))])
    assert np.abs(g - gd).max() <= 1e-6 * np.abs(gd).max()
    # the least-squares residuals describe the same objective
    r, J = obj.residual_jacobian(x)
    assert abs(r @ r - fx) <= 1e-9 * fx
    assert np.abs(2 * J.T @ r - g).max() <= 1e-8 * np.abs(g).max()


@pytest.mark.parametrize("method", ["LD_SLSQP", "LM", "LD_LBFGS"])
def test_recovers_a_known_pose(rig, method):
    f, b = random_points(rig, 300)
    th_true = rig.lower + (rig.upper - rig.lower) * np.random.default_rng(6).uniform(0.35, 0.6, rig.n_dofs)
    th_true[:3] = (0.02, -0.01, 0.015)
    th_true[3:6] = (0.3, -0.2, 0.25)
    q, n = rig.points(th_true, f, b)
    r = grasp.solve(rig, f, b, q, -n, weights={"prior": 0.0}, method=method, max_iter=2000)
    size = rig.bounding_size()
    assert np.abs(r.theta - th_true).max() <= 0.01
    assert r.contact_distance["max"] <= 1e-4 * size
    assert r.normal_alignment > 0.9999


def test_bounds_are_respected_when_targets_are_out_of_reach(rig):
    f, b = random_points(rig, 200)
    th = np.zeros(rig.n_dofs)
    th[6:] = 2.5                                    # far past every flexion limit
    q, n = rig.points(th, f, b)
    for method in ("LD_SLSQP", "LM", "LN_BOBYQA"):
        r = grasp.solve(rig, f, b, q, -n, method=method, max_iter=300)
        assert (r.theta >= rig.lower - 1e-12).all() and (r.theta <= rig.upper + 1e-12).all(), method
        at_bound = np.isclose(r.theta, rig.lower, atol=1e-6) | np.isclose(r.theta, rig.upper, atol=1e-6)
        assert at_bound[6:].any(), method         # the limits are active, not ignored


def test_locked_dofs_stay_and_prior_pulls(rig):
    f, b = random_points(rig, 200)
    th_true = _bent(rig, 0.5)
    q, n = rig.points(th_true, f, b)
    locked = np.arange(6)
    r = grasp.solve(rig, f, b, q, -n, locked=locked, weights={"prior": 0.0})
    assert np.array_equal(r.theta[:6], np.zeros(6))
    assert np.abs(r.theta - th_true).max() < 1e-4
    strong = grasp.solve(rig, f, b, q, -n, locked=locked, weights={"prior": 1e7})
    assert np.abs(strong.theta[6:]).max() < 0.05 < np.abs(r.theta[6:]).max()
    assert strong.objective["prior"] > 0


def test_bad_input_is_a_clear_error(rig):
    f, b = random_points(rig, 20)
    q, n = rig.points(np.zeros(rig.n_dofs), f, b)
    with pytest.raises(ContactEditError, match="No contact pairs"):
        grasp.solve(rig, [], np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
    bad = q.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ContactEditError, match="NaN"):
        grasp.solve(rig, f, b, bad, -n)
    with pytest.raises(ContactEditError, match="do not match"):
        grasp.solve(rig, f, b, q[:5], -n)
    with pytest.raises(ContactEditError, match="Unknown solver"):
        grasp.solve(rig, f, b, q, -n, method="GD")
    with pytest.raises(ContactEditError, match="Unknown weight"):
        grasp.solve(rig, f, b, q, -n, weights={"dist": 1})
    with pytest.raises(ContactEditError, match="Every DOF is locked"):
        grasp.solve(rig, f, b, q, -n, locked=np.arange(rig.n_dofs))
    with pytest.raises(ContactEditError, match="face the hand mesh does not have"):
        grasp.solve(rig, f + 10 ** 6, b, q, -n)


def test_callback_stops_and_exceptions_surface(rig):
    f, b = random_points(rig, 100)
    th = _bent(rig, 0.8)
    q, n = rig.points(th, f, b)
    seen = []
    r = grasp.solve(rig, f, b, q, -n, callback=lambda t, v, k: seen.append(v) or k >= 5)
    assert r.status == "stopped" and len(seen) == 4      # evaluation 1 is f(theta0)
    assert r.objective["total"] <= max(seen) and r.objective["total"] == pytest.approx(min(seen))

    def boom(t, v, k):
        raise ValueError("callback failed")
    with pytest.raises(ContactEditError, match="callback failed"):
        grasp.solve(rig, f, b, q, -n, callback=boom)


def test_solve_session_state_machine(rig):
    f, b = random_points(rig, 150)
    th = _bent(rig, 0.7)
    q, n = rig.points(th, f, b)
    s = SolveSession(grasp.solve, rig=rig, hand_faces=f, hand_bary=b, target_xyz=q, target_normals=-n)
    assert s.poll() == ("idle", None)
    s.start()
    assert s.wait(30) == "done"
    state, latest = s.poll()
    assert state == "done" and latest[2] >= 1
    assert np.abs(s.result.theta - th).max() < 0.05
    with pytest.raises(ContactEditError):
        s.start()
    # cancel before it can finish: a huge max_iter and a tolerance it never meets
    c = SolveSession(grasp.solve, rig=rig, hand_faces=f, hand_bary=b, target_xyz=q + 0.01,
                     target_normals=-n, method="LN_BOBYQA", max_iter=10 ** 7, ftol_rel=0, xtol_rel=0)
    c.start()
    c.cancel()
    assert c.wait(30) == "cancelled"
    # failures become ContactEditError, not tracebacks
    bad = SolveSession(grasp.solve, rig=rig, hand_faces=f, hand_bary=b, target_xyz=q[:3], target_normals=-n)
    bad.start()
    assert bad.wait(30) == "failed" and "do not match" in str(bad.error)


def test_prior_policy():
    rest, cur = np.zeros(3), np.array([0.1, 0.2, 0.3])
    assert grasp.choose_prior(rest, cur, None)[1] == "rest"
    p, which = grasp.choose_prior(rest, cur, cur.copy())
    assert which == "last solution" and np.array_equal(p, cur)
    p, which = grasp.choose_prior(rest, cur + 0.1, cur)
    assert which == "edited pose" and np.allclose(p, cur + 0.1)


def test_binding_matches_dense_skinning(rig):
    th = np.random.default_rng(8).uniform(rig.lower, rig.upper) * 0.5
    K, _ = rig.skin_matrices(th)
    P, U = rig.pose(th)
    Xh = np.c_[rig.X, np.ones(len(rig.X))]
    dense = np.einsum("vb,bij,vj->vi", rig.W, K[:, :3, :], Xh)
    assert np.abs(P - dense).max() < 1e-14
    assert np.allclose(np.linalg.norm(U, axis=1), 1.0)
    one = Binding(rig.X[:5], rig.N[:5], rig.W[:5])
    assert np.abs(rig.skin(th, one)[0] - P[:5]).max() < 1e-15


def test_dense_and_sparse_bindings_agree(rig, monkeypatch):
    """Small bindings use dense weighted matrices, large ones per-bone blocks."""
    f, b = random_points(rig, 300)
    th = np.random.default_rng(0).uniform(rig.lower, rig.upper) * 0.5

    def loss(P, U):
        return float((P ** 2).sum() + U[:, 0].sum()), 2 * P, np.tile([1.0, 0, 0], (len(U), 1))
    dense = rig.binding(f, b)
    monkeypatch.setattr(Binding, "DENSE_LIMIT", 0)
    sparse = rig.binding(f, b)
    assert dense.dense and not sparse.dense
    (v1, g1), (v2, g2) = rig.skin_vjp(th, dense, loss), rig.skin_vjp(th, sparse, loss)
    assert abs(v1 - v2) <= 1e-12 * abs(v1) and np.abs(g1 - g2).max() <= 1e-10 * np.abs(g1).max()
    assert np.abs(rig.skin(th, dense)[0] - rig.skin(th, sparse)[0]).max() < 1e-14
