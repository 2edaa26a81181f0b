# SPDX-License-Identifier: GPL-3.0-or-later
"""Fuzz classes on the other public entries: sample_band, shortest_path,
transport, trace, grasp.solve and from_dict on corrupted dicts."""
import numpy as np

from contact_edit_ext.contact_edit import (ContactEditError, sample_band, shortest_path, tangent, trace,
                                           transport)

from . import checks, inputs
from .base import MODELS, _pack, _rec, _setup
from .mutate import corrupt_dict


def band(seed):
    m = inputs.mesh(inputs.pick_mesh(seed))
    rng = np.random.default_rng(seed)
    h = m.mean_edge_length
    p = inputs.random_point(m, rng)
    q = inputs.point_near(m, rng, p, 2, 10)
    S = m.positions([p[0], q[0]], [p[1], q[1]])
    S = np.linspace(S[0], S[1], int(rng.integers(1, 6)))
    radius = float(rng.uniform(0.5, 4)) * h
    spacing = float(rng.uniform(0.2, 1.5)) * h
    pts = sample_band(m.V, m.F, S, radius, spacing, seed=seed)
    out = checks.points(m, pts.faces, pts.bary, "sample_band")
    if not out:
        from scipy.spatial import cKDTree
        dense = np.vstack([np.linspace(S[i], S[i + 1], 200) for i in range(len(S) - 1)]) if len(S) > 1 else S
        d = cKDTree(dense).query(m.positions(pts.faces, pts.bary))[0]
        seg = np.linalg.norm(S[1] - S[0]) / 200 if len(S) > 1 else 0.0
        if d.max() > radius + seg + 1e-9 * h:
            out.append(f"sample_band: a point {d.max() / h:.3g} h from the stroke (radius {radius / h:.3g} h)")
    return out


def path(seed):
    m = inputs.mesh(inputs.pick_mesh(seed))
    rng = np.random.default_rng(seed)
    comp = int(np.argmax(np.bincount(m.components)))
    a = inputs.random_point(m, rng, comp)
    b = inputs.point_near(m, rng, a, 1, 12)
    g = shortest_path(m, a, b)
    h = m.mean_edge_length
    out = checks.finite("shortest_path", g.points, g.length, g.error)
    if out:
        return out
    pa, pb = m.positions([a[0]], [a[1]])[0], m.positions([b[0]], [b[1]])[0]
    if g.length < np.linalg.norm(pb - pa) * (1 - 1e-9):
        out.append(f"shortest_path: length {g.length / h:.3g} h shorter than the chord")
    if np.linalg.norm(g.points[-1] - pb) > checks.TOL_H * h:
        out.append(f"shortest_path: ends {np.linalg.norm(g.points[-1] - pb) / h:.3g} h from b")
    if g.seg_faces.min() < 0 or g.seg_faces.max() >= m.n_faces:
        out.append("shortest_path: segment face out of range")
    return out


def transport_case(seed):
    m = inputs.mesh(inputs.pick_mesh(seed))
    rng = np.random.default_rng(seed)
    comp = int(np.argmax(np.bincount(m.components)))
    a = inputs.random_point(m, rng, comp)
    b = inputs.point_near(m, rng, a, 1, 15)
    f0, b0, d0 = tangent.project_direction(m, [a[0]], a[1][None], rng.normal(size=(1, 3)))
    f, bb, d = transport(m, (int(f0[0]), b0[0]), d0[0], b)
    out = checks.points(m, np.atleast_1d(f).astype(np.int64), np.atleast_2d(bb), "transport")
    d = np.asarray(d, float).reshape(-1)
    if not np.isfinite(d).all() or abs(np.linalg.norm(d) - 1) > 1e-6:
        out.append("transport: direction not a unit vector")
    elif abs(d @ m.face_normals[int(np.atleast_1d(f)[0])]) > 1e-6:
        out.append("transport: direction not tangent")
    return out


