# SPDX-License-Identifier: GPL-3.0-or-later
"""Contact maps in (contact_edit/contact_maps.py): synthetic vertex maps and
texture maps on the default mug's cup (assets/objects.py MUG, revolved at
~4 mm), thresholded into regions, Boundary patches (two loops around a
hole) and AE patches; IoU by surface area against the thresholded region;
property files; bad input."""
import numpy as np
import pytest

from contact_edit_ext.assets import objects
from contact_edit_ext.contact_edit import BoundaryPatch, ContactEditError, SurfaceMesh
from contact_edit_ext.contact_edit import contact_maps as cm
from contact_edit_ext.contact_edit.loops import face_areas

R, H = objects.MUG["radius"], objects.MUG["height"]


def _cup(step=0.004, sections=64):
    """The default mug's cup (its lathe profile, assets/objects.py) resampled to ~step."""
    import trimesh
    w, b = objects.MUG["wall"], objects.MUG["bottom"]
    profile = np.array([[0.0, 0.0], [R - 0.004, 0.0], [R, 0.004], [R, H], [R - w, H],
                        [R - w, b + 0.003], [R - w - 0.003, b], [0.0, b]])
    pts = [profile[0]]
    for p, q in zip(profile[:-1], profile[1:]):
        k = max(1, int(np.ceil(np.linalg.norm(q - p) / step)))
        pts += [p + (q - p) * t for t in np.arange(1, k + 1) / k]
    cup = trimesh.creation.revolve(np.array(pts), sections=sections)
    return SurfaceMesh(np.asarray(cup.vertices, float), np.asarray(cup.faces, np.int64))


@pytest.fixture(scope="module")
def mug():
    return _cup()


def _outer(mesh):
    """Vertices on the cup's outer wall (radius R, above the foot)."""
    V = mesh.V
    return (np.hypot(V[:, 0], V[:, 1]) > R - 1e-4) & (V[:, 2] > 0.005) & (V[:, 2] < H - 1e-4)


def _angle_z(V):
    return np.arctan2(V[:, 1], V[:, 0]), V[:, 2]


def _map(mesh, a0, z0, radius, ring=0.0, width=0.008):
    """A smooth thermal map on the outer wall, a Gaussian bump (ring = 0) or a
    ring of the given radius (metres along the wall) around (angle a0, height z0)."""
    a, z = _angle_z(mesh.V)
    da = np.angle(np.exp(1j * (a - a0)))
    d = np.hypot(R * da, z - z0)
    val = np.exp(-(d / radius) ** 2) if ring == 0 else np.exp(-((d - ring) / width) ** 2)
    return np.where(_outer(mesh), val, 0.0)


def _expected(mesh, values, t):
    return (values[mesh.F] >= t).all(axis=1)


def test_blobs_and_ring_give_regions_loops_and_areas(mug):
    vals = np.maximum.reduce([_map(mug, 0.0, 0.05, 0.012),                 # a disk
                              _map(mug, np.pi, 0.05, 0, ring=0.016),      # a ring: a hole
                              _map(mug, np.pi / 2, 0.07, 0.0055)])         # a small speck
    expect = _expected(mug, vals, 0.5)
    fa = face_areas(mug)
    res = cm.import_map(mug, vals, 0.5, min_area=5e-5, model="Boundary")
    assert res.dropped == 1                                                  # the speck
    assert sorted(b.n_loops for b in res.boundaries) == [1, 2]
    ring = next(b for b in res.patches if b.n_loops == 2)
    assert isinstance(ring, BoundaryPatch) and ring.loop_kinds == ["outer", "inner"]
    union = np.zeros(mug.n_faces, bool)
    for r, b in zip(res.regions, res.patches):
        got = b.region_faces()
        assert cm.area_iou(mug, r.faces, got) >= 0.95
        assert r.area == pytest.approx(fa[r.faces].sum(), rel=1e-12)
        union |= got
    speck = expect & ~np.logical_or.reduce([r.faces for r in res.regions])
    assert 0 < fa[speck].sum() < 5e-5                                       # only the speck is left out
    assert cm.area_iou(mug, expect & ~speck, union) >= 0.95
    # exp(-(d/0.012)^2) >= 0.5 is a disk of radius rho = 0.012 sqrt(ln 2); whole triangles
    # inside it cover the disk shrunk by up to one edge length h
    disk = next(r for r, b in zip(res.regions, res.patches) if b.n_loops == 1)
    rho, h = 0.012 * np.sqrt(np.log(2)), mug.mean_edge_length
    assert np.pi * (rho - h) ** 2 < disk.area < np.pi * rho ** 2


def test_ae_patches_with_default_axes(mug):
    vals = np.maximum(_map(mug, 0.0, 0.05, 0.012), _map(mug, np.pi, 0.05, 0, ring=0.016))
    res = cm.import_map(mug, vals, 0.5, name="Thermal")
    assert [p.name for p in res.patches] == ["Thermal", "Thermal.001"]
    for r, b, p in zip(res.regions, res.boundaries, res.patches):
        assert p.MODEL == "AE" and p.axis.count >= 2
        assert not p.missed.any() and p.pack_error.max() < 1e-3
        rv = set(b.region_vertices().tolist())
        got = set(mug.nearest_vertices(*p.reconstruct()).tolist())
        assert got == rv                                                     # the area's vertices


