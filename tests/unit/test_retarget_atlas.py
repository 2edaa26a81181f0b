# SPDX-License-Identifier: GPL-3.0-or-later
"""The retargeting atlas (thesis Eq. 6.1-6.2): identity, the geodesic Voronoi
partition against libigl's exact geodesics (MMP), lambda_s / lambda_a, drops
and their counts, a different target finger, persistence, bad input."""
import json
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from corpus.geometry import _capsule, _marching  # noqa: E402

from contact_edit_ext.contact_edit.embedding import axis_through
from contact_edit_ext.contact_edit.errors import ContactEditError
from contact_edit_ext.contact_edit.local import LocalSurface, _insert
from contact_edit_ext.contact_edit.mesh import SurfaceMesh
from contact_edit_ext.solvers.retarget.atlas import Atlas, Chart


def finger(radius=0.008, length=0.04, cell=0.0015):
    """A closed capsule along z (marching cubes: irregular triangles like a
    voxel-remeshed hand), metres."""
    a, b = np.array([0, 0, -length / 2]), np.array([0, 0, length / 2])
    m = radius + 2 * cell
    V, F = _marching(lambda P: _capsule(P, a, b, radius), (-m, -m, -length / 2 - m), (m, m, length / 2 + m), cell)
    return SurfaceMesh(V, F)


def surface_point(mesh, xyz):
    f, b = mesh.closest_points(np.asarray(xyz, float)[None])
    return int(f[0]), b[0]


def side_axis(mesh, radius, length, angle, bend=0.0):
    """Axis along the finger at azimuth ``angle`` (through a bent midpoint)."""
    z = 0.45 * length
    pts = [(radius * np.cos(angle), radius * np.sin(angle), -z),
           (radius * np.cos(angle + bend), radius * np.sin(angle + bend), 0.0),
           (radius * np.cos(angle), radius * np.sin(angle), z)]
    return axis_through(mesh, [surface_point(mesh, p) for p in pts])


