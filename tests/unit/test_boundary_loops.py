# SPDX-License-Identifier: GPL-3.0-or-later
"""Boundary patches of any topology (issue 10, item 4): rings, bands around
tubes and handles, areas containing a mesh hole; the hole rule; operations
that keep the loops; persistence of several loops and malformed dicts."""
import numpy as np
import pytest

from contact_edit_ext.contact_edit import (AEPatch, BoundaryPatch, BoundaryTrack, ContactEditError,
                                           SurfaceMesh, convert)
from contact_edit_ext.contact_edit.loops import clean_area
from corpus import geometry as corpus
from surfaces import cylinder, grid, torus

CYL_ROW = 2 * np.pi * 0.5 / 96          # row spacing of surfaces.cylinder()


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


def region_mask(p):
    r = np.zeros(p.mesh.n_vertices, bool)
    r[p.region_vertices()] = True
    return r


def point(mesh, xyz):
    f, b = mesh.closest_points([xyz])
    return int(f[0]), b[0]


def root_xyz(p):
    return p.mesh.positions([p.root[0]], p.root[1][None])[0]


@pytest.fixture(scope="module")
def cyl():
    return SurfaceMesh(*cylinder())


@pytest.fixture(scope="module")
def holed_grid():
    """An open 2 x 2 grid with a mesh hole of radius 0.15 at the origin."""
    V, F = grid(61, 2.0, 0.3)
    F = F[np.linalg.norm(V[F].mean(axis=1)[:, :2], axis=1) > 0.15]
    used = np.unique(F)
    remap = np.full(len(V), -1)
    remap[used] = np.arange(len(used))
    return SurfaceMesh(V[used], remap[F])


def _genus4():
    V, F = corpus.genus(4)
    m = SurfaceMesh(V, F)
    cx = np.linspace(-1.8, 1.8, 4)
    cy = np.random.default_rng(0).uniform(-0.15, 0.15, 4)
    return m, np.hypot(V[:, 0] - cx[1], V[:, 1] - cy[1]) < 0.55     # top, wall and bottom of hole 1


def _thumb_ring():
    V, F = corpus.wrapper_hand()
    m = SurfaceMesh(V, F)
    a, b, r = corpus.hand_parts()[15]                                 # the thumb's distal part
    ab = b - a
    t = ((V - a) @ ab) / (ab @ ab)
    d = np.linalg.norm(V - (a + np.clip(t, 0, 1)[:, None] * ab), axis=1)
    return m, (d < r + 0.4) & (t > 0.1) & (t < 0.7)


def _cases(cyl, holed_grid):
    V = cyl.V
    T = SurfaceMesh(*torus())
    u = np.arctan2(T.V[:, 1], T.V[:, 0])
    G = holed_grid.V
    yield "cylinder ring", cyl, (V[:, 2] > -0.3) & (V[:, 2] < 0.3), ("outer", "inner")
    yield "torus tube band", T, np.abs(u) < 0.4, ("outer", "inner")
    yield ("genus4 band around a hole",) + _genus4() + (("outer", "inner"),)
    yield ("thumb ring",) + _thumb_ring() + (("outer", "inner"),)
    yield "grid area around its mesh hole", holed_grid, np.linalg.norm(G[:, :2], axis=1) < 0.45, ("outer", "mesh")


def test_two_loop_regions_pack_and_reconstruct(cyl, holed_grid):
    """Every two-loop region keeps both loops, each with the area on its
    left, and reconstructs its vertices with IoU >= 0.95 (measured 1.0 at
    step 1; >= 0.9 at step 3, where Dijkstra paths between every third
    point cut corners: measured >= 0.94)."""
    for name, mesh, mask, kinds in _cases(cyl, holed_grid):
        p = BoundaryPatch.fit(mesh, mask)
        assert p.n_loops == 2 and tuple(p.loop_kinds) == kinds, name
        assert iou(region_mask(p), mask) >= 0.95, name
        fin = mask[mesh.F].all(axis=1)
        he = {(int(a), int(b)) for f in np.flatnonzero(fin) for a, b in zip(mesh.F[f], np.roll(mesh.F[f], -1))}
        for lf, lb in p.loops:                 # consecutive points: an edge of an area face, u -> v
            v = mesh.nearest_vertices(lf, lb)
            assert all((int(a), int(b)) in he for a, b in zip(v, np.roll(v, -1))), name
        sparse = BoundaryPatch.fit(mesh, mask, step=3)
        assert sparse.n_loops == 2 and iou(region_mask(sparse), mask) >= 0.9, name