def trace_case(seed):
    m = inputs.mesh(inputs.pick_mesh(seed))
    rng = np.random.default_rng(seed)
    k = 50
    f = rng.integers(0, m.n_faces, k)
    b = rng.dirichlet([1, 1, 1], k)
    f, b, d = tangent.project_direction(m, f, b, rng.normal(size=(k, 3)))
    L = rng.uniform(0, 20, k) * m.mean_edge_length
    res = trace(m, f, b, d, L)
    out = checks.points(m, res.faces, res.bary, "trace") + checks.finite("trace dirs", res.dirs)
    if not out and (res.length > L * (1 + 1e-6) + 1e-6 * m.mean_edge_length).any():
        out.append("trace: travelled longer than asked")
    return out


def grasp_solve(seed):
    from contact_edit_ext.solvers import grasp
    rig, random_points = inputs.finger()
    rng = np.random.default_rng(seed)
    f, b = random_points(rig, int(rng.integers(5, 60)), seed=seed)
    th = rig.lower + (rig.upper - rig.lower) * rng.uniform(0.3, 0.7, rig.n_dofs)
    q, n = rig.points(th, f, b)
    q = q + rng.normal(scale=0.002, size=q.shape)
    method = grasp.METHODS[seed % len(grasp.METHODS)]
    r = grasp.solve(rig, f, b, q, -n, method=method, max_iter=60)
    out = checks.finite("grasp theta", r.theta) + checks.finite("grasp objective", list(r.objective.values()))
    if not out and ((r.theta < rig.lower - 1e-9).any() or (r.theta > rig.upper + 1e-9).any()):
        out.append(f"grasp ({method}): theta outside its bounds")
    return out


def grasp_args(seed):
    """grasp.solve with unusual but valid arguments: a bool lock mask,
    per-point weights with zeros, a prior away from the rest pose, a start
    outside the bounds (clipped), a tiny length unit, forward gradients.
    The pose must be finite, within the bounds, locked DOFs kept."""
    from contact_edit_ext.solvers import grasp
    rig, random_points = inputs.finger()
    rng = np.random.default_rng(seed)
    k = int(rng.integers(3, 40))
    f, b = random_points(rig, k, seed=seed)
    th = rig.lower + (rig.upper - rig.lower) * rng.uniform(0.2, 0.8, rig.n_dofs)
    q, n = rig.points(th, f, b)
    lock = rng.random(rig.n_dofs) < 0.3
    lock[int(rng.integers(rig.n_dofs))] = False
    w = rng.uniform(0, 2, k)
    w[rng.random(k) < 0.3] = 0.0
    theta0 = np.clip(th + rng.normal(scale=0.5, size=rig.n_dofs), rig.lower, rig.upper)
    kw = dict(locked=lock, weights={"distance": w, "normal": float(rng.uniform(0, 2)),
                                    "prior": float(rng.uniform(0, 5))},
              prior=np.clip(th + rng.normal(scale=0.2, size=rig.n_dofs), rig.lower, rig.upper),
              theta0=theta0, method=grasp.METHODS[seed % len(grasp.METHODS)], max_iter=40,
              length_unit=float(10 ** rng.uniform(-4, 0)))
    if seed % 3 == 0 and kw["method"].startswith("LD_"):
        kw["gradient"] = "forward"
    r = grasp.solve(rig, f, b, q, -n, **kw)
    out = checks.finite("grasp theta", r.theta) + checks.finite("grasp objective", list(r.objective.values()))
    if out:
        return out
    if (r.theta < rig.lower - 1e-9).any() or (r.theta > rig.upper + 1e-9).any():
        out.append(f"grasp ({kw['method']}): theta outside its bounds")
    if not np.array_equal(r.theta[lock], theta0[lock]):
        out.append(f"grasp ({kw['method']}): a locked DOF moved")
    return out


def dict_corrupt(seed):
    model = ("ae", "spe", "boundary")[seed % 3]
    m, f, b, rng = _setup(seed // 3, names=["small_bumpy"])
    p = _pack(MODELS[model], m, f, b)
    d, how = corrupt_dict(p.to_dict(), rng, m)
    try:
        q = MODELS[model].from_dict(d, m)
    except ContactEditError:
        return []
    return _rec(m, q, f"{model} from_dict after {how}")[1]