def random_points(mesh, n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.integers(0, mesh.n_faces, n), rng.dirichlet([1, 1, 1], n)


def refined(mesh, points):
    """(V, F, vertex ids): ``mesh`` with the surface points inserted as
    vertices (planar splits: the same intrinsic geometry), for igl's MMP."""
    loc = LocalSurface(mesh, np.arange(mesh.n_vertices), np.inf)
    V, F, orig, nv, ids = [loc.V.copy()], loc.F.copy(), loc.faces.copy(), [len(loc.V)], []
    for f, b in points:
        F, orig, vid = _insert(mesh, V, nv, F, orig, int(f), np.asarray(b, float))
        ids.append(vid)
    return np.vstack(V), np.ascontiguousarray(F, np.int64), np.array(ids, np.int64)


def exact(V, F, sources, targets):
    import igl
    e = np.zeros(0, np.int64)
    return igl.exact_geodesic(V, F, np.asarray(sources, np.int64), e, np.asarray(targets, np.int64), e)


R, L = 0.008, 0.04


@pytest.fixture(scope="module")
def mesh():
    return finger(R, L)


@pytest.fixture(scope="module")
def axes(mesh):
    return [side_axis(mesh, R, L, -np.pi / 2, bend=0.3), side_axis(mesh, R, L, np.pi / 2)]


@pytest.fixture(scope="module")
def identity(mesh, axes):
    return Atlas(mesh, mesh, [Chart(axes[0], axes[0], name="pad"), Chart(axes[1], axes[1], name="back")])


def test_identity_atlas_maps_points_onto_themselves(mesh, identity):
    f, b = random_points(mesh, 400)
    tr = identity.transfer(f, b)
    h = mesh.mean_edge_length
    assert tr.kept.mean() > 0.99, tr.counts
    err = np.linalg.norm(mesh.positions(tr.faces[tr.kept], tr.bary[tr.kept]) - mesh.positions(f, b)[tr.kept], axis=1)
    assert err.max() < 1e-6 * h
    assert tr.counts["kept"] == tr.kept.sum() and tr.counts["total"] == 400
    assert set(tr.reason[~tr.kept]) <= {"radius", "missed", "boundary"}
    # both charts are used, each on its own side of the finger
    P = mesh.positions(f, b)
    a = tr.assignment
    assert (P[a.chart == 0, 1] < 0.004).all() and (P[a.chart == 1, 1] > -0.004).all()


def test_assignment_is_the_exact_geodesic_voronoi(mesh, identity):
    """Every point's r is the exact (MMP) distance to the nearest landmark of
    all charts, and its chart is the chart of that landmark (except where the
    two charts' distances tie within 0.01 h)."""
    h = mesh.mean_edge_length
    rng = np.random.default_rng(3)
    verts = rng.choice(mesh.n_vertices, 300, replace=False)
    f, b = mesh.vertex_points(verts)
    a = identity.assign(f, b)
    lms = [identity.landmarks(c)[0] for c in range(2)]
    V, F, ids = refined(mesh, [(ff, bb) for lf, lb in lms for ff, bb in zip(lf, lb)])
    n0 = len(lms[0][0])
    D = np.stack([exact(V, F, ids[:n0], verts), exact(V, F, ids[n0:], verts)])   # per chart
    dmin = D.min(axis=0)
    assert np.isfinite(a.r).all() and (a.error < 1e-6).all()
    assert (a.r >= dmin - 1e-3 * h).all()              # a geodesic is never shorter than the shortest
    assert (a.r - dmin).max() < 0.05 * h               # ... and the nearest landmark's is found
    clear = np.abs(D[0] - D[1]) > 0.01 * h
    assert clear.mean() > 0.9
    np.testing.assert_array_equal(a.chart[clear], np.argmin(D, axis=0)[clear])
    assert np.array_equal(a.distance, a.r)


def test_radial_scale_scales_the_geodesic_distance(mesh, axes):
    """lambda_s = 1.3: the exact geodesic distance from the target landmark to
    the transferred point is 1.3 r."""
    atlas = Atlas(mesh, mesh, [Chart(axes[0], axes[0], radial_scale=1.3, name="pad"),
                               Chart(axes[1], axes[1], radial_scale=1.3, name="back")])
    h = mesh.mean_edge_length
    f, b = random_points(mesh, 80, seed=5)
    tr = atlas.transfer(f, b)
    a = tr.assignment
    k = np.flatnonzero(tr.kept & (a.r > 3 * h) & (a.r < 0.008))
    assert len(k) >= 20
    tgt = [atlas.landmarks(c)[1] for c in range(2)]
    lm = [(tgt[a.chart[i]][0][a.point[i]], tgt[a.chart[i]][1][a.point[i]]) for i in k]
    pts = [(tr.faces[i], tr.bary[i]) for i in k]
    V, F, ids = refined(mesh, lm + pts)
    d = np.array([exact(V, F, [ids[j]], [ids[len(k) + j]])[0] for j in range(len(k))])
    np.testing.assert_allclose(d, 1.3 * a.r[k], rtol=0.01, atol=0.05 * h)
    # lambda_s = 1 on the same mesh: the identity (distances unchanged)
    assert np.abs(d / a.r[k] - 1).min() > 0.25


def test_axis_scale_moves_the_landmarks_along_the_axis(mesh, axes):
    ax = axes[1]                                    # straight
    atlas = Atlas(mesh, mesh, [Chart(ax, ax, axis_scale=0.6)])
    h = mesh.mean_edge_length
    (sf, sb), (tf, tb) = atlas.landmarks(0)
    st = ax.walk(axis_scale=0.6)                    # the same axis walked with lambda_a
    np.testing.assert_allclose(mesh.positions(tf, tb), mesh.positions(st.faces, st.bary), atol=1e-6 * h)
    # landmark k moved toward the start: its arc length is 0.6 of the source's
    z0 = mesh.positions(sf[:1], sb[:1])[0, 2]
    zs, zt = mesh.positions(sf, sb)[:, 2] - z0, mesh.positions(tf, tb)[:, 2] - z0
    np.testing.assert_allclose(zt[1:], 0.6 * zs[1:], rtol=0.02, atol=0.1 * h)
    # contacts follow their landmark: a point near the far end moves toward the start
    far = surface_point(mesh, (0, R, 0.4 * L))
    tr = atlas.transfer([far[0]], far[1][None])
    assert tr.kept[0]
    p = mesh.positions(tr.faces, tr.bary)[0]
    assert abs(p[2] - (z0 + 0.6 * (0.4 * L - z0))) < 3 * h and p[1] > 0.5 * R


def test_empty_chart_and_radius_drops_are_counted(mesh, axes):
    f, b = random_points(mesh, 300, seed=7)
    full = Atlas(mesh, mesh, [Chart(axes[0], axes[0], name="pad"), Chart(axes[1], None, name="back")],
                 radius=0.006)
    tr = full.transfer(f, b)
    a = tr.assignment
    c = tr.counts
    back = a.chart == 1
    assert back.sum() > 50
    assert (tr.reason[back & (a.r <= 0.006)] == "empty chart").all()
    assert c["empty chart"] == (back & (a.r <= 0.006)).sum() == c["per_chart"]["back"]["empty chart"]
    far = ~(a.r <= 0.006)                            # NaN r: too far to shoot
    assert (tr.reason[far] == "radius").all() and c["radius"] == far.sum() > 10
    assert c["kept"] + sum(c[k] for k in ("radius", "empty chart", "boundary", "missed")) == 300
    assert c["per_chart"]["pad"]["kept"] == c["kept"] == ((a.chart == 0) & (a.r <= 0.006)).sum() - c["missed"]
    assert (tr.faces[~tr.kept] == -1).all() and np.isnan(tr.bary[~tr.kept]).all()
    # a per-chart radius overrides the atlas's
    tight = Atlas(mesh, mesh, [Chart(axes[0], axes[0], name="pad", radius=0.002), Chart(axes[1], axes[1])],
                  radius=0.006)
    t2 = tight.transfer(f, b)
    a2 = t2.assignment
    assert (t2.reason[(a2.chart == 0) & (a2.r > 0.002)] == "radius").all()
    assert t2.kept[(a2.chart == 1) & (a2.r < 0.005)].all()


def test_transfer_onto_a_longer_thicker_finger_keeps_charts_and_proportions(mesh, axes):
    R2, L2 = 0.0105, 0.06
    target = finger(R2, L2, cell=0.0018)
    taxes = [side_axis(target, R2, L2, -np.pi / 2, bend=0.3), side_axis(target, R2, L2, np.pi / 2)]
    atlas = Atlas(mesh, target, [Chart(axes[0], taxes[0], radial_scale=R2 / R, name="pad"),
                                 Chart(axes[1], taxes[1], radial_scale=R2 / R, name="back")], scales="explicit")
    f, b = random_points(mesh, 300, seed=11)
    P = mesh.positions(f, b)
    on_side = np.abs(P[:, 2]) < 0.4 * L                 # the cylinder: the ends have no length to scale
    tr = atlas.transfer(f, b)
    k = tr.kept & on_side
    assert k.sum() > 120
    Q = target.positions(tr.faces[k], tr.bary[k])
    # the chart's side is kept (pad: -y, back: +y) and the position along the finger scales with the length
    a = tr.assignment
    side = np.sign(P[k, 1])
    assert (np.sign(Q[:, 1]) == side).all()
    np.testing.assert_allclose(Q[:, 2] / L2, P[k, 2] / L, atol=0.02)                 # measured 0.010
    # the azimuth around the finger is kept (girth handled by lambda_s = R2 / R)
    az_s, az_t = np.arctan2(P[k, 1], P[k, 0]), np.arctan2(Q[:, 1], Q[:, 0])
    dz = np.abs((az_t - az_s + np.pi) % (2 * np.pi) - np.pi)
    assert np.median(dz) < 0.005 and dz.max() < 0.03                               # measured 4e-4, 0.003
    # the nearest target landmark belongs to the same chart
    lm = [target.positions(*atlas.landmarks(c)[1]) for c in range(2)]
    near = np.argmin(np.stack([np.linalg.norm(Q[:, None] - l[None], axis=2).min(axis=1) for l in lm]), axis=0)
    assert (near == a.chart[k]).mean() > 0.97


R2, L2 = 0.0105, 0.06


@pytest.fixture(scope="module")
def big():
    """A longer, thicker finger and its two side axes."""
    target = finger(R2, L2, cell=0.0018)
    return target, [side_axis(target, R2, L2, -np.pi / 2, bend=0.3), side_axis(target, R2, L2, np.pi / 2)]


def test_auto_scales_from_the_axes_lengths_and_the_girths(mesh, axes, big):
    from contact_edit_ext.solvers.retarget.annotate import auto_scales, axis_girth, section_perimeter
    target, taxes = big
    # the girth: the perimeter of the cross-section, ~2 pi R on the cylinder (marching cubes: a polygon inside)
    assert axis_girth(axes[0]) == pytest.approx(2 * np.pi * R, rel=0.03)             # measured +0.2 %
    assert axis_girth(taxes[0]) == pytest.approx(2 * np.pi * R2, rel=0.03)
    f, b = surface_point(mesh, (R, 0.0, 0.0))
    assert np.isnan(section_perimeter(mesh, f, (0, 0, 0.01), (0, 0, 1)))            # the plane misses the face
    up = auto_scales(axes[0], taxes[0])                 # onto the bigger finger: isometric
    assert up.radial == 1.0
    assert up.axial == pytest.approx(up.source_length / up.target_length) and up.axial < 0.75
    assert up.source_length == pytest.approx(0.9 * L, rel=0.05)
    assert up.target_length == pytest.approx(0.9 * L2, rel=0.05)
    down = auto_scales(taxes[0], axes[0])               # onto the smaller finger: shrunk with it
    assert down.axial == 1.0 and down.radial == pytest.approx(R / R2, rel=0.03)
    same = auto_scales(axes[1], axes[1])
    assert same.radial == 1.0 and same.axial == 1.0


def test_auto_transfer_is_isometric_onto_a_bigger_finger(mesh, axes, big):
    target, taxes = big
    charts = [Chart(axes[0], taxes[0], name="pad"), Chart(axes[1], taxes[1], name="back")]
    auto = Atlas(mesh, target, charts, scales="auto")
    assert auto.scales == "auto" and auto.to_dict()["scales"] == "auto"
    np.testing.assert_allclose(auto.lambdas[:, 0], 1.0)
    np.testing.assert_allclose(auto.lambdas[:, 1], [a.axial for a in auto.auto])
    f, b = random_points(mesh, 300, seed=11)
    P = mesh.positions(f, b)
    tr = auto.transfer(f, b)
    k = tr.kept & (np.abs(P[:, 2]) < 0.4 * L)
    assert k.sum() > 120
    assert tr.counts["per_chart"]["pad"]["axis_scale"] == pytest.approx(auto.lambdas[0, 1])
    Q = target.positions(tr.faces[k], tr.bary[k])
    # the distance from the axis start along the finger is kept (not its fraction) ...
    np.testing.assert_allclose(Q[:, 2] + 0.45 * L2, P[k, 2] + 0.45 * L, atol=0.0006)   # measured 0.25 mm
    # ... and the arc length around it (R az), not the azimuth
    az_s, az_t = np.arctan2(P[k, 1], P[k, 0]), np.arctan2(Q[:, 1], Q[:, 0])
    side = np.where(P[k, 1] < 0, -np.pi / 2, np.pi / 2)
    arc_s, arc_t = R * ((az_s - side + np.pi) % (2 * np.pi) - np.pi), R2 * ((az_t - side + np.pi) % (2 * np.pi) - np.pi)
    assert np.median(np.abs(arc_t - arc_s)) < 1e-4                                  # measured 5e-6
    # explicit factors multiply the automatic scales
    half = Atlas(mesh, target, [Chart(axes[0], taxes[0], 1.0, 0.5, name="pad")], scales="auto")
    assert half.lambdas[0, 1] == pytest.approx(0.5 * auto.lambdas[0, 1])
    with pytest.raises(ContactEditError, match="scales"):
        Atlas(mesh, target, charts, scales="guess")


def test_tip_anchored_transfer_keeps_the_distance_from_the_fingertip(mesh, axes, big):
    """anchor='tip' onto the longer finger: each contact keeps its arc
    length to the END of the axis (the fingertip), not its fraction
    (lambda_a = 1, base) nor its distance from the start (automatic
    scales); the automatic axial scale is not applied to it, lambda_a
    scales the distances from the tip; onto a shorter axis the whole axis is
    used (= base anchored); saved and rebuilt with its anchor."""
    target, taxes = big
    tip = Atlas(mesh, target, [Chart(axes[0], taxes[0], name="pad", anchor="tip"),
                               Chart(axes[1], taxes[1], name="back", anchor="tip")])
    f, b = random_points(mesh, 300, seed=11)
    P = mesh.positions(f, b)
    tr = tip.transfer(f, b)
    k = tr.kept & (np.abs(P[:, 2]) < 0.4 * L)
    assert k.sum() > 120 and tr.counts["per_chart"]["pad"]["anchor"] == "tip"
    Q = target.positions(tr.faces[k], tr.bary[k])
    back = P[k, 1] > 0                 # the straight axis's side (the pad axis bends at its middle, where the
    err = np.abs((Q[:, 2] - 0.45 * L2) - (P[k, 2] - 0.45 * L))      # target's does not at the same distance)
    assert err[back].max() < 0.0006 and np.median(err[~back]) < 0.0006
    base = Atlas(mesh, target, [Chart(axes[0], taxes[0], name="pad"), Chart(axes[1], taxes[1], name="back")])
    Qb = target.positions(*(x[k] for x in (lambda t: (t.faces, t.bary))(base.transfer(f, b))))
    assert np.abs((Qb[:, 2] - 0.45 * L2) - (P[k, 2] - 0.45 * L)).max() > 0.004     # fractions: not kept
    # automatic scales leave a tip chart's axial scale alone (its radial one still applies)
    auto = Atlas(mesh, target, [Chart(axes[0], taxes[0], name="pad", anchor="tip")], scales="auto")
    assert auto.lambdas[0, 1] == 1.0 and auto.auto[0].axial < 0.75
    # lambda_a scales the distances from the tip: the last landmark stays at the tip, the first moves
    half = Atlas(mesh, target, [Chart(axes[1], taxes[1], axis_scale=0.5, name="back", anchor="tip")])
    (_, _), (tf, tb) = half.landmarks(0)
    z = target.positions(tf, tb)[:, 2]
    (_, _), (tf1, tb1) = Atlas(mesh, target, [Chart(axes[1], taxes[1], name="back", anchor="tip")]).landmarks(0)
    z1 = target.positions(tf1, tb1)[:, 2]
    assert abs(z[-1] - z1[-1]) < 1e-6 and (z1[-1] - z[0]) == pytest.approx(0.5 * (z1[-1] - z1[0]), rel=0.02)
    # onto a shorter axis: the whole target axis, as the base anchor does
    down = Atlas(target, mesh, [Chart(taxes[1], axes[1], name="back", anchor="tip")])
    down_b = Atlas(target, mesh, [Chart(taxes[1], axes[1], name="back")])
    np.testing.assert_allclose(down.landmarks(0)[1][1], down_b.landmarks(0)[1][1], atol=1e-9)
    again = Atlas.from_dict(json.loads(json.dumps(tip.to_dict())), mesh, target)
    assert [c.anchor for c in again.charts] == ["tip", "tip"]
    old = tip.to_dict()
    for c in old["charts"]:
        del c["anchor"]                                # a file saved before anchors: base
    assert [c.anchor for c in Atlas.from_dict(old, mesh, target).charts] == ["base", "base"]
    with pytest.raises(ContactEditError, match="anchor"):
        Atlas(mesh, target, [Chart(axes[0], taxes[0], name="pad", anchor="middle")])


def test_repeated_rows_are_computed_once(mesh, identity):
    f, b = random_points(mesh, 60, seed=13)
    F3, B3 = np.concatenate([f, f[::-1], f]), np.concatenate([b, b[::-1], b])
    tr = identity.transfer(F3, B3)
    assert tr.counts["unique"] == 60 and tr.counts["total"] == 180
    one = identity.transfer(f, b)
    np.testing.assert_array_equal(tr.faces[:60], one.faces)
    np.testing.assert_array_equal(tr.faces[60:120], one.faces[::-1])
    np.testing.assert_array_equal(tr.bary[120:][one.kept], one.bary[one.kept])


def test_to_dict_round_trip(mesh, axes):
    atlas = Atlas(mesh, mesh, [Chart(axes[0], axes[0], 1.2, 0.9, "pad"), Chart(axes[1], None, name="back")],
                  radius=0.015)
    d = json.loads(json.dumps(atlas.to_dict()))
    back = Atlas.from_dict(d, mesh, mesh)
    assert back.scales == atlas.scales
    d.pop("scales")                                    # saved before automatic scales: explicit
    assert Atlas.from_dict(d, mesh, mesh).scales == "explicit"
    assert [c.name for c in back.charts] == ["pad", "back"] and back.charts[1].target_axis is None
    assert back.radius == 0.015 and back.charts[0].radial_scale == 1.2 and back.charts[0].axis_scale == 0.9
    f, b = random_points(mesh, 50, seed=17)
    t1, t2 = atlas.transfer(f, b), back.transfer(f, b)
    np.testing.assert_array_equal(t1.reason, t2.reason)
    np.testing.assert_allclose(mesh.positions(t1.faces[t1.kept], t1.bary[t1.kept]),
                               mesh.positions(t2.faces[t2.kept], t2.bary[t2.kept]), atol=1e-9)
    other = finger(R, 1.5 * L, cell=0.002)
    with pytest.raises(ContactEditError, match="another target mesh"):
        Atlas.from_dict(d, mesh, other)
    with pytest.raises(ContactEditError, match="schema"):
        Atlas.from_dict({**d, "schema": 99}, mesh, mesh)
    with pytest.raises(ContactEditError, match="damaged"):
        Atlas.from_dict({**d, "charts": [{"name": "x"}]}, mesh, mesh)


def test_bad_input_is_refused_with_clear_messages(mesh, axes):
    other = finger(R, 1.5 * L, cell=0.002)
    with pytest.raises(ContactEditError, match="source_mesh must be a SurfaceMesh"):
        Atlas(None, mesh, [Chart(axes[0], axes[0])])
    with pytest.raises(ContactEditError, match="non-empty list of charts"):
        Atlas(mesh, mesh, [])
    with pytest.raises(ContactEditError, match="must be a Chart"):
        Atlas(mesh, mesh, [axes[0]])
    with pytest.raises(ContactEditError, match="target axis of chart 'pad' was drawn on another mesh"):
        Atlas(mesh, other, [Chart(axes[0], axes[0], name="pad")])
    with pytest.raises(ContactEditError, match="radius must be a number"):
        Atlas(mesh, mesh, [Chart(axes[0], axes[0])], radius=-1)
    with pytest.raises(ContactEditError, match="radial_scale of chart 'pad'"):
        Atlas(mesh, mesh, [Chart(axes[0], axes[0], radial_scale=0, name="pad")])
    with pytest.raises(ContactEditError, match="names must be different"):
        Atlas(mesh, mesh, [Chart(axes[0], axes[0], name="a"), Chart(axes[1], axes[1], name="a")])
    with pytest.raises(ContactEditError, match="axis"):
        Atlas(mesh, mesh, [Chart("pad", axes[0])])
    atlas = Atlas(mesh, mesh, [Chart(axes[0], axes[0])])
    with pytest.raises(ContactEditError, match="Barycentric"):
        atlas.transfer([0], [[0.5, 0.6, 0.1]])
    with pytest.raises(ContactEditError, match="mesh faces"):
        atlas.transfer([mesh.n_faces], [[1, 0, 0]])
    empty = atlas.transfer(np.zeros(0, np.int64), np.zeros((0, 3)))
    assert empty.counts["total"] == 0 and empty.faces.shape == (0,)


def test_points_at_landmarks_and_on_a_piece_without_charts(mesh, axes, identity):
    (lf, lb), _ = identity.landmarks(0)
    tr = identity.transfer(lf[:6], lb[:6])               # r = 0: the landmark itself
    assert tr.kept.all() and np.abs(tr.assignment.r).max() < 1e-12
    np.testing.assert_allclose(mesh.positions(tr.faces, tr.bary), mesh.positions(lf[:6], lb[:6]), atol=1e-12)
    # a second, far finger in the same mesh with no chart on it: its points are too far
    two = SurfaceMesh(np.vstack([mesh.V, mesh.V + [0.1, 0, 0]]), np.vstack([mesh.F, mesh.F + mesh.n_vertices]))
    atlas = Atlas(two, two, [Chart(side_axis(two, R, L, np.pi / 2), side_axis(two, R, L, np.pi / 2))])
    f = np.concatenate([np.arange(0, 300, 10), mesh.n_faces + np.arange(0, 300, 10)])
    t2 = atlas.transfer(f, np.full((len(f), 3), 1 / 3))
    assert (t2.reason[30:] == "radius").all() and t2.counts["no_chart"] == 30
    assert np.isinf(t2.assignment.distance[30:]).all() and t2.kept[:30].mean() > 0.5


def test_a_ray_from_a_gap_in_the_skin_takes_the_nearest_skin_point():
    """Annotate from Bones on a skin with gaps between its links (a robot's
    wrapper built from its collision boxes leaves a bone bare between two
    of them): a ray from outside the skin that no retry brings onto it
    takes the skin point nearest its origin; far from the skin it is still
    the clear error."""
    from contact_edit_ext.solvers.retarget.annotate import _hit
    a, b = finger(R, L), finger(R, L)
    z = L / 2 + R + 0.005
    V = np.vstack([a.V - (0, 0, z), b.V + (0, 0, z)])                     # two links, a 1 cm gap between
    two = SurfaceMesh(V, np.vstack([a.F, b.F + len(a.V)]))
    inside = np.array([[0.0, 0.0, -z]])
    f, bb = _hit(two, inside, [(0.0, 1.0, 0.0)], "a bone")                 # inside a link: the ray's hit
    assert abs(two.positions(f, bb)[0, 1] - R) < 0.002
    gap = np.array([[0.0, 0.0, 0.0]])                                      # between the links: the nearest point
    f, bb = _hit(two, gap, [(0.0, 1.0, 0.0)], "a bone")
    P = two.positions(f, bb)[0]
    d = np.linalg.norm(V - gap, axis=1).min()
    assert np.linalg.norm(P - gap[0]) <= d + 1e-9 and abs(abs(P[2]) - 0.005) < 0.001
    with pytest.raises(ContactEditError, match="No skin around a bone"):
        _hit(two, [[0.0, 0.0, 1.0]], [(0.0, 1.0, 0.0)], "a bone")
