# SPDX-License-Identifier: GPL-3.0-or-later
"""The whole model x operation matrix (contact_edit.models.OPERATIONS) on the
corpus of hard meshes (tests/corpus/geometry.py ALL), one seeded patch each.

Every output must be valid surface points (finite, faces in range,
barycentrics in the simplex); packing round trips within 0.05 h or flagged
(AE: ``missed``; SPE: vertices no farther than the point's own nearest
vertex, or ``foldover``); inverse edits (rotate +a/-a, bend +a/-a) restore
the patch; the dict round trip (JSON) reproduces it.
"""
import json
import sys
import pathlib

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from corpus import defects, geometry  # noqa: E402
from fuzz import checks, inputs  # noqa: E402

from contact_edit_ext.contact_edit import (OPERATIONS, AEPatch, BoundaryPatch, ContactEditError,  # noqa: E402
                                           SPEPatch, SurfaceMesh, group)

CLASSES = {"AE": AEPatch, "SPE": SPEPatch, "Boundary": BoundaryPatch}
MESHES = list(geometry.ALL)
CELLS = [(mesh, op, model) for mesh in MESHES for op, (_, models) in OPERATIONS.items() for model in models]


@pytest.fixture(scope="module")
def corpus():
    out = {}
    for i, name in enumerate(MESHES):
        m = SurfaceMesh(*geometry.ALL[name]())
        f, b = inputs.patch_points(m, 100 + i, n=80, connected=True)
        out[name] = (m, f, b, {})
    return out


def _packed(corpus, name, model):
    m, f, b, cache = corpus[name]
    if model not in cache:
        cache[model] = CLASSES[model].from_points(m, f, b)
    return m, f, b, cache[model].copy()


def _valid(m, p, what):
    rf, rb = p.reconstruct()
    problems = checks.points(m, rf, rb, what)
    assert not problems, problems
    return rf, rb


@pytest.mark.parametrize("name", MESHES)
@pytest.mark.parametrize("model", list(CLASSES))
def test_pack_round_trip(corpus, name, model):
    m, f, b, p = _packed(corpus, name, model)
    rf, rb = _valid(m, p, f"{model} on {name}")
    if model == "AE":
        problems, err = checks.round_trip(m, p, f, b, rf, rb)
        assert not problems, problems
        missed = checks.flags(p, len(f), "missed")
        assert missed.mean() <= 0.005, f"{missed.sum()} of {len(f)} points flagged on {name}"
        assert not checks.pack_quality(p, len(f))
    elif model == "SPE":
        problems = checks.spe_round_trip(m, p, f, b, rf, rb)
        assert not problems, problems
    else:
        problems = checks.region(m, f, b, p.region_vertices())
        assert not problems, problems
    q = CLASSES[model].from_dict(json.loads(json.dumps(p.to_dict())), m)
    assert not checks.same_points(m, (rf, rb), q.reconstruct(), "dict round trip", tol_h=1e-9)


