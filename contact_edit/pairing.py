# SPDX-License-Identifier: GPL-3.0-or-later
"""Dense pairing of contact points with a surface, and contact pairs.

``pair_by_rays`` is the thesis' ray-cast correspondence (6.2.2): each source
point looks along its outward normal for the target surface; when the point
is inside the target (penetration) the ray is flipped; pairs farther than a
cutoff are dropped.  :class:`ContactPair` couples a hand patch and an object
patch with their point correspondence: the unit the grasp solver consumes.
Positions are world space, scene units.
"""
from dataclasses import dataclass

import numpy as np

from . import args
from .ae import AEPatch
from .errors import ContactEditError
from .models import ContactModel


def _points3(name, a):
    """(k, 3) finite float array; one point (3,) is accepted as (1, 3)."""
    shape = (3,) if np.ndim(a) == 1 else (None, 3)
    return args.array(name, a, shape).reshape(-1, 3)


def _check_mesh(name, mesh):
    if not all(hasattr(mesh, a) for a in ("V", "F", "aabb", "mean_edge_length")):
        raise ContactEditError(f"{name} must be a SurfaceMesh, got {type(mesh).__name__}")


def inside(mesh, xyz):
    """Boolean (k,): points inside the closed surface (fast winding number > 1/2)."""
    import igl
    xyz = np.ascontiguousarray(np.atleast_2d(np.asarray(xyz, float)))
    if len(xyz) == 0:
        return np.zeros(0, bool)
    return igl.fast_winding_number(mesh.V, mesh.F, xyz) > 0.5


def ray_hits(mesh, origins, dirs):
    """First hit of rays on the mesh: (faces (k,) with -1 for a miss,
    bary (k,3), distance (k,) along the unit direction, inf for a miss)."""
    o = np.ascontiguousarray(np.atleast_2d(np.asarray(origins, float)))
    d = np.atleast_2d(np.asarray(dirs, float))
    d = np.ascontiguousarray(d / np.linalg.norm(d, axis=1, keepdims=True))
    faces, t, _ = mesh.aabb.intersect_ray_first(mesh.V, mesh.F, o, d)
    faces = np.asarray(faces, np.int64)
    t = np.where(faces >= 0, t, np.inf)
    bary = np.zeros((len(o), 3))
    hit = faces >= 0
    if hit.any():
        b = np.clip(mesh.barycentric(faces[hit], o[hit] + t[hit, None] * d[hit]), 0.0, None)
        bary[hit] = b / b.sum(axis=1, keepdims=True)
    return faces, bary, t


def pair_by_rays(xyz, normals, target, cutoff):
    """Pair source points with ``target`` (a SurfaceMesh) by normal rays.

    xyz, normals (k,3): source points and outward unit normals (world).
    Returns (index of kept source points, target faces, target bary,
    distance), distances in scene units, all <= ``cutoff``.
    """
    _check_mesh("target", target)
    xyz = _points3("xyz", xyz)
    normals = _points3("normals", normals)
    if len(xyz) != len(normals):
        raise ContactEditError(f"Each contact point needs one normal: {len(xyz)} points, "
                               f"{len(normals)} normals")
    nl = np.linalg.norm(normals, axis=1)
    if len(nl) and not (nl > 1e-12).all():
        raise ContactEditError(f"normals[{int(np.flatnonzero(nl <= 1e-12)[0])}] has zero length")
    normals = normals / nl[:, None] if len(nl) else normals
    cutoff = args.positive("cutoff", cutoff)
    ins = inside(target, xyz)
    dirs = np.where(ins[:, None], -normals, normals)
    # start a hair behind the point so a point exactly on the target still hits
    eps = 1e-6 * target.mean_edge_length
    faces, bary, t = ray_hits(target, xyz - eps * dirs, dirs)
    keep = (faces >= 0) & (t - eps <= cutoff)
    idx = np.flatnonzero(keep)
    return idx, faces[idx], bary[idx], np.maximum(t[idx] - eps, 0.0)


