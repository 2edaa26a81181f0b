# SPDX-License-Identifier: GPL-3.0-or-later
"""Bad input outside the geodesic core is refused with a ContactEditError
that names the argument (and the allowed range): model conversion and
grouping across foreign types, pairing, point clouds, stroke sampling and
the grasp solver.  Nothing here wraps, truncates, overflows or allocates
unbounded memory."""
import copy
import time

import numpy as np
import pytest

from contact_edit_ext.contact_edit import AEPatch, ContactEditError, SurfaceMesh, sample_band
from contact_edit_ext.contact_edit.convert import convert, group
from contact_edit_ext.contact_edit.pairing import ContactPair, gather, pair_by_rays
from contact_edit_ext.contact_edit.pointcloud import PointCloud
from contact_edit_ext.contact_edit.spe import SPEPatch
from contact_edit_ext.solvers import grasp
from contact_edit_ext.solvers.rig import Rig
from rigs import finger_rig, random_points
from surfaces import grid, icosphere


@pytest.fixture(scope="module")
def sphere():
    return SurfaceMesh(*icosphere(3))


@pytest.fixture(scope="module")
def cloud_patch(sphere):
    cloud = PointCloud(sphere.V)
    d = np.linalg.norm(sphere.V - sphere.V[0], axis=1)
    return SPEPatch.from_points(cloud, np.flatnonzero(d < 0.35))


@pytest.fixture(scope="module")
def ae(sphere):
    d = np.linalg.norm(sphere.V - sphere.V[0], axis=1)
    return AEPatch.from_points(sphere, *sphere.vertex_points(np.flatnonzero(d < 0.35)))


# ------------------------------------------------------------ models
@pytest.mark.parametrize("model", ["AE", "Boundary"])
def test_cloud_patch_to_a_mesh_model_is_a_clear_error(cloud_patch, model):
    with pytest.raises(ContactEditError, match=rf"SPE patch on a point cloud cannot become an? {model} "
                                               r"patch.*triangle mesh.*SPE"):
        convert(cloud_patch, model)
    assert convert(cloud_patch, "SPE").count == cloud_patch.count        # SPE -> SPE still works


@pytest.mark.parametrize("call, match", [
    (lambda ae: convert(ae, "ae"), "Unknown contact model 'ae'"),
    (lambda ae: convert(ae, None), "Unknown contact model None"),
    (lambda ae: convert("patch", "AE"), "patch must be an AE, SPE or Boundary patch, got str"),
    (lambda ae: convert(ae.mesh, "SPE"), "got SurfaceMesh"),
    (lambda ae: convert(ae, "SPE", step=2), "unknown option 'step'.*origin"),
    (lambda ae: convert(ae, "AE", name="x"), "unknown option 'name'"),
    (lambda ae: group(ae), "patches must be a list of patches, got AE patch"),
    (lambda ae: group([ae, "x"]), r"patches\[1\] must be an AE, SPE or Boundary patch, got str"),
    (lambda ae: group([ae, convert(ae, "SPE")]), "one model, got AE, SPE"),
    (lambda ae: group([ae, ae.copy()], weight=2), "no option 'weight'"),
])
def test_models_meet_foreign_types(ae, call, match):
    with pytest.raises(ContactEditError, match=match):
        call(ae)


def test_group_refuses_patches_on_different_surfaces(ae):
    other = SurfaceMesh(*icosphere(2))
    p = AEPatch.from_points(other, *other.vertex_points(np.arange(3)))
    with pytest.raises(ContactEditError, match="same surface"):
        group([ae, p])


# ------------------------------------------------------------ point clouds
@pytest.mark.parametrize("idx, match", [([-1], "in 0..641, got -1"), ([0.7], "integer indices"),
                                        ([True, False], "integer indices"), ([642], "got 642"),
                                        (["a"], "integer indices")])
def test_cloud_indices_never_wrap_or_truncate(sphere, idx, match):
    cloud = PointCloud(sphere.V)
    with pytest.raises(ContactEditError, match="point indices.*" + match):
        cloud.check_points(idx)
    assert cloud.check_points([0.0, 3.0]).tolist() == [0, 3]              # integral floats are fine


@pytest.mark.parametrize("P, match", [("abc", "got str"), ([[0, 0]] * 9, r"got shape \(9, 2\)"),
                                      (object(), "got object")])
def test_cloud_constructor_names_the_shape(P, match):
    with pytest.raises(ContactEditError, match=match):
        PointCloud(P)


def test_cloud_local_validates_center_and_radius(sphere):
    cloud = PointCloud(sphere.V)
    with pytest.raises(ContactEditError, match="center must be indices of cloud points in 0..641, got -3"):
        cloud.local(-3, 0.3)
    with pytest.raises(ContactEditError, match=r"radius must be a number in \(0, inf\)"):
        cloud.local(0, -1.0)


