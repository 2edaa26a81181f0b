# SPDX-License-Identifier: GPL-3.0-or-later
"""Fuzz classes on the three contact models: pack, dict round trip,
translate, rotate, bend, transfer (onto other meshes, onto itself, with
extreme scales), interpolate, scale, explicit axes, conversion, point
clouds, and two-loop Boundary areas."""
import json

import numpy as np

from contact_edit_ext.contact_edit import (AEPatch, BoundaryPatch, PointCloud, SPEPatch, convert,
                                           tangent, trace)

from . import checks, inputs
from .base import MODELS, _anchor, _model_round_trip, _pack, _rec, _setup, atomic


def make_pack(model):
    def case(seed):
        m, f, b, _ = _setup(seed)
        p = _pack(MODELS[model], m, f, b)
        (rf, rb), out = _rec(m, p, f"{model} reconstruct")
        if out:
            return out
        return _model_round_trip(m, p, f, b, rf, rb) + checks.pack_quality(p, len(f))
    return case


def make_dict(model):
    def case(seed):
        m, f, b, _ = _setup(seed)
        p = _pack(MODELS[model], m, f, b)
        a = p.reconstruct()
        q = MODELS[model].from_dict(json.loads(json.dumps(p.to_dict())), m)
        out = checks.same_points(m, a, q.reconstruct(), f"{model} dict round trip", tol_h=1e-9)
        for flag in ("missed", "pack_error"):
            x, y = getattr(p, flag, None), getattr(q, flag, None)
            if x is not None and (y is None or not np.array_equal(np.asarray(x), np.asarray(y))):
                out.append(f"{model} dict round trip lost '{flag}'")
        return out
    return case


def make_translate(model):
    def case(seed):
        m, f, b, rng = _setup(seed)
        p = _pack(MODELS[model], m, f, b)
        src = _anchor(p)
        dst = inputs.point_near(m, rng, src, 1, 12)
        n0 = len(p.region_vertices()) if model == "boundary" else 0
        if model == "spe":
            atomic(p, p.translate, dst)
        else:
            atomic(p, p.translate, *dst)
        (rf, rb), out = _rec(m, p, f"{model} translate")
        a = _anchor(p)
        h = m.mean_edge_length
        if not out and model == "boundary":
            n1 = len(p.region_vertices())       # not rigid on curved meshes, but never a leak
            if not n0 / 3 <= n1 <= 3 * n0:
                out.append(f"boundary translate: the area went from {n0} to {n1} vertices")
        if not out and model != "boundary":
            d = np.linalg.norm(m.positions([a[0]], [a[1]]) - m.positions([dst[0]], [dst[1]])) / h
            if d > 1e-6:
                out.append(f"{model} translate: anchor {d:.3g} h from the target")
        return out
    return case


def make_rotate(model):
    def case(seed):
        m, f, b, rng = _setup(seed)
        p = _pack(MODELS[model], m, f, b)
        a0 = p.reconstruct()
        ang = float(rng.uniform(-np.pi, np.pi))
        atomic(p, p.rotate, ang)
        (rf, rb), out = _rec(m, p, f"{model} rotate")
        atomic(p, p.rotate, -ang)
        back = p.reconstruct()
        if isinstance(p, AEPatch):
            return out + checks.round_trip(m, p, *a0, *back, f"{model} rotate +a -a")[0]
        return out + checks.spe_round_trip(m, p, f, b, *back, f"{model} rotate +a -a")
    return case


def ae_bend(seed):
    m, f, b, rng = _setup(seed)
    p = AEPatch.from_points(m, f, b)
    if p.axis.count < 3:
        return []
    a0 = p.reconstruct()
    k = int(rng.integers(1, p.axis.count - 1))
    ang = float(rng.uniform(-0.8, 0.8))
    atomic(p, p.bend, k, ang)
    _, out = _rec(m, p, "ae bend")
    atomic(p, p.bend, k, -ang)
    return out + checks.same_points(m, a0, p.reconstruct(), "ae bend +a -a", tol_h=1e-9)


