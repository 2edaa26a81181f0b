# SPDX-License-Identifier: GPL-3.0-or-later
"""Production-rig skinning over deform units and the live solver (no bpy).

A UnitRig posed by the numpy Rig's own kinematics must reproduce that Rig
exactly (the units are the bones); B-Bone joint weights follow Blender's
blend; the live solver follows a moving target from the previous pose with
a representative pair subset."""
import numpy as np
import pytest

from contact_edit_ext.solvers import grasp
from contact_edit_ext.solvers.live import LiveSolver, LMStepper, subset
from contact_edit_ext.solvers.units import UnitRig, joint_weights, normalize_weights
from contact_edit_ext.contact_edit import ContactEditError

from rigs import finger_rig


class RigModel:
    """A Rig's kinematics as a UnitRig pose model (units = bones)."""

    def __init__(self, rig):
        self.rig = rig

    def matrices(self, theta):
        return self.rig.skin_matrices(theta)[0]

    def derivatives(self, theta):
        K, G = self.rig.skin_matrices(theta, with_generators=True)
        # dK_b/dtheta_k = G_k K_b for the bones that DOF k moves
        return np.einsum("kij,bjl->kbil", G, K) * self.rig.moves.T[:, :, None, None]


@pytest.fixture(scope="module")
def pair():
    rig = finger_rig()
    units = UnitRig(rig.names, rig.dofs, rig.lower, rig.upper, rig.rest_theta, RigModel(rig), rig.X, rig.N,
                    rig.W, faces=rig.faces, unit_bones=rig.names)
    return rig, units


def test_unit_rig_reproduces_the_rig(pair):
    rig, units = pair
    rng = np.random.default_rng(0)
    th = np.clip(rng.normal(scale=0.3, size=rig.n_dofs), rig.lower, rig.upper)
    f = rng.integers(len(rig.faces), size=60)
    b = rng.dirichlet([1, 1, 1], size=60)
    bu, br = units.binding(f, b), rig.binding(f, b)
    P, U, JP, JU = units.jacobians(th, bu)
    P0, U0, JP0, JU0 = rig.jacobians(th, br)
    assert np.abs(P - P0).max() < 1e-12 and np.abs(U - U0).max() < 1e-12
    assert np.abs(JP - JP0).max() < 1e-10 and np.abs(JU - JU0).max() < 1e-9

    def loss(P, U):
        return float((P ** 2).sum() + U[:, 0].sum()), 2 * P, np.column_stack([np.ones(len(U)), 0 * U[:, 1:]])
    v, g = units.skin_vjp(th, bu, loss)
    v0, g0 = rig.skin_vjp(th, br, loss)
    assert v == pytest.approx(v0, rel=1e-12) and np.abs(g - g0).max() < 1e-9
    assert (units.dominant_bone() == rig.dominant_bone()).all()
    assert units.channels(th)[1].shape == (len(rig.names), 3)


def posed_targets(rig, seed, scale, n):
    """n random skin points and their positions/normals at a random pose
    (``scale`` radians around rest, clipped into the bounds)."""
    rng = np.random.default_rng(seed)
    goal = np.clip(rig.rest_theta + rng.normal(scale=scale, size=rig.n_dofs), rig.lower, rig.upper)
    f = rng.integers(len(rig.faces), size=n)
    b = rng.dirichlet([1, 1, 1], size=n)
    return (f, b) + rig.points(goal, f, b)


def test_a_solve_through_the_unit_rig_matches_the_rig(pair):
    rig, units = pair
    f, b, q, m = posed_targets(rig, seed=4, scale=0.25, n=80)
    a = grasp.solve(rig, f, b, q, -m, method="LM", max_iter=60, weights={"prior": 1e-6})
    c = grasp.solve(units, f, b, q, -m, method="LM", max_iter=60, weights={"prior": 1e-6})
    assert np.abs(a.theta - c.theta).max() < 1e-6
    assert c.contact_distance["max"] < 1e-5


def test_bbone_joint_weights():
    k, blend = joint_weights([-0.1, 0.0, 0.05, 0.5, 0.99, 1.0, 1.3], 10)
    assert k.tolist() == [0, 0, 0, 5, 9, 9, 9]
    assert blend == pytest.approx([0, 0, 0.5, 0, 0.9, 1.0, 1.0])
    with pytest.raises(ContactEditError, match="no weights"):
        normalize_weights(np.array([[0.5, 0.5], [0.0, 0.0]]))


def test_subset_keeps_each_patch_weight():
    rng = np.random.default_rng(2)
    P = rng.normal(size=(1000, 3))
    groups = np.repeat([0, 1, 2], [700, 250, 50])
    keep, factor = subset(P, groups, 200)
    assert 150 <= len(keep) <= 260 and len(np.unique(keep)) == len(keep)
    for g, n in ((0, 700), (1, 250), (2, 50)):
        assert factor[groups[keep] == g].sum() == pytest.approx(n)
    # spread: farthest-point sampling covers the group better than the first 200 rows
    d = np.linalg.norm(P[groups == 0][:, None] - P[keep[groups[keep] == 0]][None], axis=2).min(axis=1)
    d0 = np.linalg.norm(P[groups == 0][:, None] - P[:140][None], axis=2).min(axis=1)
    assert d.max() < d0.max()


def test_lm_stepper_reaches_the_solvers_optimum(pair):
    rig, _ = pair
    f, b, q, m = posed_targets(rig, seed=5, scale=0.2, n=50)
    ref = grasp.solve(rig, f, b, q, -m, method="LM", max_iter=100)
    lm = LMStepper(grasp.GraspObjective(rig, f, b, q, -m), max_iter=100)
    while lm.iterate() == "running":
        pass
    res = lm.result()
    assert res.objective["total"] == pytest.approx(ref.objective["total"], rel=1e-5)
    assert res.status in ("converged", "max_iter") and res.iterations < 100


def test_live_solver_follows_a_moving_target_and_cancel_restores(pair):
    rig, _ = pair
    rng = np.random.default_rng(1)
    f = rng.integers(len(rig.faces), size=600)
    b = rng.dirichlet([1, 1, 1], size=600)
    th0 = np.clip(rig.rest_theta + 0.1, rig.lower, rig.upper)
    live = LiveSolver(rig, th0, iterations=3, max_pairs=150, weights={"prior": 1e-6})
    groups = np.repeat(np.arange(3), 200)
    k = rig.dof_names().index("p2.rot.X")
    errs = []
    for step in range(1, 11):                    # a finger curls 0.03 rad per event
        goal = th0.copy()
        goal[k] += 0.03 * step
        q, m = rig.points(goal, f, b)
        th = live.step(f, b, q, -m, groups=groups)
        errs.append(live.cost(f, b, q)[1])
        assert live.last["pairs"] <= 160
    assert max(errs) < 5e-4                       # within 0.5 mm of every target, every event
    assert th[k] == pytest.approx(th0[k] + 0.3, abs=0.02)
    assert np.array_equal(live.cancel(), th0)