# ------------------------------------------------------------ pairing
@pytest.mark.parametrize("kw, match", [
    (dict(cutoff=-1), r"cutoff must be a number in \(0, inf\), got -1"),
    (dict(cutoff="far"), "cutoff must be a number"),
    (dict(xyz=np.zeros((4, 2))), r"xyz must have shape \(n, 3\)"),
    (dict(normals=np.zeros((4, 3))), r"normals\[0\] has zero length"),
    (dict(normals=np.full((4, 3), np.nan)), "normals contains NaN"),
    (dict(target="mesh"), "target must be a SurfaceMesh, got str"),
])
def test_pair_by_rays_arguments(sphere, kw, match):
    a = dict(xyz=sphere.V[:4] * 1.1, normals=-sphere.V[:4], target=sphere, cutoff=0.5)
    a.update(kw)
    with pytest.raises(ContactEditError, match=match):
        pair_by_rays(**a)


def test_contact_pair_indices_and_dicts(ae):
    n = ae.count
    with pytest.raises(ContactEditError, match=f"hand pairing must be indices of hand points in 0..{n - 1}, got -1"):
        ContactPair("p", ae, ae, ([-1], [0]))
    with pytest.raises(ContactEditError, match="object pairing must be integer indices"):
        ContactPair("p", ae, ae, ([0], [0.7]))
    with pytest.raises(ContactEditError, match="different lengths"):
        ContactPair("p", ae, ae, ([0, 1], [0]))
    with pytest.raises(ContactEditError, match="the obj side must be a patch, got SurfaceMesh"):
        ContactPair("p", ae, ae.mesh, ([0], [0]))
    with pytest.raises(ContactEditError, match=r"weight must be a number in \[0, inf\)"):
        ContactPair("p", ae, ae, ([0], [0]), weight=float("nan"))
    good = ContactPair("p", ae, ae, ([0, 1], [1, 0]))
    d = good.to_dict()
    assert ContactPair.from_dict(d, ae.mesh, ae.mesh).pairing[1].tolist() == [1, 0]
    broken = copy.deepcopy(d)
    del broken["pairing"]
    with pytest.raises(ContactEditError, match="damaged: no 'pairing'"):
        ContactPair.from_dict(broken, ae.mesh, ae.mesh)
    with pytest.raises(ContactEditError, match="must be a dict, got list"):
        ContactPair.from_dict([], ae.mesh, ae.mesh)
    with pytest.raises(ContactEditError, match="takes ContactPairs, got tuple"):
        gather([(0, 1)], ae.mesh)


# ------------------------------------------------------------ sampling
def test_paint_at_the_smallest_spacing_is_refused_before_allocating():
    V, F = grid(60, size=2.0)
    S = np.array([[-0.8, 0.0, 0.0], [0.8, 0.0, 0.0]])
    t = time.perf_counter()
    for spacing in (1e-6, 1e-9):
        with pytest.raises(ContactEditError, match=r"more than \d+, the limit for this area\).*increase the "
                                                   r"spacing to at least about"):
            sample_band(V, F, S, 0.2, spacing)
    assert time.perf_counter() - t < 1.0
    # the limit follows the mesh (64 points per h^2) and the brush (per (radius / 4)^2, when finer)
    h = SurfaceMesh(V, F).mean_edge_length
    assert len(sample_band(V, F, S, 0.2, h / 4)) > 1000                 # 16 per h^2
    with pytest.raises(ContactEditError, match="limit for this area"):
        sample_band(V, F, S, 0.2, h / 10)                                # 100 per h^2
    assert len(sample_band(V, F, S, 0.02, 0.02 / 20)) > 1000             # a fine dab on a coarse mesh
    with pytest.raises(ContactEditError, match="limit for this area"):
        sample_band(V, F, S, 0.02, 0.02 / 40)


def test_a_long_thin_stroke_is_refused_before_densifying():
    V, F = grid(20, size=2.0)
    S = np.array([[-0.8, 0.0, 0.0], [0.8, 0.0, 0.0], [-0.8, 0.0, 0.0]] * 50)
    with pytest.raises(ContactEditError, match="times the brush step.*larger radius"):
        sample_band(V, F, S, 1e-7, 1.0)


@pytest.mark.parametrize("kw, match", [(dict(max_points=0.5), r"max_points must be an integer in \[2, inf\)"),
                                       (dict(max_points=True), "max_points must be an integer"),
                                       (dict(seed=-1), "seed must be an integer")])
def test_sample_band_options(kw, match):
    V, F = grid(20)
    with pytest.raises(ContactEditError, match=match):
        sample_band(V, F, [[0, 0, 0], [0.2, 0, 0]], 0.1, 0.02, **kw)