def make_transfer(model):
    def case(seed):
        m, f, b, rng = _setup(seed)
        p = _pack(MODELS[model], m, f, b)
        tname = inputs.pick_mesh(seed // 7 + 1)
        t = inputs.mesh(tname)
        s = inputs.random_point(t, rng, component=int(np.argmax(np.bincount(t.components))))
        tw = inputs.point_near(t, rng, s, 1, 6)
        kw = dict(mirror=bool(rng.integers(2)), radial_scale=float(rng.uniform(0.5, 2)))
        if model == "ae":
            kw["axis_scale"] = float(rng.uniform(0.5, 2))
        out_p = p.transfer(t, s, tw, **kw)
        (rf, rb), out = _rec(t, out_p, f"{model} transfer")
        pr = getattr(out_p, "pairing", None)
        if pr is not None and len(pr[0]):
            if np.asarray(pr[0]).max() >= p.count or np.asarray(pr[1]).max() >= len(rf):
                out.append(f"{model} transfer: pairing indices past the end")
        return out
    return case


def transfer_self(seed):
    """AE/SPE transfer onto the patch's own mesh at its own anchor, toward
    the point 1.5 h along its own direction, unmirrored, scale 1: the same
    points back (within 0.05 h or flagged)."""
    model = ("ae", "spe")[seed % 2]
    m, f, b, _ = _setup(seed // 2)
    p = _pack(MODELS[model], m, f, b)
    h = m.mean_edge_length
    if model == "ae":
        a = (p.axis.start_face, p.axis.start_bary)
        d = p.start_direction()
    else:
        a, d = p.origin, p.ref_dir
    f0, b0, d0 = tangent.project_direction(m, [a[0]], np.asarray(a[1])[None], np.asarray(d)[None])
    res = trace(m, f0, b0, d0, [1.5 * h])
    if res.hit_boundary[0]:
        return []
    q = p.transfer(m, a, (int(res.faces[0]), res.bary[0]), mirror=False)
    before, after = p.reconstruct(), q.reconstruct()
    if model == "ae":
        return checks.round_trip(m, q, *before, *after, "ae transfer onto itself")[0]
    # SPE reconstructs vertices: a direction equal to round-off may pick a neighbour vertex
    return checks.spe_round_trip(m, q, f, b, *after, "spe transfer onto itself")


def transfer_extreme(seed):
    """AE/SPE transfer with log-uniform scales in [1e-3, 1e3] onto a corpus
    mesh or a sphere of radius 1e-4..1: bounded work (refused or done, never
    a hang), and valid points when done."""
    m, f, b, rng = _setup(seed, names=["small_bumpy", "coarse_bumpy", "genus4"])
    model = ("ae", "spe")[seed % 2]
    p = _pack(MODELS[model], m, f, b)
    t = inputs.tiny_sphere(float(10 ** rng.uniform(-4, 0))) if rng.random() < 0.5 else \
        inputs.mesh(inputs.pick_mesh(seed // 2, list(inputs.HARD)))
    s = inputs.random_point(t, rng, component=0)
    tw = inputs.point_near(t, rng, s, 1, 4)
    kw = dict(radial_scale=float(10 ** rng.uniform(-3, 3)))
    if model == "ae":
        kw["axis_scale"] = float(10 ** rng.uniform(-3, 3))
    out = p.transfer(t, s, tw, **kw)
    return _rec(t, out, f"{model} transfer {kw}")[1]


def make_interpolate(model):
    def case(seed):
        m, f, b, rng = _setup(seed)
        cls = MODELS[model]
        a = _pack(cls, m, f, b)
        bb = a.copy()
        dst = inputs.point_near(m, rng, _anchor(a), 1, 6)
        if model == "spe":
            bb.translate(dst)
        else:
            bb.translate(*dst)
        if model != "boundary":
            bb.rotate(float(rng.uniform(-1, 1)))
        t = float(rng.uniform(0, 1))
        mid = cls.interpolate(a, bb, t)
        _, out = _rec(m, mid, f"{model} interpolate t={t:.3f}")
        for t_end, ref in ((0.0, a), (1.0, bb)):
            e = cls.interpolate(a, bb, t_end)
            if model == "boundary":      # loops are resampled: compare the areas
                j = checks.iou(ref.region_vertices(), e.region_vertices())
                if j < 0.9:             # resampled by arc length: boundary vertices may flip
                    out.append(f"boundary interpolate t={t_end:g}: area IoU {j:.3f} with the end state")
                continue
            out += checks.same_points(m, ref.reconstruct(), e.reconstruct(),
                                      f"{model} interpolate t={t_end:g}", tol_h=checks.TOL_H)
        return out
    return case


def boundary_scale(seed):
    m, f, b, rng = _setup(seed)
    p = BoundaryPatch.from_points(m, f, b)
    atomic(p, p.scale, float(rng.uniform(0.5, 1.5)))
    return _rec(m, p, "boundary scale")[1]


def ae_axis(seed):
    m, f, b, rng = _setup(seed)
    i, j = rng.choice(len(f), 2, replace=False)
    p = AEPatch.from_points(m, f, b, axis=[(f[i], b[i]), (f[j], b[j])])
    (rf, rb), out = _rec(m, p, "ae explicit axis")
    return out or checks.round_trip(m, p, f, b, rf, rb)[0]


def make_convert(src, dst):
    def case(seed):
        m, f, b, _ = _setup(seed)
        p = _pack(MODELS[src], m, f, b)
        q = convert(p, {"ae": "AE", "spe": "SPE", "boundary": "Boundary"}[dst])
        return _rec(m, q, f"convert {src} -> {dst}")[1]
    return case


def _cloud(seed):
    m = inputs.mesh(inputs.pick_mesh(seed, ["small_bumpy", "coarse_bumpy"]))
    c = PointCloud(m.V)
    rng = np.random.default_rng(seed)
    i0 = int(rng.integers(c.n_points))
    idx = np.argsort(np.linalg.norm(c.P - c.P[i0], axis=1))[:int(rng.integers(30, 120))]
    return c, idx


def cloud_spe(seed):
    c, idx = _cloud(seed)
    p = SPEPatch.from_points(c, idx)
    out = p.reconstruct()
    out = np.asarray(out[0] if isinstance(out, tuple) else out)
    if out.ndim != 1 or (len(out) and (out.min() < 0 or out.max() >= c.n_points)):
        return ["cloud SPE reconstruct: indices out of range"]
    return []


def make_group(model):
    """Two patches of one model grouped (convert.group): reconstruct,
    translate, rotate (+a then -a), and for AE bend and transfer; every
    output valid, the rotation undone within 0.05 h (AE) or the SPE
    neighbourhood, the group's own per-point flags consistent."""
    from contact_edit_ext.contact_edit import group

    def parts(out):
        return [out] if isinstance(out, tuple) and np.ndim(out[0]) == 1 else list(out)

    def case(seed):
        m, f, b, rng = _setup(seed)
        cls = MODELS[model]
        p = _pack(cls, m, f, b)
        f2, b2 = inputs.patch_points(m, seed + 500, n=50)
        q = _pack(cls, m, f2, b2)
        g = group([p, q])
        out = []
        before = parts(g.reconstruct())
        for rf, rb in before:
            out += checks.points(m, rf, rb, f"{model} group")
        anchor = _anchor(p)
        dst = inputs.point_near(m, rng, anchor, 1, 5)
        ang = float(rng.uniform(-2, 2))
        g.rotate(ang)
        g.rotate(-ang)
        after = parts(g.reconstruct())
        if model == "ae":
            out += checks.round_trip(m, g, *before[0], *after[0], "ae group rotate +a -a")[0]
            n = g.count
            for flag in ("missed", "pack_error"):
                v = getattr(g, flag, None)
                if v is not None and np.shape(v) != (n,):
                    out.append(f"ae group {flag} has shape {np.shape(v)}, expected ({n},)")
            g.bend(1, 0.2) if g.axis.count > 2 else None
        else:
            out += checks.spe_round_trip(m, p, f, b, *after[0], "spe group rotate +a -a")
        g.translate(*dst) if model == "ae" else g.translate(dst)
        for rf, rb in parts(g.reconstruct()):
            out += checks.points(m, rf, rb, f"{model} group translated")
        if model == "ae":
            t = inputs.mesh(inputs.pick_mesh(seed // 3 + 1, list(inputs.HARD)))
            s = inputs.random_point(t, rng, component=0)
            tr = g.transfer(t, s, inputs.point_near(t, rng, s, 1, 4))
            rec = tr.reconstruct()
            for rf, rb in parts(rec):
                out += checks.points(t, rf, rb, "ae group transfer")
        return out
    return case


def cloud_ops(seed):
    """SPE on a point cloud: translate, rotate, transfer onto a mesh (and a
    mesh patch onto the cloud); indices in range, points valid."""
    c, idx = _cloud(seed)
    rng = np.random.default_rng(seed)
    p = SPEPatch.from_points(c, idx)
    op = seed % 3
    if op == 0:
        p.translate(int(rng.integers(c.n_points)))
        out = p.reconstruct()
    elif op == 1:
        p.rotate(float(rng.uniform(-3, 3)))
        out = p.reconstruct()
    else:
        t = inputs.mesh(inputs.pick_mesh(seed // 3, list(inputs.HARD)))
        s = inputs.random_point(t, rng, component=0)
        q = p.transfer(t, s, inputs.point_near(t, rng, s, 1, 4))
        return _rec(t, q, "cloud SPE transfer onto a mesh")[1]
    out = np.asarray(out[0] if isinstance(out, tuple) else out)
    if out.ndim != 1 or (len(out) and (out.min() < 0 or out.max() >= c.n_points)):
        return ["cloud SPE: indices out of range"]
    return []


def cloud_convert(seed):
    c, idx = _cloud(seed)
    p = SPEPatch.from_points(c, idx)
    convert(p, "AE")            # no mesh under a cloud: must be a clear refusal or work
    return []


def _ring_mask(seed):
    """A two-loop area (vertex mask) on the corpus: a band around a finger of
    the wrapper hand, an area holding one of genus4's holes, or an annulus
    around a hole on the plate's top.  Returns (mesh, mask, what)."""
    rng = np.random.default_rng(seed)
    kind = seed % 3
    if kind == 0:
        from corpus import geometry
        m = inputs.mesh("wrapper_hand")
        if rng.random() < 0.5:                               # around the thumb's distal part
            a, b, r = geometry.hand_parts()[15]
            ab = b - a
            t = ((m.V - a) @ ab) / (ab @ ab)
            d = np.linalg.norm(m.V - (a + np.clip(t, 0, 1)[:, None] * ab), axis=1)
            lo = rng.uniform(0.05, 0.2)
            return m, (d < r + 0.4) & (t > lo) & (t < lo + rng.uniform(0.6, 0.8)), "band around the thumb"
        fx = rng.choice([-1.8, -0.6, 0.6, 1.8])             # around a finger, away from the palm
        y0 = rng.uniform(3.9, 6.0)
        rad = np.hypot(m.V[:, 0] - fx, m.V[:, 2])
        return m, (rad < 0.62) & (m.V[:, 1] > y0) & (m.V[:, 1] < y0 + rng.uniform(0.7, 1.0)), \
            f"band around the finger at x={fx:g}"
    m = inputs.mesh("genus4")
    g = np.random.default_rng(0)                 # genus(4, seed=0)'s holes
    cx = np.linspace(-4.8 / 2 + 0.6, 4.8 / 2 - 0.6, 4)
    cy = g.uniform(-0.15, 0.15, 4)
    i = int(rng.integers(4))
    r = np.hypot(m.V[:, 0] - cx[i], m.V[:, 1] - cy[i])
    if kind == 1:
        return m, r < rng.uniform(0.55, 0.75), f"the area around hole {i}"
    return m, (r > 0.5) & (r < rng.uniform(0.75, 0.9)) & (m.V[:, 2] > 0.3), f"annulus around hole {i} (top)"


def boundary_ring(seed):
    m, mask, what = _ring_mask(seed)
    p = BoundaryPatch.fit(m, mask) if seed % 2 else BoundaryPatch.from_points(m, *m.vertex_points(np.flatnonzero(mask)))
    rv = p.region_vertices()
    out = checks.points(m, *p.reconstruct(), f"boundary {what}")
    core = checks.painted_core(m, mask, noise=0.05)     # what the model keeps of a painting, at best
    j = checks.iou(rv, core)
    if j < 0.95:
        out.append(f"boundary {what}: area IoU {j:.3f} with the painted area ({len(rv)} vs {len(core)} vertices)")
    loops = getattr(p, "n_loops", None)
    if loops is not None and loops < 2:
        out.append(f"boundary {what}: {loops} loop(s), the area has two")
    if out:
        return out
    rng = np.random.default_rng(seed + 5)
    dst = inputs.point_near(m, rng, p.root, 0.5, 1.5)
    atomic(p, p.translate, *dst)
    rv2 = p.region_vertices()
    out += checks.points(m, *p.reconstruct(), f"boundary {what} translated")
    if not 0.6 * len(rv) <= len(rv2) <= 1.6 * len(rv):
        out.append(f"boundary {what}: translated by ~1 h, the area went from {len(rv)} to {len(rv2)} vertices")
    return out