def test_hole_rule_gaps_fill_holes_stay(holed_grid):
    V = holed_grid.V
    rng = np.random.default_rng(1)
    r = np.linalg.norm(V[:, :2] - [0.5, 0.5], axis=1)
    disk = r < 0.4
    # sparse sampling: 6 % of the vertices missed -> gaps filled, one loop
    sloppy = disk & (rng.random(len(V)) > 0.06)
    p = BoundaryPatch.fit(holed_grid, sloppy)
    assert p.n_loops == 1 and iou(region_mask(p), disk) >= 0.97
    # a hole of 2 % of the painted area is a gap; of 20 % a real hole (a ring)
    small = disk & (r > 0.06)
    assert BoundaryPatch.fit(holed_grid, small).n_loops == 1
    ring = disk & (r > 0.17)
    p = BoundaryPatch.fit(holed_grid, ring)
    assert p.n_loops == 2 and iou(region_mask(p), ring) >= 0.99
    # noise=0 keeps even the small hole; noise=inf fills the ring (disk-like, as before loops)
    assert BoundaryPatch.fit(holed_grid, small, noise=0).n_loops == 2
    filled = BoundaryPatch.fit(holed_grid, ring, noise=np.inf)
    assert filled.n_loops == 1 and iou(region_mask(filled), disk) >= 0.99
    # a speck of paint beside the area is dropped, two real pads are both kept
    speck = disk | (np.linalg.norm(V[:, :2] - [-0.5, -0.5], axis=1) < 0.05)
    assert BoundaryPatch.fit(holed_grid, speck).n_loops == 1
    assert BoundaryPatch.fit(holed_grid, speck, noise=0).n_loops == 2
    pads = disk | (np.linalg.norm(V[:, :2] - [-0.5, -0.5], axis=1) < 0.3)
    p = BoundaryPatch.fit(holed_grid, pads)
    assert p.loop_kinds == ["outer", "outer"] and iou(region_mask(p), pads) >= 0.99
    with pytest.raises(ContactEditError, match="noise must be a number"):
        BoundaryPatch.fit(holed_grid, disk, noise=-1)


def test_thumb_ring_is_not_filled_into_a_thimble():
    mesh, ring = _thumb_ring()
    p = BoundaryPatch.fit(mesh, ring)
    n = len(p.region_vertices())
    assert n == ring.sum()
    thimble = len(BoundaryPatch.fit(mesh, ring, noise=np.inf).region_vertices())
    assert thimble > 2 * n                      # what the disk-only packing made of it


def test_ring_translation_interpolation_and_track(cyl):
    V = cyl.V
    band = lambda lo, hi: (V[:, 2] > lo) & (V[:, 2] < hi)       # noqa: E731
    S = BoundaryPatch.fit(cyl, band(-0.3, 0.3))
    dz = 16 * CYL_ROW                          # the cylinder is flat: translation is exact
    moved = S.copy().translate(*point(cyl, root_xyz(S) + [0, 0, dz]))
    assert moved.n_loops == 2 and iou(region_mask(moved), band(-0.3 + dz, 0.3 + dz)) >= 0.97
    T = BoundaryPatch.fit(cyl, band(0.3, 1.1))
    for t in (0.0, 0.5, 1.0):
        mid = BoundaryPatch.interpolate(S, T, t)
        assert mid.n_loops == 2
        assert iou(region_mask(mid), band(-0.3 + 0.6 * t, 0.3 + 0.8 * t)) >= 0.97
    track = BoundaryTrack([(1.0, S), (2.0, T)], make=0.5, break_=2.5)
    sizes = [len(track.at(t).region_vertices()) for t in (0.6, 0.8, 1.0)]
    assert sizes[0] < sizes[1] < sizes[2] == band(-0.3, 0.3).sum()
    assert track.at(1.5).n_loops == 2 and track.at(2.4) is not None and track.at(2.6) is None
    # different loop counts: a clear error
    disk = BoundaryPatch.fit(cyl, band(-0.3, 0.3) & (V[:, 0] > 0.3))
    with pytest.raises(ContactEditError, match="same number of boundary loops"):
        BoundaryPatch.interpolate(S, disk, 0.5)
    with pytest.raises(ContactEditError, match="same number of boundary loops"):
        BoundaryTrack([(0.0, S), (1.0, disk)])