# ------------------------------------------------------------ the grasp solver
@pytest.fixture(scope="module")
def setup():
    rig = finger_rig()
    f, b = random_points(rig, 30)
    q, n = rig.points(np.zeros(rig.n_dofs), f, b)
    return rig, f, b, q, -n


@pytest.mark.parametrize("kw, match", [
    (dict(locked=[-1]), r"locked must be indices of DOFs in 0..\d+, got -1"),
    (dict(locked=[0.7]), "locked must be integer indices of DOFs"),
    (dict(locked=[100]), "got 100"),
    (dict(locked=np.zeros(3, bool)), "one entry per DOF"),
    (dict(max_iter=-5), r"max_iter must be an integer in \[1, 1e\+07\], got -5"),
    (dict(max_iter=2.5), "max_iter must be an integer"),
    (dict(gradient="central"), "gradient must be one of 'analytic', 'forward', got 'central'"),
    (dict(method="SLSQP"), "Unknown solver 'SLSQP'; choose one of LD_SLSQP"),
    (dict(length_unit=0), r"length_unit must be a number in \(0, inf\), got 0"),
    (dict(fd_step=float("nan")), "fd_step must be a number"),
    (dict(xtol_rel=-1), "xtol_rel must be a number in"),
    (dict(weights=[1, 2]), "weights must be a dict"),
    (dict(weights={"distance": "x"}), "distance weights must be numbers"),
    (dict(weights={"prior": -1}), "finite and non-negative"),
    (dict(theta0=np.full(1, 0.0)), "Pose vector has 1 values"),
    (dict(prior="rest"), "Pose vector"),
    (dict(callback=3), "callback must be callable"),
])
def test_solver_options_are_validated(setup, kw, match):
    rig, f, b, q, n = setup
    with pytest.raises(ContactEditError, match=match):
        grasp.solve(rig, f, b, q, n, **kw)


@pytest.mark.parametrize("method", ["LD_SLSQP", "LM"])
def test_inverted_bounds_name_the_dof(setup, method):
    rig, f, b, q, n = setup
    bad = copy.copy(rig)
    bad.lower, bad.upper = rig.lower.copy(), rig.upper.copy()
    k = 3
    bad.lower[k], bad.upper[k] = 0.5, -0.5
    name = rig.dof_names()[k]
    with pytest.raises(ContactEditError, match=f"DOF '{name}'.*lower <= upper"):
        grasp.solve(bad, f, b, q, n, method=method, max_iter=5)
    bad.lower[k] = np.nan
    with pytest.raises(ContactEditError, match=f"DOF '{name}'"):
        grasp.solve(bad, f, b, q, n, method=method, max_iter=5)
    with pytest.raises(ContactEditError, match=f"DOF '{name}' has inverted or NaN bounds"):
        Rig(rig.names, rig.parent, rig.rest, rig.order, rig.loc0, rig.rot0, rig.scale0, rig.dofs,
            bad.lower, bad.upper, rig.rest_theta, rig.arm_world, rig.X, rig.N, rig.W, faces=rig.faces)


@pytest.mark.parametrize("what, value, match", [
    ("q", 1e200, r"target_xyz\[0\] is 1e\+200 away from the hand"),
    ("q", np.nan, "object points contain NaN"),
    ("n", np.inf, "object normals contain NaN or infinite"),
    ("b", np.nan, "barycentric coordinates contain NaN"),
    ("b", 2.0, "hand_bary must be barycentric"),
    ("f", 0.7, "hand_faces must be integer indices"),
    ("f", -1, "hand_faces must be indices of hand faces"),
])
def test_non_finite_and_absurd_inputs(setup, what, value, match):
    rig, f, b, q, n = setup
    a = {"f": f.astype(float), "b": b.copy(), "q": q.copy(), "n": n.copy()}
    if what == "b":
        a["b"][0, 0] = value
    elif what == "f":
        a["f"][0] = value
    else:
        a[what][0] = value
    with pytest.raises(ContactEditError, match=match):
        grasp.solve(rig, a["f"], a["b"], a["q"], a["n"], max_iter=5)


def test_solve_request_validates_on_construction(setup):
    rig, f, b, q, n = setup
    with pytest.raises(ContactEditError, match="max_iter must be an integer"):
        grasp.SolveRequest(rig, f, b, q, n, max_iter=0)
    with pytest.raises(ContactEditError, match="locked must be indices of DOFs"):
        grasp.SolveRequest(rig, f, b, q, n, locked=[-2])
    r = grasp.SolveRequest(rig, f, b, q, n, locked=[0, 1], max_iter=20).solve()
    assert np.isfinite(r.objective["total"]) and r.theta[0] == 0.0 and r.theta[1] == 0.0