@dataclass
class ContactPair:
    """A hand patch paired with an object patch.

    ``pairing`` = (hand indices, object indices) into the two patches'
    ``reconstruct()`` outputs; ``weight`` scales this pair's distance and
    normal terms in the grasp objective.
    """
    name: str
    hand: object
    obj: object
    pairing: tuple
    weight: float = 1.0

    def __post_init__(self):
        if not isinstance(self.name, str):
            raise ContactEditError(f"A contact pair's name must be a string, got {type(self.name).__name__}")
        for side in ("hand", "obj"):
            p = getattr(self, side)
            if not (isinstance(p, ContactModel) and hasattr(p, "reconstruct")):
                raise ContactEditError(f"{self.name}: the {side} side must be a patch, got "
                                       f"{type(p).__name__}")
        if not (isinstance(self.pairing, (tuple, list)) and len(self.pairing) == 2):
            raise ContactEditError(f"{self.name}: the pairing must be (hand indices, object indices)")
        h = args.indices(f"{self.name}: hand pairing", self.pairing[0], _count(self.hand), "hand points")
        o = args.indices(f"{self.name}: object pairing", self.pairing[1], _count(self.obj), "object points")
        if h.shape != o.shape or h.ndim != 1:
            raise ContactEditError(f"{self.name}: the pairing lists have different lengths "
                                   f"({h.size} and {o.size})")
        self.pairing = (h, o)
        self.weight = args.number(f"{self.name}: weight", self.weight, lo=0.0)

    @classmethod
    def from_transfer(cls, hand_patch, transferred, weight=1.0):
        if transferred.pairing is None:
            raise ContactEditError(f"{transferred.name} has no pairing: transfer it from a hand patch")
        return cls(hand_patch.name, hand_patch, transferred, transferred.pairing, weight)

    def points(self):
        """(hand faces, hand bary, object faces, object bary) of the pairs."""
        hf, hb = self.hand.reconstruct()
        of, ob = self.obj.reconstruct()
        h, o = self.pairing
        if len(h) and (h.max() >= len(hf) or o.max() >= len(of)):
            raise ContactEditError(f"{self.name}: the pairing refers to points the patches no longer "
                                   "have; break the pairing and transfer again")
        return hf[h], hb[h], of[o], ob[o]

    def to_dict(self):
        return {"name": self.name, "hand": self.hand.to_dict(), "object": self.obj.to_dict(),
                "pairing": [self.pairing[0].tolist(), self.pairing[1].tolist()],
                "weight": self.weight}

    @classmethod
    def from_dict(cls, d, hand_mesh, object_mesh):
        if not isinstance(d, dict):
            raise ContactEditError(f"A saved contact pair must be a dict, got {type(d).__name__}")
        missing = [k for k in ("name", "hand", "object", "pairing") if k not in d]
        if missing:
            raise ContactEditError(f"Saved contact pair {d.get('name', '?')!r} is damaged: no {missing[0]!r}")
        return cls(d["name"], AEPatch.from_dict(d["hand"], hand_mesh),
                   AEPatch.from_dict(d["object"], object_mesh), tuple(d["pairing"]),
                   d.get("weight", 1.0))


def _count(patch):
    n = getattr(patch, "count", None)
    return int(n) if n is not None else len(patch.reconstruct()[0])


def gather(pairs, object_mesh):
    """Concatenate contact pairs for the solver: (hand faces, hand bary,
    object xyz, object normals, per-point weights)."""
    if not pairs:
        raise ContactEditError("No contact pairs: transfer a hand patch onto the object first")
    _check_mesh("object_mesh", object_mesh)
    out = [[], [], [], [], []]
    for p in pairs:
        if not isinstance(p, ContactPair):
            raise ContactEditError(f"gather() takes ContactPairs, got {type(p).__name__}")
        hf, hb, of, ob = p.points()
        if len(hf) == 0:
            raise ContactEditError(f"{p.name} has no paired points")
        out[0].append(hf)
        out[1].append(hb)
        out[2].append(object_mesh.positions(of, ob))
        out[3].append(object_mesh.normals(of, ob))
        out[4].append(np.full(len(hf), float(p.weight)))
    return tuple(np.concatenate(a) for a in out)