def test_annulus_with_a_mesh_hole_nearby_translate_scale_interpolate(holed_grid):
    V = holed_grid.V

    def ann(cx, s=1.0):
        r = np.linalg.norm(V[:, :2] - [cx, 0.55], axis=1)
        return (r < 0.35 * s) & (r > 0.15 * s)
    S = BoundaryPatch.fit(holed_grid, ann(-0.3))
    n0 = len(S.region_vertices())
    moved = S.copy().translate(*point(holed_grid, root_xyz(S) + [0.6, 0, 0]))
    assert moved.n_loops == 2 and iou(region_mask(moved), ann(0.3)) >= 0.85
    assert abs(len(moved.region_vertices()) - n0) <= 0.1 * n0
    mid = BoundaryPatch.interpolate(S, BoundaryPatch.fit(holed_grid, ann(0.3)), 0.5)
    assert mid.n_loops == 2 and iou(region_mask(mid), ann(0.0)) >= 0.85
    # the hole stays a hole when the ring grows about a root on the ring
    big = S.copy().scale(1.3)
    assert big.n_loops == 2 and 1.3 ** 2 * 0.8 < len(big.region_vertices()) / n0 < 1.3 ** 2 * 1.2
    c = S.mesh.closest_points([[-0.3, 0.55, 0]])
    assert not big.region_faces()[c[0][0]]


def test_area_around_a_mesh_hole_translates_rigidly_on_the_plane(holed_grid):
    """The mesh's own hole stays put ("mesh" loop) while the area moves; the
    displacement field is parallel on the plane (the VHM with the hole
    capped: uncapped it turned by up to 97 degrees around the hole)."""
    G = holed_grid.V
    disk = lambda c: np.linalg.norm(G[:, :2] - c, axis=1) < 0.45      # noqa: E731
    p = BoundaryPatch.fit(holed_grid, disk([0, 0]))
    assert p.loop_kinds == ["outer", "mesh"]
    for shift in ([0.25, 0, 0], [0, 0.25, 0]):
        q = p.copy().translate(*point(holed_grid, root_xyz(p) + shift))
        d = holed_grid.positions(*q.loops[0]) - holed_grid.positions(*p.loops[0])
        assert np.abs(d - shift).max() < 1e-6                            # every outer point moved by shift
        assert np.array_equal(q.loops[1][0], p.loops[1][0])            # the mesh hole stayed
        assert iou(region_mask(q), disk(shift[:2])) >= 0.93


def test_deform_with_several_loops_and_loops_that_bound_nothing(holed_grid):
    t = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    circle = lambda r: np.column_stack([0.5 + r * np.cos(t), 0.5 + r * np.sin(t), 0 * t])  # noqa: E731
    p = BoundaryPatch.fit(holed_grid, np.linalg.norm(holed_grid.V[:, :2] - [0.5, 0.5], axis=1) < 0.35)
    outer = holed_grid.closest_points(circle(0.4))
    inner = holed_grid.closest_points(circle(0.15)[::-1])            # clockwise: a hole
    p.deform(np.r_[outer[0], inner[0]], np.vstack([outer[1], inner[1]]), offsets=[0, 48, 96])
    r = np.linalg.norm(holed_grid.V[p.region_vertices(), :2] - [0.5, 0.5], axis=1)
    assert p.n_loops == 2 and r.min() > 0.12 and r.max() < 0.43
    # the old root sat in the new area's hole: a new one is picked inside; one loop
    # given clockwise encloses the rest
    assert p.region_faces()[p.root[0]]
    assert 0.15 < np.linalg.norm(holed_grid.positions([p.root[0]], p.root[1][None])[0, :2] - 0.5) < 0.4
    p2 = BoundaryPatch.fit(holed_grid, np.linalg.norm(holed_grid.V[:, :2] - [0.5, 0.5], axis=1) < 0.3)
    n_in = len(p2.region_vertices())
    p2.deform(*holed_grid.closest_points(circle(0.3)[::-1]))
    assert abs(len(p2.region_vertices()) - (holed_grid.n_vertices - n_in)) < 0.05 * n_in + 60
    # a single loop around a torus tube does not bound an area
    T = SurfaceMesh(*torus())
    u = np.arctan2(T.V[:, 1], T.V[:, 0])
    band = BoundaryPatch.fit(T, np.abs(u) < 0.4)
    (f0, b0), _ = band.loops
    n0 = len(band.region_vertices())
    with pytest.raises(ContactEditError, match="do not bound an area"):
        band.deform(f0, b0)
    assert band.n_loops == 2 and len(band.region_vertices()) == n0       # left as it was