def test_texture_map_over_uvs(mug):
    """A thermal texture (a bump drawn in UV space: u = angle / 2 pi, v = z / H),
    sampled per corner and averaged per vertex; IoU against the region of the
    analytic map at the vertices."""
    a, z = _angle_z(mug.V)
    u_v = np.mod(a / (2 * np.pi), 1.0)
    uv = np.stack([u_v[mug.F], (z / H)[mug.F]], axis=-1)                # (m, 3, 2)
    seam = uv[:, :, 0].max(axis=1) - uv[:, :, 0].min(axis=1) > 0.5     # faces across u = 0
    uv[:, :, 0] = np.where(seam[:, None] & (uv[:, :, 0] < 0.5), uv[:, :, 0] + 1.0, uv[:, :, 0])
    Hh, Ww = 256, 512
    vv, uu = (np.arange(Hh) + 0.5) / Hh, (np.arange(Ww) + 0.5) / Ww
    du = np.angle(np.exp(2j * np.pi * (uu[None, :] - 0.25))) * R       # metres along the wall
    img = np.exp(-((du / 0.013) ** 2 + ((vv[:, None] * H - 0.05) / 0.013) ** 2))
    rgb = np.repeat(img[:, :, None], 4, axis=2)
    rgb[:, :, 3] = 1.0                                                  # alpha is not contact
    vals = cm.sample_texture(mug, uv, rgb) * _outer(mug)
    truth = _map(mug, np.pi / 2, 0.05, 0.013)
    assert np.abs(vals - truth).max() < 0.02                             # bilinear sampling
    res = cm.import_map(mug, vals, 0.5, min_area=1e-5, model="Boundary")
    assert len(res.patches) == 1
    assert cm.area_iou(mug, _expected(mug, truth, 0.5), res.patches[0].region_faces()) >= 0.95
    # the seam: a bump across u = 0 is one region
    img0 = np.exp(-((np.angle(np.exp(2j * np.pi * uu[None, :])) * R / 0.013) ** 2 +
                    ((vv[:, None] * H - 0.05) / 0.013) ** 2))
    res0 = cm.import_map(mug, cm.sample_texture(mug, uv, img0) * _outer(mug), 0.5, min_area=1e-5,
                         model="Boundary")
    assert len(res0.patches) == 1
    assert cm.area_iou(mug, _expected(mug, _map(mug, 0.0, 0.05, 0.013), 0.5),
                       res0.patches[0].region_faces()) >= 0.95


def test_bilinear_is_exact_on_linear_images():
    H_, W_ = 8, 16
    jj, ii = np.meshgrid(np.arange(W_), np.arange(H_))
    img = 0.25 * jj + 0.5 * ii                                           # linear in the pixel centres
    uv = np.array([[0.5, 0.5], [(3 + 0.5) / W_, (2 + 0.5) / H_], [0.3, 0.6]])
    got = cm.bilinear(img, uv, wrap=False)
    x, y = uv[:, 0] * W_ - 0.5, uv[:, 1] * H_ - 0.5
    assert np.allclose(got, 0.25 * x + 0.5 * y, atol=1e-12)
    assert cm.bilinear(img, [[1.5, 1.25]])[0] == pytest.approx(cm.bilinear(img, [[0.5, 0.25]])[0])


def test_property_files(mug, tmp_path):
    import trimesh
    vals = _map(mug, 0.0, 0.05, 0.012)
    np.save(tmp_path / "m.npy", vals)
    np.savez(tmp_path / "k.npz", contact=vals, other=np.zeros(3))
    np.savez(tmp_path / "one.npz", thermal=vals[:, None])
    tm = trimesh.Trimesh(mug.V, mug.F, process=False)
    tm.vertex_attributes["contact"] = vals
    (tmp_path / "m.ply").write_bytes(tm.export(file_type="ply"))
    for name in ("m.npy", "k.npz", "one.npz", "m.ply"):
        got = cm.read_property_file(tmp_path / name)
        assert np.array_equal(cm.check_values(mug, got), vals), name
    tm2 = trimesh.Trimesh(mug.V, mug.F, process=False)
    tm2.vertex_attributes["quality"] = vals.astype(np.float32)
    (tmp_path / "q.ply").write_bytes(tm2.export(file_type="ply"))
    assert np.array_equal(cm.read_property_file(tmp_path / "q.ply"), vals.astype(np.float32))
    with pytest.raises(ContactEditError, match="no array 'contact'"):
        np.savez(tmp_path / "two.npz", a=vals, b=vals)
        cm.read_property_file(tmp_path / "two.npz")
    with pytest.raises(ContactEditError, match=".npy, .npz or .ply"):
        cm.read_property_file(tmp_path / "m.txt")
    with pytest.raises(ContactEditError, match="no such file"):
        cm.read_property_file(tmp_path / "missing.npy")


def test_bad_maps_are_refused(mug):
    vals = _map(mug, 0.0, 0.05, 0.012)
    with pytest.raises(ContactEditError, match="has 10 values but the mesh has"):
        cm.regions(mug, vals[:10], 0.5)
    bad = vals.copy()
    bad[7] = np.nan
    with pytest.raises(ContactEditError, match="NaN or infinite .*vertex 7"):
        cm.regions(mug, bad, 0.5)
    with pytest.raises(ContactEditError, match="lower the threshold"):
        cm.regions(mug, vals, 1.5)
    with pytest.raises(ContactEditError, match="minimum area"):
        cm.regions(mug, vals, 0.5, min_area=1.0)
    with pytest.raises(ContactEditError, match="threshold"):
        cm.regions(mug, vals, float("nan"))
    with pytest.raises(ContactEditError, match="choose AE or Boundary"):
        cm.import_map(mug, vals, 0.5, model="SPE")
    with pytest.raises(ContactEditError, match=r"\(8832, 3, 2\)"):
        cm.sample_texture(mug, np.zeros((3, 3, 2)), np.zeros((4, 4)))
    with pytest.raises(ContactEditError, match="image"):
        cm.sample_texture(mug, np.zeros((mug.n_faces, 3, 2)), np.zeros(4))
