# SPDX-License-Identifier: GPL-3.0-or-later
"""The written list of inputs that must be refused (issue: robustness).

Each entry names the public entry point, the argument, the bad value and
its category; ``call(seed)`` makes that call on a seeded mesh / patch / rig.
An entry passes when the call raises ContactEditError; it returns =
"bad input accepted", any other exception = a raw exception.  The list is
rendered in docs/robustness.md (``python tests/fuzz/refused.py``).

Categories: dtype/shape, range (index out of range), wrap (-1 must not
index from the end), truncate (0.7 must not become 0), non-finite, bounds
(inverted), option (unknown value), scale (<= 0 or > args.MAX_SCALE), work
(would run or allocate without bound), mesh (an invalid mesh).
"""
import copy
from dataclasses import dataclass

import numpy as np

from contact_edit_ext.contact_edit import (AEPatch, BoundaryPatch, PointCloud, SPEPatch, SurfaceMesh,
                                           convert, sample_band, shortest_path, trace, transport)
from corpus import defects

from . import inputs


@dataclass(frozen=True)
class Refusal:
    entry: str
    argument: str
    value: str
    category: str
    call: object

    @property
    def id(self):
        return f"refused.{self.entry}:{self.argument}={self.value}"


def _m(seed):
    return inputs.mesh(("small_bumpy", "coarse_bumpy")[seed % 2])


def _pts(seed):
    m = _m(seed)
    f, b = inputs.patch_points(m, seed, n=60)
    return m, f, b


def _patch(cls, seed):
    m, f, b = _pts(seed)
    return m, cls.from_points(m, f, b)


def _pack_with(cls, **kw):
    def call(seed):
        m, f, b = _pts(seed)
        f, b = f.copy().astype(float), b.copy()
        if "face" in kw:
            f[3] = kw["face"](m)
        if "bary" in kw:
            b[3] = kw["bary"]
        if "bshape" in kw:
            b = b[:, :2]
        return cls.from_points(m, f, b)
    return call


def _mesh(V=None, F=None):
    def call(seed):
        V0, F0 = defects.base(seed)
        return SurfaceMesh(V0 if V is None else V(V0), F0 if F is None else F(F0))
    return call


def _defect(name):
    return lambda seed: SurfaceMesh(*defects.DEFECTS[name](seed)[:2])


def _dict(cls, mutate):
    def call(seed):
        m, p = _patch(cls, seed)
        d = copy.deepcopy(p.to_dict())
        mutate(d, m)
        q = cls.from_dict(d, m)
        q.reconstruct()
        return q
    return call


def _op(cls, op):
    """``op(patch, mesh)`` on a fresh patch; a refusal must leave the patch as
    it was (else PartialWrite: an edit is atomic)."""
    def call(seed):
        import json
        from contact_edit_ext.contact_edit import ContactEditError
        from .cases import PartialWrite
        m, p = _patch(cls, seed)
        before = json.dumps(p.to_dict(), sort_keys=True)
        try:
            return op(p, m)
        except ContactEditError as e:
            if json.dumps(p.to_dict(), sort_keys=True) != before:
                raise PartialWrite(f"refused ({e!s:.80}) but the patch changed") from None
            raise
    return call


def _solve(**bad):
    def call(seed):
        from contact_edit_ext.solvers import grasp
        rig, random_points = inputs.finger()
        f, b = random_points(rig, 20, seed=seed)
        q, n = rig.points(np.zeros(rig.n_dofs), f, b)
        kw = dict(rig=rig, hand_faces=f, hand_bary=b, target_xyz=q, target_normals=-n, max_iter=20)
        for k, v in bad.items():
            kw[k] = v(kw) if callable(v) else v
        return grasp.solve(**kw)
    return call


def _inverted_rig(seed):
    from contact_edit_ext.solvers import grasp
    rig, random_points = inputs.finger()
    bad = copy.copy(rig)
    bad.lower, bad.upper = rig.upper.copy(), rig.lower.copy()
    f, b = random_points(rig, 20, seed=seed)
    q, n = rig.points(np.zeros(rig.n_dofs), f, b)
    return grasp.solve(bad, f, b, q, -n, max_iter=20)