def test_random_patches_on_corpus_meshes_pack_and_convert():
    """Random 100-400 point disk patches on hard meshes: every pack succeeds,
    reconstructs the cleaned area exactly, translates, and converts from AE
    (the full measurement, 30 per mesh, is in the report: 90/90)."""
    rng = np.random.default_rng(0)
    for V, F in (corpus.genus(4), corpus.coarse_bumpy(n_vertices=1200, amp=0.5)):
        m = SurfaceMesh(V, F)
        h = m.mean_edge_length
        for _ in range(6):
            c = m.positions([rng.integers(m.n_faces)], [[1 / 3] * 3])[0]
            n = int(rng.integers(100, 401))
            near = np.argsort(np.linalg.norm(m.V - c, axis=1))[:n]
            f, b = m.closest_points(m.V[near] + rng.normal(scale=0.2 * h, size=(n, 3)))
            p = BoundaryPatch.from_points(m, f, b)
            inside = np.zeros(m.n_vertices, bool)
            inside[m.nearest_vertices(f, b)] = True
            assert np.array_equal(region_mask(p), clean_area(m, inside))
    # AE -> Boundary on the band around a genus-4 hole: both loops survive
    m, band = _genus4()
    ae = AEPatch.from_points(m, *m.vertex_points(np.flatnonzero(band)))
    b = convert(ae, "Boundary")
    assert b.n_loops == 2 and iou(region_mask(b), band) >= 0.95


def test_loops_persist_and_malformed_dicts_raise(holed_grid):
    V = holed_grid.V
    r = np.linalg.norm(V[:, :2] - [0.5, 0.5], axis=1)
    p = BoundaryPatch.fit(holed_grid, (r < 0.4) & (r > 0.17), step=2)
    d = p.to_dict()
    assert d["schema"] == 2 and d["offsets"] == p.offsets.tolist()
    q = BoundaryPatch.from_dict(d, holed_grid)
    assert q.n_loops == 2 and q.loop_kinds == p.loop_kinds and q.step == 2
    assert np.array_equal(q.region_vertices(), p.region_vertices())
    # schema 1 (one loop, no offsets) still reads
    one = BoundaryPatch.fit(holed_grid, r < 0.3).to_dict()
    old = {k: v for k, v in one.items() if k not in ("offsets", "kinds")}
    old["schema"] = 1
    assert np.array_equal(BoundaryPatch.from_dict(old, holed_grid).region_vertices(),
                          BoundaryPatch.from_dict(one, holed_grid).region_vertices())
    bad = [None, [], {}, dict(d, schema="x"), dict(d, schema=99), {k: v for k, v in d.items() if k != "faces"},
           {k: v for k, v in d.items() if k != "root"}, dict(d, faces="abc"), dict(d, faces=[1.5] * len(d["faces"])),
           dict(d, faces=[-1] + d["faces"][1:]), dict(d, bary=d["bary"][:-1]), dict(d, bary=[[np.nan] * 3] * len(d["bary"])),
           dict(d, root=[0]), dict(d, root=["a", [1, 0, 0]]), dict(d, root=[0, [1, 0]]), dict(d, root=5),
           dict(d, offsets=[0, 2, len(d["faces"])]), dict(d, offsets=[0, 99999]), dict(d, offsets="x"),
           dict(d, kinds=["outer"]), dict(d, kinds=["x", "y"]), dict(d, kinds=5), dict(d, step=0), dict(d, step="2"),
           dict(d, name=5), dict(d, mesh="other"), dict(d, model="AE")]
    for i, x in enumerate(bad):
        with pytest.raises(ContactEditError):
            BoundaryPatch.from_dict(x, holed_grid)