@pytest.mark.parametrize("name,op,model", CELLS)
def test_operation(corpus, name, op, model):
    m, f, b, p = _packed(corpus, name, model)
    h = m.mean_edge_length
    rng = np.random.default_rng(7)
    before = p.reconstruct()
    anchor = {"AE": lambda q: (q.axis.start_face, q.axis.start_bary), "SPE": lambda q: q.origin,
              "Boundary": lambda q: q.root}[model](p)
    dst = inputs.point_near(m, rng, anchor, 2, 6)
    if op == "translate":
        p.translate(dst) if model == "SPE" else p.translate(*dst)
        _valid(m, p, f"{model} translate on {name}")
    elif op == "rotate":
        p.rotate(0.7)
        _valid(m, p, f"{model} rotate on {name}")
        p.rotate(-0.7)
        after = p.reconstruct()
        if model == "AE":
            problems = checks.round_trip(m, p, *before, *after, "rotate +a -a")[0]
        else:
            problems = checks.same_points(m, before, after, "rotate +a -a", tol_h=1.0)
        assert not problems, problems
    elif op == "bend":
        k = max(1, p.axis.count // 2)
        p.bend(k, 0.4)
        _valid(m, p, f"AE bend on {name}")
        p.bend(k, -0.4)
        assert not checks.same_points(m, before, p.reconstruct(), "bend +a -a", tol_h=1e-9)
    elif op == "deform":
        q = p.copy().scale(1.15)              # a loop around the same root
        p.deform(q.faces, q.bary)
        rv = p.region_vertices()
        assert checks.iou(rv, q.region_vertices()) >= 0.95
        _valid(m, p, f"Boundary deform on {name}")
    elif op == "interpolate":
        other = p.copy()
        other.translate(dst) if model == "SPE" else other.translate(*dst)
        cls = CLASSES[model]
        mid = cls.interpolate(p, other, 0.5)
        _valid(m, mid, f"{model} interpolate on {name}")
        if model == "Boundary":
            # t = 1 is the end state's loop resampled by arc length: boundary vertices may flip
            assert checks.iou(cls.interpolate(p, other, 1.0).region_vertices(), other.region_vertices()) >= 0.9
        else:
            assert not checks.same_points(m, other.reconstruct(), cls.interpolate(p, other, 1.0).reconstruct(),
                                          "interpolate t=1", tol_h=checks.TOL_H)
    elif op == "group":
        q = p.copy()
        q.translate(dst) if model == "SPE" else q.translate(*dst)
        g = group([p, q])
        out = g.reconstruct()
        parts = [out] if isinstance(out, tuple) and np.ndim(out[0]) == 1 else list(out)
        assert len(parts) >= 1
        for rf, rb in parts:
            assert not checks.points(m, rf, rb, f"{model} group on {name}")
        g.translate(*anchor) if model == "AE" else g.translate(anchor)
        g.rotate(0.3)
        out = g.reconstruct()
        for rf, rb in ([out] if isinstance(out, tuple) and np.ndim(out[0]) == 1 else list(out)):
            assert not checks.points(m, rf, rb, f"{model} group edited on {name}")
    elif op == "transfer":
        tname = MESHES[(MESHES.index(name) + 1) % len(MESHES)]
        t = corpus[tname][0]
        s = inputs.random_point(t, rng, component=int(np.argmax(np.bincount(t.components))))
        tw = inputs.point_near(t, rng, s, 2, 5)
        out = p.transfer(t, s, tw)
        rf, rb = _valid(t, out, f"{model} transfer {name} -> {tname}")
        src, dst_i = out.pairing
        assert len(src) == len(dst_i) and (len(src) == 0 or (src.max() < p.count and dst_i.max() < len(rf)))
        assert len(src) >= 0.9 * p.count          # at most a few points lost at a boundary
    else:
        pytest.fail(f"no test for operation {op!r}")
    assert np.isfinite(h)


def test_corpus_meshes_are_hard_but_valid():
    """One closed manifold piece each, a few thousand faces (coarse)."""
    for name, make in geometry.ALL.items():
        m = SurfaceMesh(*make())
        assert 3000 <= m.n_faces <= 20000, name
        assert len(np.unique(m.components)) == 1, name
        assert (m.opp >= 0).all(), f"{name} has a boundary"


@pytest.mark.parametrize("name", list(defects.DEFECTS))
def test_defects_are_what_they_say(name):
    V, F, desc = defects.DEFECTS[name](1)
    assert V.dtype == np.float64 and F.dtype == np.int64 and F.shape[1] == 3 and desc
    if name in defects.INVALID:
        with pytest.raises(ContactEditError):
            SurfaceMesh(V, F)
    elif not name.startswith("sliver"):          # slivers: refused or accepted
        SurfaceMesh(V, F)


def test_real_hands_skip_without_shared(monkeypatch):
    monkeypatch.setattr(defects, "HANDS", pathlib.Path("/nonexistent/shared/data/hands"))
    assert defects.real_hand("allegro") is None
    assert defects.real_hand_wrapper("allegro") is None