def _big_cloud_convert(seed):
    m = _m(seed)
    c = PointCloud(m.V)
    return convert(SPEPatch.from_points(c, np.arange(40)), "AE")


def _onto_tiny(seed):
    m, p = _patch(AEPatch, seed)
    t = inputs.tiny_sphere(1e-4)
    return p.transfer(t, (0, np.full(3, 1 / 3)), (5, np.full(3, 1 / 3)))


def _band(**kw):
    def call(seed):
        m = _m(seed)
        c = m.positions([0], [[1 / 3] * 3])
        args = dict(stroke=c, radius=2 * m.mean_edge_length, spacing=0.5 * m.mean_edge_length)
        args.update({k: (v(m) if callable(v) else v) for k, v in kw.items()})
        return sample_band(m.V, m.F, **args)
    return call


def _pt(m, f=0):
    return (f, np.full(3, 1 / 3))


_third = np.full(3, 1 / 3)
R = Refusal
REFUSED = [
    # ---- SurfaceMesh(V, F)
    R("SurfaceMesh", "V", "shape (n, 2)", "dtype/shape", _mesh(V=lambda V: V[:, :2])),
    R("SurfaceMesh", "V", "non-numeric strings", "dtype/shape",
      _mesh(V=lambda V: np.where(V == V[0, 0], "x", V.astype(str)))),
    R("SurfaceMesh", "F", "quads (m, 4)", "dtype/shape", _mesh(F=lambda F: np.column_stack([F, F[:, :1]]))),
    R("SurfaceMesh", "F", "index 0.7", "truncate", _mesh(F=lambda F: np.where(F == F[0, 0], 0.7, F))),
    R("SurfaceMesh", "F", "index -1", "wrap", _mesh(F=lambda F: np.where(F == F[0, 0], -1, F))),
    R("SurfaceMesh", "F", "index n_vertices", "range", _mesh(F=lambda F: np.where(F == F[0, 0], F.max() + 1, F))),
    R("SurfaceMesh", "F", "bool dtype", "dtype/shape", _mesh(F=lambda F: F.astype(bool))),
    R("SurfaceMesh", "V", "NaN", "non-finite", _defect("nan_vertex")),
    R("SurfaceMesh", "V", "inf", "non-finite", _mesh(V=lambda V: np.where(V == V[3, 0], np.inf, V))),
    R("SurfaceMesh", "V", "vertex at 1e308", "non-finite", _defect("huge_vertex")),
    *[R("SurfaceMesh", "F", name.replace("_", " "), "mesh", _defect(name))
      for name in defects.INVALID if name not in ("nan_vertex", "huge_vertex")],
    # ---- surface points (every entry taking (faces, bary); via AEPatch.from_points)
    R("AEPatch.from_points", "faces", "-1", "wrap", _pack_with(AEPatch, face=lambda m: -1)),
    R("AEPatch.from_points", "faces", "0.7", "truncate", _pack_with(AEPatch, face=lambda m: 0.7)),
    R("AEPatch.from_points", "faces", "n_faces", "range", _pack_with(AEPatch, face=lambda m: m.n_faces)),
    R("AEPatch.from_points", "faces", "NaN", "non-finite", _pack_with(AEPatch, face=lambda m: np.nan)),
    R("AEPatch.from_points", "bary", "NaN", "non-finite", _pack_with(AEPatch, bary=[np.nan, 0.5, 0.5])),
    R("AEPatch.from_points", "bary", "negative", "range", _pack_with(AEPatch, bary=[-0.5, 1.0, 0.5])),
    R("AEPatch.from_points", "bary", "sum 3", "range", _pack_with(AEPatch, bary=[1.0, 1.0, 1.0])),
    R("AEPatch.from_points", "bary", "shape (k, 2)", "dtype/shape", _pack_with(AEPatch, bshape=True)),
    R("AEPatch.from_points", "axis", "'x'", "option", lambda s: AEPatch.from_points(*_pts(s), axis="x")),
    R("SPEPatch.from_points", "faces", "-1", "wrap", _pack_with(SPEPatch, face=lambda m: -1)),
    R("SPEPatch.from_points", "faces", "0.7", "truncate", _pack_with(SPEPatch, face=lambda m: 0.7)),
    R("SPEPatch.from_points", "origin", "face n_faces", "range",
      lambda s: SPEPatch.from_points(*_pts(s), origin=(_m(s).n_faces, _third))),
    R("BoundaryPatch.from_points", "faces", "0.7", "truncate", _pack_with(BoundaryPatch, face=lambda m: 0.7)),
    R("BoundaryPatch.from_points", "step", "0", "range", lambda s: BoundaryPatch.from_points(*_pts(s), step=0)),
    R("BoundaryPatch.from_points", "step", "0.7", "truncate", lambda s: BoundaryPatch.from_points(*_pts(s), step=0.7)),
    R("BoundaryPatch.fit", "vertex_mask", "wrong length", "dtype/shape",
      lambda s: BoundaryPatch.fit(_m(s), np.ones(5, bool))),
    # ---- operations
    R("AEPatch.rotate", "angle", "NaN", "non-finite", _op(AEPatch, lambda p, m: p.rotate(np.nan))),
    R("AEPatch.rotate", "angle", "'a'", "dtype/shape", _op(AEPatch, lambda p, m: p.rotate("a"))),
    R("AEPatch.bend", "k", "-1", "wrap", _op(AEPatch, lambda p, m: p.bend(-1, 0.1))),
    R("AEPatch.bend", "k", "1.7", "truncate", _op(AEPatch, lambda p, m: p.bend(1.7, 0.1))),
    R("AEPatch.bend", "angle", "inf", "non-finite", _op(AEPatch, lambda p, m: p.bend(1, np.inf))),
    R("AEPatch.translate", "face", "-1", "wrap", _op(AEPatch, lambda p, m: p.translate(-1, _third))),
    R("AEPatch.translate", "bary", "NaN", "non-finite", _op(AEPatch, lambda p, m: p.translate(0, [np.nan] * 3))),
    R("AEPatch.transfer", "radial_scale", "0", "scale",
      _op(AEPatch, lambda p, m: p.transfer(m, _pt(m), _pt(m, 9), radial_scale=0))),
    R("AEPatch.transfer", "radial_scale", "-1", "scale",
      _op(AEPatch, lambda p, m: p.transfer(m, _pt(m), _pt(m, 9), radial_scale=-1))),
    R("AEPatch.transfer", "axis_scale", "1e6", "scale",
      _op(AEPatch, lambda p, m: p.transfer(m, _pt(m), _pt(m, 9), axis_scale=1e6))),
    R("AEPatch.transfer", "radial_scale", "NaN", "non-finite",
      _op(AEPatch, lambda p, m: p.transfer(m, _pt(m), _pt(m, 9), radial_scale=np.nan))),
    R("AEPatch.transfer", "mirror", "'yes'", "dtype/shape",
      _op(AEPatch, lambda p, m: p.transfer(m, _pt(m), _pt(m, 9), mirror="yes"))),
    R("AEPatch.transfer", "target", "a tiny sphere", "work", _onto_tiny),
    R("AEPatch.transfer", "start", "face -1", "wrap", _op(AEPatch, lambda p, m: p.transfer(m, _pt(m, -1), _pt(m, 9)))),
    R("AEPatch.interpolate", "t", "NaN", "non-finite",
      _op(AEPatch, lambda p, m: AEPatch.interpolate(p, p.copy().rotate(0.3), np.nan))),
    R("SPEPatch.rotate", "angle", "NaN", "non-finite", _op(SPEPatch, lambda p, m: p.rotate(np.nan))),
    R("SPEPatch.translate", "point", "face 0.7", "truncate", _op(SPEPatch, lambda p, m: p.translate((0.7, _third)))),
    R("SPEPatch.transfer", "radial_scale", "1e6", "scale",
      _op(SPEPatch, lambda p, m: p.transfer(m, _pt(m), _pt(m, 9), radial_scale=1e6))),
    R("SPEPatch.transfer", "radial_scale", "0", "scale",
      _op(SPEPatch, lambda p, m: p.transfer(m, _pt(m), _pt(m, 9), radial_scale=0))),
    R("BoundaryPatch.translate", "face", "n_faces", "range",
      _op(BoundaryPatch, lambda p, m: p.translate(m.n_faces, _third))),
    R("BoundaryPatch.scale", "s", "0", "scale", _op(BoundaryPatch, lambda p, m: p.scale(0))),
    R("BoundaryPatch.scale", "s", "1e6", "scale", _op(BoundaryPatch, lambda p, m: p.scale(1e6))),
    R("BoundaryPatch.scale", "s", "NaN", "non-finite", _op(BoundaryPatch, lambda p, m: p.scale(np.nan))),
    R("BoundaryPatch.move_point", "i", "-1", "wrap", _op(BoundaryPatch, lambda p, m: p.move_point(-1, 0, _third))),
    R("BoundaryPatch.move_point", "i", "0.7", "truncate",
      _op(BoundaryPatch, lambda p, m: p.move_point(0.7, 0, _third))),
    R("convert", "model", "'XYZ'", "option", _op(AEPatch, lambda p, m: convert(p, "XYZ"))),
    R("convert", "patch", "a point-cloud SPE patch -> AE", "dtype/shape", _big_cloud_convert),
    # ---- geodesics
    R("trace", "lengths", "1e12", "work", lambda s: trace(_m(s), [0], _third[None], [_m(s).face_frames[0][0]], [1e12])),
    R("trace", "dirs", "NaN", "non-finite", lambda s: trace(_m(s), [0], _third[None], [[np.nan] * 3], [1.0])),
    R("trace", "faces", "-1", "wrap", lambda s: trace(_m(s), [-1], _third[None], [_m(s).face_frames[0][0]], [0.1])),
    R("shortest_path", "a", "face 0.7", "truncate", lambda s: shortest_path(_m(s), (0.7, _third), (40, _third))),
    R("shortest_path", "b", "bary NaN", "non-finite", lambda s: shortest_path(_m(s), (0, _third), (40, [np.nan] * 3))),
    R("transport", "direction", "zero", "range", lambda s: transport(_m(s), (0, _third), np.zeros(3), (40, _third))),
    R("transport", "direction", "NaN", "non-finite",
      lambda s: transport(_m(s), (0, _third), [np.nan] * 3, (40, _third))),
    # ---- sampling
    R("sample_band", "spacing", "1e-6 (millions of points)", "work", _band(spacing=lambda m: 1e-6)),
    R("sample_band", "radius", "0", "range", _band(radius=0.0)),
    R("sample_band", "radius", "NaN", "non-finite", _band(radius=np.nan)),
    R("sample_band", "stroke", "NaN", "non-finite", _band(stroke=np.full((2, 3), np.nan))),
    R("sample_band", "stroke", "shape (k, 2)", "dtype/shape", _band(stroke=np.zeros((2, 2)))),
    R("sample_band", "max_points", "0.7", "truncate", _band(max_points=2.7)),
    R("PointCloud", "P", "NaN", "non-finite",
      lambda s: PointCloud(np.where(_m(s).V == _m(s).V[0, 0], np.nan, _m(s).V))),
    # ---- stored patches (from_dict, then reconstruct)
    R("AEPatch.from_dict", "points.r", "NaN", "non-finite",
      _dict(AEPatch, lambda d, m: d["points"]["r"].__setitem__(0, float("nan")))),
    R("AEPatch.from_dict", "points.r", "1e12", "work",
      _dict(AEPatch, lambda d, m: d["points"]["r"].__setitem__(0, 1e12))),
    R("AEPatch.from_dict", "axis.lengths", "1e12", "work",
      _dict(AEPatch, lambda d, m: d["axis"]["lengths"].__setitem__(0, 1e12))),
    R("AEPatch.from_dict", "points.axis_index", "-1", "wrap",
      _dict(AEPatch, lambda d, m: d["points"]["axis_index"].__setitem__(0, -1))),
    R("AEPatch.from_dict", "points.axis_index", "0.7", "truncate",
      _dict(AEPatch, lambda d, m: d["points"]["axis_index"].__setitem__(0, 0.7))),
    R("AEPatch.from_dict", "axis.start_face", "n_faces", "range",
      _dict(AEPatch, lambda d, m: d["axis"].__setitem__("start_face", m.n_faces))),
    R("AEPatch.from_dict", "points", "missing", "dtype/shape", _dict(AEPatch, lambda d, m: d.pop("points"))),
    R("AEPatch.from_dict", "pairing", "past the end", "range",
      _dict(AEPatch, lambda d, m: d.__setitem__("pairing", [[0, 10 ** 6], [0, 1]]))),
    R("SPEPatch.from_dict", "r", "NaN", "non-finite",
      _dict(SPEPatch, lambda d, m: d["r"].__setitem__(0, float("nan")))),
    R("SPEPatch.from_dict", "r", "1e12", "work", _dict(SPEPatch, lambda d, m: d["r"].__setitem__(0, 1e12))),
    R("SPEPatch.from_dict", "origin", "missing", "dtype/shape", _dict(SPEPatch, lambda d, m: d.pop("origin"))),
    R("SPEPatch.from_dict", "crossing", "index past the end", "range",
      _dict(SPEPatch, lambda d, m: d.__setitem__("crossing", [10 ** 6]))),
    R("SPEPatch.from_dict", "theta", "strings", "dtype/shape",
      _dict(SPEPatch, lambda d, m: d.__setitem__("theta", ["a"] * len(d["r"])))),
    R("BoundaryPatch.from_dict", "faces", "-1", "wrap",
      _dict(BoundaryPatch, lambda d, m: d["faces"].__setitem__(0, -1))),
    R("BoundaryPatch.from_dict", "root", "missing", "dtype/shape", _dict(BoundaryPatch, lambda d, m: d.pop("root"))),
    R("BoundaryPatch.from_dict", "step", "0.7", "truncate",
      _dict(BoundaryPatch, lambda d, m: d.__setitem__("step", 0.7))),
    # ---- grasp.solve
    R("grasp.solve", "rig bounds", "inverted", "bounds", _inverted_rig),
    R("grasp.solve", "locked", "[-1]", "wrap", _solve(locked=[-1])),
    R("grasp.solve", "locked", "[0.7]", "truncate", _solve(locked=[0.7])),
    R("grasp.solve", "locked", "[n_dofs]", "range", _solve(locked=lambda kw: [kw["rig"].n_dofs])),
    R("grasp.solve", "max_iter", "-5", "range", _solve(max_iter=-5)),
    R("grasp.solve", "max_iter", "2.5", "truncate", _solve(max_iter=2.5)),
    R("grasp.solve", "gradient", "'bogus'", "option", _solve(gradient="bogus")),
    R("grasp.solve", "method", "'GD'", "option", _solve(method="GD")),
    R("grasp.solve", "target_xyz", "1e200", "non-finite", _solve(target_xyz=lambda kw: kw["target_xyz"] + 1e200)),
    R("grasp.solve", "target_xyz", "NaN", "non-finite",
      _solve(target_xyz=lambda kw: np.full_like(kw["target_xyz"], np.nan))),
    R("grasp.solve", "target_normals", "shape (k, 2)", "dtype/shape",
      _solve(target_normals=lambda kw: kw["target_normals"][:, :2])),
    R("grasp.solve", "weights", "distance -1", "range", _solve(weights={"distance": -1.0})),
    R("grasp.solve", "theta0", "NaN", "non-finite", _solve(theta0=lambda kw: np.full(kw["rig"].n_dofs, np.nan))),
    R("grasp.solve", "theta0", "wrong length", "dtype/shape", _solve(theta0=np.zeros(2))),
    R("grasp.solve", "length_unit", "0", "range", _solve(length_unit=0.0)),
    R("grasp.solve", "fd_step", "-1", "range", _solve(fd_step=-1.0, gradient="forward")),
    R("grasp.solve", "hand_faces", "-1", "wrap",
      _solve(hand_faces=lambda kw: np.where(np.arange(len(kw["hand_faces"])) == 0, -1, kw["hand_faces"]))),
]
BY_ID = {r.id: r for r in REFUSED}
assert len(BY_ID) == len(REFUSED), "refused-list ids must be unique"


def markdown():
    """The list as a Markdown table (docs/robustness.md)."""
    rows = ["| entry | argument | bad value | category |", "|---|---|---|---|"]
    rows += [f"| `{r.entry}` | `{r.argument}` | {r.value} | {r.category} |" for r in REFUSED]
    return "\n".join(rows)


if __name__ == "__main__":
    print(markdown())