@pytest.fixture(scope="module")
def sphere():
    from surfaces import icosphere
    return SurfaceMesh(*icosphere(4))


def _unit(m):
    return m.V / np.linalg.norm(m.V, axis=1)[:, None]


def test_far_translation_on_a_sphere_slides_instead_of_mirroring(sphere, monkeypatch):
    """A cap moved past a quarter great circle (pi R / 2): one long step of
    parallel geodesics mirrored the loop and returned the complement (a
    29-vertex area gave 494 of 500 vertices on the fuzz corpus); sub-steps
    along the root's path keep its size and put it around the target."""
    from contact_edit_ext.contact_edit import loop_ops
    U = _unit(sphere)
    p = BoundaryPatch.fit(sphere, U[:, 2] > np.cos(0.35))
    n0 = len(p.region_vertices())
    for ang in (1.0, 2.2):                        # 13 h and 29 h of travel
        tgt = np.array([np.sin(ang), 0.0, np.cos(ang)])
        q = p.copy().translate(*point(sphere, tgt))
        rv = q.region_vertices()
        assert abs(len(rv) - n0) <= 0.1 * n0
        assert np.arccos(np.clip(U[rv] @ tgt, -1, 1)).max() < 0.35 + 0.05
        assert q.region_faces()[q.root[0]]
    # the guard: with one long step the loop is mirrored; refused, patch unchanged
    monkeypatch.setattr(loop_ops, "TRANSLATE_STEP", 1e6)
    q = p.copy()
    with pytest.raises(ContactEditError, match="inside out"):
        q.translate(*point(sphere, [np.sin(2.2), 0.0, np.cos(2.2)]))
    assert np.array_equal(q.faces, p.faces) and q.root[0] == p.root[0]


def test_interpolation_is_exact_at_the_ends_and_keeps_correspondence(holed_grid):
    V = holed_grid.V
    disk = lambda c, r: np.linalg.norm(V[:, :2] - c, axis=1) < r      # noqa: E731
    a = BoundaryPatch.fit(holed_grid, disk([0.4, 0.5], 0.25))
    b = BoundaryPatch.fit(holed_grid, disk([0.4, 0.3], 0.3))
    assert a.count != b.count
    for t, ref in ((0.0, a), (-0.5, a), (1.0, b), (1.5, b)):
        e = BoundaryPatch.interpolate(a, b, t)
        assert e is not ref and np.array_equal(e.faces, ref.faces) and np.array_equal(e.bary, ref.bary)
        assert np.array_equal(e.offsets, ref.offsets) and e.root[0] == ref.root[0]
    # same counts (a translated state): each point moves half-way along its own geodesic
    shift = np.array([0.0, -0.2, 0.0])
    c = a.copy().translate(*point(holed_grid, root_xyz(a) + shift))
    mid = BoundaryPatch.interpolate(a, c, 0.5)
    d = holed_grid.positions(mid.faces, mid.bary) - holed_grid.positions(a.faces, a.bary)
    assert mid.count == a.count and np.abs(d - shift / 2).max() < 1e-6
    assert iou(region_mask(mid), disk([0.4, 0.4], 0.25)) >= 0.9


def test_deform_the_area_is_the_loops_side_holding_the_root(sphere):
    """A loop elsewhere on a closed mesh gives that loop's inside with a root
    picked there, never the complement; a clockwise loop gives the rest of the
    surface (which holds the old root); a given root outside is refused."""
    U = _unit(sphere)
    p = BoundaryPatch.fit(sphere, U[:, 2] > np.cos(0.35))
    side = U[:, 0] > np.cos(0.4)
    q = BoundaryPatch.fit(sphere, side)
    (f, b), = q.loops
    x = p.copy().deform(f, b)
    assert iou(region_mask(x), side) >= 0.95 and U[x.region_vertices(), 0].min() > 0.85
    assert x.region_faces()[x.root[0]]
    y = p.copy().deform(f[::-1], b[::-1])
    assert iou(region_mask(y), ~side) >= 0.95 and y.root[0] == p.root[0]
    z = p.copy()
    with pytest.raises(ContactEditError, match="root lies outside"):
        z.deform(f, b, root=p.root)
    assert np.array_equal(z.faces, p.faces)
