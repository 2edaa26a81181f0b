# SPDX-License-Identifier: GPL-3.0-or-later
"""Fuzz classes on meshes: SurfaceMesh on every defect class, from_soup,
repaired (with its report and point mapping), the real hands' soups, and
randomly damaged meshes."""
import numpy as np

from contact_edit_ext.contact_edit import AEPatch, ContactEditError, SurfaceMesh
from corpus import defects

from . import checks, inputs
from .base import AcceptedBad
from .mutate import fuzz_mesh


def _defect(seed):
    names = list(defects.DEFECTS)
    name = names[seed % len(names)]
    V, F, desc = defects.DEFECTS[name](seed // len(names))
    return name, V, F, desc


def mesh_defect(seed):
    name, V, F, desc = _defect(seed)
    try:
        m = SurfaceMesh(V, F)
    except ContactEditError:
        if name in defects.INVALID:
            return []
        raise
    if name in defects.INVALID:
        raise AcceptedBad(f"SurfaceMesh accepted {name}: {desc}")
    return checks.finite("mean_edge_length", m.mean_edge_length) + _one_pack(m, seed)


def _one_pack(m, seed):
    f, b = inputs.patch_points(m, seed, n=60)
    p = AEPatch.from_points(m, f, b)
    rf, rb = p.reconstruct()
    return checks.round_trip(m, p, f, b, rf, rb)[0] + checks.pack_quality(p, len(f))


def mesh_from_soup(seed):
    name, V, F, desc = _defect(seed)
    tol = (0.0, 1e-9, 1e-6)[seed % 3]
    m, vmap = SurfaceMesh.from_soup(V, F, tol=tol)
    vmap = np.asarray(vmap)
    out = []
    if vmap.shape != (len(V),) or vmap.max() >= m.n_vertices or vmap.min() < -1:
        out.append(f"from_soup vertex_map out of range for {name}")
    return out + _one_pack(m, seed)


def mesh_repaired(seed):
    """SurfaceMesh.repaired on every defect class: the input arrays are not
    changed, the report lists the changes, the result is within 0.5 h of the
    input surface, points on kept faces mapped from the input
    (repair.map_to_repaired) land within 0.1 h of where they were, and a
    patch packs on it."""
    import igl
    from contact_edit_ext.contact_edit.repair import map_to_repaired
    name, V, F, desc = _defect(seed)
    V0, F0 = V.copy(), F.copy()
    m = SurfaceMesh.repaired(V, F)
    out = []
    if not (np.array_equal(V, V0, equal_nan=True) and np.array_equal(F, F0)):
        out.append("repaired() changed its input arrays")
    for attr in ("repair_report", "vertex_map", "face_map"):
        if getattr(m, attr, None) is None:
            out.append(f"repaired mesh has no {attr}")
    if out:
        return out
    rep = m.repair_report
    if not rep or not all(isinstance(r, dict) and r.get("kind") and r.get("message") for r in rep):
        out.append(f"repair report of {name} lists no change (or entries without kind/message): {rep!r:.120}")
    fm = np.asarray(m.face_map)
    if fm.shape != (m.n_faces,) or fm.min() < 0 or fm.max() >= len(F):
        out.append("face_map out of range")
    vm = np.asarray(m.vertex_map)
    if vm.shape != (len(V),) or vm.min() < -1 or vm.max() >= m.n_vertices:
        out.append("vertex_map out of range")
    h = m.mean_edge_length
    ok = np.isfinite(V).all(axis=1) & (np.abs(V) < 1e100).all(axis=1)
    good = np.flatnonzero(ok[F].all(axis=1) & (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0]))
    if len(good):
        d2, _, _ = igl.point_mesh_squared_distance(m.V, V, F[good])
        if np.sqrt(d2).max() / h > 0.5:
            out.append(f"repaired vertices {np.sqrt(d2).max() / h:.3g} h from the input surface (> 0.5 h)")
        rng = np.random.default_rng(seed)
        kept = np.intersect1d(good, fm)          # faces the repair kept (welded, reoriented...)
        pf = rng.choice(kept, min(200, len(kept)), replace=False)
        pb = rng.dirichlet([1, 1, 1], len(pf))
        P = np.einsum("ki,kij->kj", pb, V[F[pf]])
        near = np.ones(len(pf), bool)
        rf, rb = map_to_repaired(m, V, F, pf, pb)
        out += checks.points(m, rf, rb, "map_to_repaired")
        if not out and near.any():
            e = np.linalg.norm(m.positions(rf, rb) - P[near], axis=1) / h
            if e.max() > 0.1:
                out.append(f"map_to_repaired: a point lands {e.max():.3g} h from where it was (> 0.1 h)")
    return out + _one_pack(m, seed)


def mesh_real_hand(seed):
    """The raw soup of a real robot hand's parts through from_soup and
    repaired (skipped - ok - without ../shared)."""
    names = list(defects.HAND_FILES)
    got = defects.real_hand(names[seed % len(names)])
    if got is None:
        return []
    V, F, desc = got
    if seed % 2:
        m = SurfaceMesh.repaired(V, F)
    else:
        m, _ = SurfaceMesh.from_soup(V, F, tol=1e-9)
    return _one_pack(m, seed)


def mesh_fuzzed(seed):
    V, F, how = fuzz_mesh(seed)
    try:
        m = SurfaceMesh(V, F)
    except ContactEditError:
        return []
    return _one_pack(m, seed)
