# SPDX-License-Identifier: GPL-3.0-or-later
"""The dataset export format (contact_edit/dataset.py): JSON and .npz round
trips are bit-exact (arrays with their dtypes, float64 by repr), the core
patches come back from their records, bad files are refused clearly."""
import json

import numpy as np
import pytest

from contact_edit_ext.contact_edit import AEPatch, BoundaryPatch, ContactEditError
from contact_edit_ext.contact_edit import contact_maps as cm
from contact_edit_ext.contact_edit import dataset as dsm

from test_contact_maps import _cup, _map


@pytest.fixture(scope="module")
def data():
    """A dataset of real patches: an AE and a Boundary patch from a thermal
    map on the mug's cup, paired with a copy, a pose with random angles."""
    mug = _cup()
    vals = np.maximum(_map(mug, 0.0, 0.05, 0.013), _map(mug, np.pi, 0.05, 0, ring=0.016))
    res = cm.import_map(mug, vals, 0.5, min_area=1e-5)
    ring = max(res.boundaries, key=lambda b: b.n_loops)
    ae = res.patches[res.boundaries.index(ring) ^ 1]
    rng = np.random.default_rng(4)
    recs = []
    for uid, (obj, p) in enumerate([("CE_Mug", ae), ("CE_Mug", ring), ("CE_Hand", ae)], start=1):
        f, b = p.reconstruct()
        k = len(f)
        pairs = np.arange(k, dtype=np.int64) if uid != 2 else np.full(k, -1, np.int64)
        recs.append(dsm.PatchRecord(obj, uid, p.name, p.MODEL, dsm.params_of(p), np.asarray(f, np.int64),
                                    np.asarray(b, float), mug.positions(f, b), pairs,
                                    [0.95, 0.25, 0.2], uid != 3, "" if uid == 2 else "CE_Hand" if uid == 1 else
                                    "CE_Mug", {1: 3, 2: -1, 3: 1}[uid]))
    world = np.eye(4)
    world[:3, 3] = rng.normal(size=3)
    ds = dsm.Dataset(
        meshes=[dsm.MeshRecord("CE_Mug", mug.n_vertices, mug.n_faces, mug.fingerprint, world),
                dsm.MeshRecord("CE_Hand", mug.n_vertices, mug.n_faces, mug.fingerprint, np.eye(4))],
        patches=recs,
        groups=[dsm.GroupRecord("CE_Mug", "Group 1", [1, 2])],
        pair_sets=[dsm.PairSet("CE_Hand", "CE_Mug", [[3, 1, int(recs[0].count)]],
                               {"n_pairs": int(recs[0].count), "distance_mean": 0.1 + 1e-17,
                                "distance_max": float(rng.random())})],
        poses=[dsm.PoseRecord("CE_HandRig", "CE_Hand", [f"bone{i}.rot.x" for i in range(26)],
                              rng.normal(size=26), np.eye(4) + 1e-3 * rng.normal(size=(4, 4)), 7)],
        metrics={"note": "unit"}, source={"file": "x.blend"})
    ds.metrics.update(dsm.summary(ds))
    return mug, ds


def test_json_and_npz_round_trips_are_bit_exact(data, tmp_path):
    mug, ds = data
    paths = dsm.write(ds, tmp_path / "out" / "set.json", "BOTH")
    assert [p[-5:] for p in paths] == [".json", "t.npz"]
    for p in paths:
        back = dsm.read(p)
        assert dsm.same(back, ds), p
        assert back.patches[0].bary.dtype == np.float64 and back.patches[0].faces.dtype == np.int64
        assert back.patches[0].params["points"]["missed"].dtype == np.bool_
        assert np.array_equal(back.poses[0].theta.view(np.int64), ds.poses[0].theta.view(np.int64))
    # writing what was read gives the same bytes (JSON) and the same arrays (npz)
    again = dsm.write(dsm.read(paths[0]), tmp_path / "again", "BOTH")
    assert open(again[0]).read() == open(paths[0]).read()
    with np.load(paths[1]) as a, np.load(again[1]) as b:
        assert sorted(a.files) == sorted(b.files) and "patches/0/faces" in a.files
        assert all(np.array_equal(a[k], b[k]) for k in a.files)
    # the JSON is human-readable: arrays tagged with dtype and shape
    j = json.loads(open(paths[0]).read())
    assert j["format"] == dsm.FORMAT and j["schema"] == dsm.SCHEMA_VERSION
    assert j["patches"][0]["bary"]["dtype"] == "float64" and j["patches"][0]["bary"]["shape"][1] == 3
    assert j["metrics"]["patches"] == 3 and j["metrics"]["missed_points"] == 0


def test_core_patches_come_back(data, tmp_path):
    mug, ds = data
    back = dsm.read(dsm.write(ds, tmp_path / "c", "NPZ")[0])
    ae = dsm.core_patch(back.patches[0], mug)
    ring = dsm.core_patch(back.patches[1], mug)
    assert isinstance(ae, AEPatch) and isinstance(ring, BoundaryPatch) and ring.n_loops == 2
    f, b = ae.reconstruct()
    assert np.array_equal(f, back.patches[0].faces)
    assert np.abs(mug.positions(f, b) - back.patches[0].positions).max() < 1e-6 * mug.mean_edge_length
    assert np.array_equal(ring.region_vertices(), mug.nearest_vertices(back.patches[1].faces,
                                                                        back.patches[1].bary))
    other = _cup(step=0.008, sections=40)
    with pytest.raises(ContactEditError, match="different mesh topology"):
        dsm.core_patch(back.patches[0], other)


def test_bad_files_are_refused(data, tmp_path):
    _, ds = data
    p = dsm.write(ds, tmp_path / "b", "JSON")[0]
    d = json.loads(open(p).read())
    for change, message in [(lambda d: d.update(schema=dsm.SCHEMA_VERSION + 1), "newer ContactEdit"),
                            (lambda d: d.pop("patches"), "no 'patches'"),
                            (lambda d: d.update(format="other"), "Not a ContactEdit dataset"),
                            (lambda d: d["patches"][0].pop("faces"), r"patches\[0\] is incomplete"),
                            (lambda d: d["patches"][0]["bary"].update(dtype="complex"), "unknown type")]:
        bad = json.loads(json.dumps(d))
        change(bad)
        q = tmp_path / "bad.json"
        q.write_text(json.dumps(bad))
        with pytest.raises(ContactEditError, match=message):
            dsm.read(q)
    (tmp_path / "junk.json").write_text("{nope")
    with pytest.raises(ContactEditError, match="not valid JSON"):
        dsm.read(tmp_path / "junk.json")
    with pytest.raises(ContactEditError, match=".json or .npz"):
        dsm.read(tmp_path / "x.txt")
    with pytest.raises(ContactEditError, match="format must be"):
        dsm.write(ds, tmp_path / "x", "XML")
    nan = dsm.Dataset(metrics={"bad": float("nan")})
    with pytest.raises(ContactEditError, match="NaN"):
        dsm.write(nan, tmp_path / "nan", "JSON")
    assert not (tmp_path / "nan.json").exists()
    np.savez(tmp_path / "plain.npz", a=np.zeros(3))
    with pytest.raises(ContactEditError, match="no 'meta'"):
        dsm.read(tmp_path / "plain.npz")
