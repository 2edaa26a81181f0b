# SPDX-License-Identifier: GPL-3.0-or-later
"""The grasp solver's intersection term (ours, off by default): the skin
kept out of an obstacle (a ``solvers.solid.Solid``) by lambda_i sum_v
max(0, depth_v)^2 / u^2, on the numpy-only finger (no bpy)."""
import numpy as np
import pytest

from contact_edit_ext.contact_edit import ContactEditError
from contact_edit_ext.solvers import grasp
from contact_edit_ext.solvers.solid import Solid
from rigs import finger_rig

SINK = 0.004         # the slab's top is this far above the finger's underside at rest (m)


@pytest.fixture(scope="module")
def setup():
    """The finger at rest, its underside 4 mm inside a slab, and contact
    targets on its underside where it lies, 1 mm further along (so Eq. 5.1
    alone keeps the finger sunk in)."""
    import trimesh
    rig = finger_rig()
    V = rig.skin(rig.rest_theta)[0]
    bottom = V[:, 2].min()
    slab = trimesh.creation.box(extents=(0.2, 0.3, 0.05))
    slab.apply_translation((0.0, 0.05, bottom + SINK - 0.025))
    solid = Solid(slab.vertices, slab.faces)
    # pads: the faces of the underside near the tip
    C = V[rig.faces].mean(axis=1)
    pads = np.flatnonzero((C[:, 2] < bottom + 0.002) & (C[:, 1] > 0.05))
    bary = np.full((len(pads), 3), 1 / 3)
    q, n = rig.points(rig.rest_theta, pads, bary)
    return rig, solid, pads, bary, q + (0.0, 0.001, 0.0), n          # 1 mm along the finger: a solve to do


def _depth(rig, solid, theta):
    return float(np.maximum(solid.depth(rig.skin(theta)[0])[0], 0.0).max())


def test_the_gradient_and_the_residual_jacobian_match_central_differences(setup):
    rig, solid, f, b, q, n = setup
    obj = grasp.GraspObjective(rig, f, b, q, -n, weights={"intersection": 30.0}, obstacle=solid)
    x = rig.rest_theta + np.random.default_rng(1).normal(0.0, 0.02, rig.n_dofs)
    fx, g = obj.value_grad(x)
    assert obj.terms(obj.full(x))["intersection"] > 1.0                # the finger is in the slab
    eps = 1e-7
    E = np.eye(len(x)) * eps
    gd = np.array([(obj.value_grad(x + e, False)[0] - obj.value_grad(x - e, False)[0]) / (2 * eps) for e in E])
    assert np.abs(g - gd).max() <= 1e-4 * np.abs(gd).max()
    r, J = obj.residual_jacobian(x)
    Jd = np.column_stack([(obj.residuals(x + e) - obj.residuals(x - e)) / (2 * eps) for e in E])
    assert r.shape == (J.shape[0],) and np.abs(J - Jd).max() <= 1e-4 * np.abs(Jd).max()
    assert obj.value_grad(x, False)[0] == pytest.approx(float(r @ r), rel=1e-9)


@pytest.mark.parametrize("method", ["LD_SLSQP", "LM"])
def test_the_solve_keeps_the_finger_out_of_the_slab(setup, method):
    rig, solid, f, b, q, n = setup
    plain = grasp.solve(rig, f, b, q, -n, method=method)
    assert _depth(rig, solid, plain.theta) > 0.9 * SINK and plain.max_depth is None      # Eq. 5.1 alone
    out = grasp.solve(rig, f, b, q, -n, method=method, weights={"intersection": 30.0}, obstacle=solid)
    assert out.max_depth == pytest.approx(_depth(rig, solid, out.theta), abs=1e-12)
    assert out.max_depth < 0.25 * SINK                                  # out of the slab (within 1 mm)
    assert out.contact_distance["mean"] < SINK                          # still on its targets
    assert "intersection" in out.objective and out.summary()["max_depth"] == out.max_depth


def test_a_zero_weight_is_eq_5_1_exactly_and_bad_input_is_a_clear_error(setup):
    rig, solid, f, b, q, n = setup
    a = grasp.solve(rig, f, b, q, -n)
    c = grasp.solve(rig, f, b, q, -n, obstacle=solid)                   # no weight: ignored
    assert np.array_equal(a.theta, c.theta) and "intersection" not in c.objective
    with pytest.raises(ContactEditError, match="needs the object"):
        grasp.solve(rig, f, b, q, -n, weights={"intersection": 1.0})
    with pytest.raises(ContactEditError, match="intersection weights must be finite"):
        grasp.solve(rig, f, b, q, -n, weights={"intersection": -1.0}, obstacle=solid)
