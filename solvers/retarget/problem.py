# SPDX-License-Identifier: GPL-3.0-or-later
"""The per-frame retargeting problem (thesis Eq. 6.3-6.7) as plain data.

A :class:`RetargetProblem` holds everything the per-frame pose solve needs
for every frame of a motion: the TARGET rig, the virtual markers (target
rest-skin points and the paired source marker positions per frame), the
contacts already transferred to the target (:class:`FrameContacts` per
frame), an optional table (:class:`Box`, analytic SDF), the weights and
the root DOFs.  Baselines (``baselines``) are problem variants: the same
type with other markers / key vectors / weights.

Frames and units: world space in scene units (metres in a default scene);
per-frame arrays lead with F (frames); theta as the rig's (radians for
rotation DOFs, scene units for location DOFs).

Weights (squared residuals, solved by Levenberg-Marquardt; lengths are
divided by ``length_unit`` u, 0.01 = centimetres in a metre scene, as the
grasp solver):

* ``marker``   lambda_m per marker point and cm^2: sum w_i |p_i - x_i|^2 / u^2
* ``distance`` lambda_cd per contact pair and cm^2: |p_c - q_c|^2 / u^2
* ``normal``   lambda_cn per contact pair: (1 + n_h . n_o)^2
* ``table``    lambda_t per sampled vertex and cm^2: max(0, -sdf(p_s))^2 / u^2
* ``object``   per target vertex found inside the object (:class:`ObjectMotion`) and
  cm^2: max(0, n . (c - p_v))^2 / u^2 with c, n the nearest surface point
  and outward normal when it was found (not in the thesis: its Eq. 6.3 has
  no object term, and transferred contacts that disagree pull the hand into
  the object).  Off by default: on the test data 1000 brings the robot's
  hand-object intersection from 1.1 % to 0.4 % of its volume but the
  contact distance from 8.6 to 11.4 mm, at ~4x the pass-2 time
  (docs/retargeting.md)
* ``prior``    lambda_j per rad^2 (per u^2 for location DOFs) on the NON-root
  DOFs, towards the frame's prior (the pass-1 seed: fingers at rest; in
  refinement the interpolated seed)
* ``vector``   per key vector and cm^2 (DexPilot baseline only)
* ``tangent``  the factor on the part of a contact's offset p_c - q_c that is
  tangent to the object (n_o's plane): 1 = the plain L2 distance of
  Eq. 6.5; below 1 the transferred contact may slide along the object
  surface (the gap along n_o keeps its full weight).

The contact-distance loss (``contact_loss``): 'l2' is Eq. 6.3-6.5 as
written, sum w |p_c - q_c|^2 / u^2; 'l1' (the default) is sum w |p_c - q_c| / u,
the unsquared distance the thesis authors' code minimises and the mean the
contact metric (§6.3) reports, solved by iteratively reweighted least
squares (``pose.solve_frame``).  L1 is the default by measurement: on the
test data (48 frames, docs/retargeting.md) it lowers the contact distance
of the per-frame solves (variant, automatic scales: 2.67 -> 2.36 mm; robot:
8.45 -> 8.14 mm) AND the hand-object intersection (0.36 -> 0.32 %, 1.16 ->
0.87 % of the hand's volume), where a larger L2 weight buys the same
distance with more intersection (distance weight 4: 2.41 mm, 0.59 %): the
squared loss lets the few far pairs (a transferred contact the target
cannot reach) drag the hand into the object; the unsquared one weighs
them less.

The thesis authors use weights 1 and prior 50 on *unsquared* distances (cm)
and an L1 prior (in their published code); our defaults are chosen for the squared
form: markers 1, contacts 1, normals 1 (as theirs: with hundreds of pairs
the contacts dominate on contact frames; on a target of other proportions,
where the source's markers disagree with the contacts, lower ``marker`` or
the per-marker weights), table 1000 (a stiff penalty: a 1 mm penetration
of one vertex costs as much as a 3 mm gap of one contact pair, so the hand
is pushed out to well under a millimetre), prior 0.01 per rad^2 (a weak
regulariser that settles the DOFs the markers and contacts leave free;
stronger, it biases the recovered angles: 0.1 costs ~0.03 rad on a distal
joint seen by a few markers).
"""
from dataclasses import dataclass, field, replace

import numpy as np

from ...contact_edit import args
from ...contact_edit.errors import ContactEditError

DEFAULT_WEIGHTS = {"marker": 1.0, "distance": 1.0, "normal": 1.0, "table": 1000.0, "prior": 0.01,
                   "vector": 1.0, "tangent": 1.0, "object": 0.0}
CONTACT_LOSSES = ("l1", "l2")  # the contact-distance loss (see the module docstring)
TABLE_SAMPLES = 256            # target vertices sampled for Gamma_T when none are given


def _rows3(name, a, n=None):
    a = args.array(name, a if np.size(a) else np.zeros((0, 3)), (None, 3))
    if n is not None and len(a) != n:
        raise ContactEditError(f"{name} needs {n} rows, got {len(a)}")
    return a


@dataclass
class Box:
    """The table: a box with an analytic signed distance (thesis Eq. 6.6,
    iquilezles.org's box SDF).  ``matrix`` (4, 4) maps box-local to world
    (rigid, no scale); ``half_extents`` (3,) in scene units."""
    matrix: np.ndarray
    half_extents: np.ndarray

    def __post_init__(self):
        M = args.array("table matrix", self.matrix, (4, 4))
        R = M[:3, :3]
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0 or \
                np.abs(M[3] - (0, 0, 0, 1)).max() > 1e-9:
            raise ContactEditError("The table's matrix must be a rigid transform (no scale or shear): "
                                   "apply the table object's scale into its dimensions")
        h = args.array("table half extents", self.half_extents, (3,))
        if (h <= 0).any():
            raise ContactEditError(f"The table needs positive dimensions, got half extents {h.tolist()}")
        self.matrix, self.half_extents = M, h

    @classmethod
    def from_object(cls, matrix_world, dimensions):
        """A box from an object's world matrix (possibly scaled) and its
        world dimensions: the scale goes into the half extents."""
        M = np.asarray(matrix_world, float).copy()
        s = np.linalg.norm(M[:3, :3], axis=0)
        M[:3, :3] /= np.where(s > 0, s, 1.0)
        return cls(M, 0.5 * np.asarray(dimensions, float))

    def _local(self, xyz):
        p = np.asarray(xyz, float).reshape(-1, 3)
        return (p - self.matrix[:3, 3]) @ self.matrix[:3, :3]

    def sdf(self, xyz):
        """Signed distance (n,) of world points, negative inside."""
        q = np.abs(self._local(xyz)) - self.half_extents
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)

    def sdf_grad(self, xyz):
        """Gradient (n, 3) of :meth:`sdf` in world space (unit length; inside:
        the normal of the nearest face)."""
        p = self._local(xyz)
        s = np.where(p < 0, -1.0, 1.0)
        q = np.abs(p) - self.half_extents
        out = np.maximum(q, 0.0)
        nrm = np.linalg.norm(out, axis=1)
        g = np.zeros_like(p)
        outside = nrm > 0
        g[outside] = out[outside] / nrm[outside, None]
        inside = np.flatnonzero(~outside)
        g[inside, np.argmax(q[inside], axis=1)] = 1.0
        return (g * s) @ self.matrix[:3, :3].T


@dataclass
class ObjectMotion:
    """The manipulated object as a closed mesh moving rigidly, for the
    penetration term (inside by the winding number, per frame; the grasp
    solver's static obstacle is ``solvers.solid.Solid``):
    ``vertices`` (n, 3) in the object's frame, ``faces`` (k, 3), ``matrices``
    (F, 4, 4) world <- object per frame (rigid)."""
    vertices: np.ndarray
    faces: np.ndarray
    matrices: np.ndarray

    def __post_init__(self):
        self.vertices = args.array("object vertices", self.vertices, (None, 3))
        self.faces = args.indices("object faces", np.reshape(self.faces, -1), len(self.vertices),
                                  "object vertices").reshape(-1, 3)
        self.matrices = args.array("object matrices", self.matrices, (None, 4, 4))
        if not len(self.faces):
            raise ContactEditError("The object has no faces")

    def penetration(self, f, points):
        """The ``points`` (n, 3, world) inside the object at frame ``f``
        (winding number): (indices (k,), nearest surface points (k, 3),
        outward unit normals there (k, 3), world)."""
        import igl
        from .metrics import inside_mesh
        M = self.matrices[f]
        V = self.vertices @ M[:3, :3].T + M[:3, 3]
        P = np.asarray(points, float)
        idx = np.flatnonzero(inside_mesh(V, self.faces, P))
        if not len(idx):
            return idx, np.zeros((0, 3)), np.zeros((0, 3))
        _, fi, C = igl.point_mesh_squared_distance(np.ascontiguousarray(P[idx]), np.ascontiguousarray(V),
                                                   np.ascontiguousarray(self.faces, np.int64))
        C = np.asarray(C, float).reshape(-1, 3)
        tri = V[self.faces[np.asarray(fi, np.int64).reshape(-1)]]
        fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        out = C - P[idx]                               # from inside to the surface: outward
        n = np.where((np.linalg.norm(out, axis=1) > 1e-9)[:, None], out,
                     fn * np.sign((fn * out).sum(axis=1, keepdims=True) + 1e-300))
        return idx, C, n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


@dataclass
class FrameContacts:
    """The contact pairs of one frame, already transferred to the target:
    ``hand_faces`` (c,) / ``hand_bary`` (c, 3) on the TARGET rig's rest skin,
    ``object_xyz`` (c, 3) world positions this frame, ``object_normals``
    (c, 3) outward unit normals of the object this frame.  Optional
    ``weights`` (c,) per pair (default 1) and ``groups`` (c,) chart labels
    (the representative subset keeps each group's share)."""
    hand_faces: np.ndarray
    hand_bary: np.ndarray
    object_xyz: np.ndarray
    object_normals: np.ndarray
    weights: np.ndarray = None
    groups: np.ndarray = None

    def __post_init__(self):
        f = np.asarray(self.hand_faces)
        self.hand_faces = args.indices("contact hand faces", f.reshape(-1) if f.size else
                                       np.zeros(0, np.int64), 2 ** 62, "target faces")
        c = len(self.hand_faces)
        self.hand_bary = _rows3("contact hand_bary", self.hand_bary, c)
        self.object_xyz = _rows3("contact object_xyz", self.object_xyz, c)
        m = _rows3("contact object_normals", self.object_normals, c)
        nm = np.linalg.norm(m, axis=1)
        if (nm < 1e-12).any():
            raise ContactEditError("An object normal of a contact has zero length")
        self.object_normals = m / nm[:, None]
        if c and (self.hand_bary.min() < -1e-6 or np.abs(self.hand_bary.sum(axis=1) - 1).max() > 1e-6):
            raise ContactEditError("Contact hand_bary must be barycentric coordinates (each >= 0, summing to 1)")
        w = np.ones(c) if self.weights is None else args.array("contact weights", self.weights, (c,))
        if (w < 0).any():
            raise ContactEditError("Contact weights must be non-negative")
        self.weights = w
        self.groups = np.zeros(c, np.int64) if self.groups is None else \
            np.asarray(self.groups).reshape(-1)
        if len(self.groups) != c:
            raise ContactEditError(f"Contact groups need one label per pair ({c}), got {len(self.groups)}")

    def __len__(self):
        return len(self.hand_faces)

    @classmethod
    def empty(cls):
        return cls(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))


@dataclass
class KeyVectors:
    """Task-space key vectors between pairs of target rest-skin points (the
    DexPilot baseline): v_k(theta) = p(task_k) - p(origin_k) should equal
    ``targets`` (F, k, 3) with ``weights`` (F, k) per frame."""
    origin_faces: np.ndarray
    origin_bary: np.ndarray
    task_faces: np.ndarray
    task_bary: np.ndarray
    targets: np.ndarray
    weights: np.ndarray

    def __post_init__(self):
        k = len(np.reshape(self.origin_faces, -1))
        self.origin_faces = args.indices("key vector origin faces", np.reshape(self.origin_faces, -1),
                                         2 ** 62, "target faces")
        self.task_faces = args.indices("key vector task faces", np.reshape(self.task_faces, -1),
                                       2 ** 62, "target faces")
        self.origin_bary = _rows3("key vector origin_bary", self.origin_bary, k)
        self.task_bary = _rows3("key vector task_bary", self.task_bary, k)
        if len(self.task_faces) != k:
            raise ContactEditError("Key vectors need as many task points as origin points")
        self.targets = args.array("key vector targets", self.targets, (None, k, 3))
        self.weights = args.array("key vector weights", self.weights, (len(self.targets), k))
        if (self.weights < 0).any():
            raise ContactEditError("Key vector weights must be non-negative")


def default_root_dofs(rig):
    """DOF indices of the rig's root bone(s) (bones without a parent); for
    rigs without a parent list, the DOFs of the first DOF's bone."""
    parent = getattr(rig, "parent", None)
    if parent is not None:
        roots = set(np.flatnonzero(np.asarray(parent) < 0).tolist())
    else:
        roots = {rig.dofs[0].bone} if rig.dofs else set()
    return np.array([k for k, d in enumerate(rig.dofs) if d.bone in roots], np.int64)


def sample_vertices(X, n, seed=0):
    """Up to ``n`` vertex indices spread over the points X (farthest-point
    sampling from a seeded random start)."""
    X = np.asarray(X, float)
    if len(X) <= n:
        return np.arange(len(X))
    rng = np.random.default_rng(seed)
    chosen = [int(rng.integers(len(X)))]
    d = np.linalg.norm(X - X[chosen[0]], axis=1)
    for _ in range(n - 1):
        j = int(np.argmax(d))
        chosen.append(j)
        d = np.minimum(d, np.linalg.norm(X - X[j], axis=1))
    return np.array(sorted(chosen), np.int64)


@dataclass
class RetargetProblem:
    """Everything the per-frame pose solve needs, for all F frames (see the
    module docstring for the units and weights).  ``locked``: DOF indices
    kept at the seed in pass 2 (the baselines lock the given root);
    ``solid``: the object for the penetration term (None: no such term);
    ``contact_loss``: 'l1' or 'l2' (see the module docstring)."""
    rig: object
    fps: float
    marker_faces: np.ndarray
    marker_bary: np.ndarray
    marker_xyz: np.ndarray
    marker_weights: np.ndarray
    contacts: list
    table: Box = None
    table_vertices: np.ndarray = None
    weights: dict = None
    root_dofs: np.ndarray = None
    length_unit: float = 0.01
    key_vectors: KeyVectors = None
    locked: np.ndarray = None
    solid: ObjectMotion = None
    contact_loss: str = "l1"
    _cache: dict = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        rig = self.rig
        if not all(hasattr(rig, a) for a in ("binding", "jacobians", "skin", "lower", "upper", "dofs",
                                             "rest_theta")):
            raise ContactEditError(f"The target must be a solvers rig (Rig, RigidPartsRig, UnitRig), got "
                                   f"{type(rig).__name__}")
        self.fps = args.positive("fps", self.fps, hi=100_000)
        self.contact_loss = args.choice("contact_loss", self.contact_loss, CONTACT_LOSSES)
        self.length_unit = args.positive("length_unit", self.length_unit)
        nf = len(rig.faces) if getattr(rig, "faces", None) is not None else 0
        f = np.asarray(self.marker_faces)
        self.marker_faces = args.indices("marker_faces", f.reshape(-1) if f.size else np.zeros(0, np.int64),
                                         max(nf, 1), "target faces")
        m = len(self.marker_faces)
        self.marker_bary = _rows3("marker_bary", self.marker_bary, m)
        self.marker_xyz = args.array("marker_xyz", self.marker_xyz, (None, m, 3))
        F = len(self.marker_xyz)
        if F == 0:
            raise ContactEditError("The motion has no frames")
        self.marker_weights = args.array("marker_weights", self.marker_weights, (m,))
        if (self.marker_weights < 0).any():
            raise ContactEditError("Marker weights must be non-negative")
        if not isinstance(self.contacts, (list, tuple)) or len(self.contacts) != F:
            raise ContactEditError(f"contacts must be a list of one FrameContacts per frame ({F}), got "
                                   f"{len(self.contacts) if hasattr(self.contacts, '__len__') else self.contacts!r}")
        self.contacts = list(self.contacts)
        for i, c in enumerate(self.contacts):
            if not isinstance(c, FrameContacts):
                raise ContactEditError(f"contacts[{i}] must be a FrameContacts, got {type(c).__name__}")
            if len(c) and c.hand_faces.max() >= nf:
                raise ContactEditError(f"Frame {i}: a contact refers to a face the target hand does not have")
        if self.table is not None and not isinstance(self.table, Box):
            raise ContactEditError(f"table must be a Box, got {type(self.table).__name__}")
        if self.solid is not None and not (isinstance(self.solid, ObjectMotion) and len(self.solid.matrices) == F):
            raise ContactEditError(f"solid must be an ObjectMotion with one matrix per frame ({F})")
        V = len(rig.X)
        if self.table is not None and self.table_vertices is None:
            self.table_vertices = sample_vertices(rig.X, TABLE_SAMPLES)
        if self.table_vertices is not None:
            self.table_vertices = args.indices("table_vertices", np.reshape(self.table_vertices, -1), V,
                                               "target skin vertices")
        w = dict(DEFAULT_WEIGHTS)
        if self.weights is not None:
            if not isinstance(self.weights, dict):
                raise ContactEditError(f"weights must be a dict, got {type(self.weights).__name__}")
            unknown = set(self.weights) - set(w)
            if unknown:
                raise ContactEditError(f"Unknown weight {sorted(unknown)[0]!r}: use {', '.join(w)}")
            w.update(self.weights)
        for k, v in w.items():
            w[k] = args.number(f"weight {k!r}", v, lo=0.0)
        self.weights = w
        D = rig.n_dofs
        self.root_dofs = default_root_dofs(rig) if self.root_dofs is None else \
            np.unique(args.indices("root_dofs", np.reshape(self.root_dofs, -1), D, "DOFs"))
        if len(self.root_dofs) == 0:
            raise ContactEditError("The target rig has no root DOFs: give root_dofs (its wrist location and "
                                   "rotation)")
        self.locked = np.zeros(0, np.int64) if self.locked is None else \
            np.unique(args.indices("locked", np.reshape(self.locked, -1), D, "DOFs"))
        if self.key_vectors is not None:
            if not isinstance(self.key_vectors, KeyVectors):
                raise ContactEditError("key_vectors must be a KeyVectors")
            if len(self.key_vectors.targets) != F:
                raise ContactEditError(f"Key vector targets need {F} frames, got {len(self.key_vectors.targets)}")
        if m == 0 and all(len(c) == 0 for c in self.contacts) and self.key_vectors is None:
            raise ContactEditError("Nothing to retarget: add virtual markers or contacts")
        self._cache = {}

    @property
    def n_frames(self):
        return len(self.marker_xyz)

    @property
    def free_prior(self):
        """(D,) bool: the DOFs the prior applies to (the non-root ones)."""
        mask = np.ones(self.rig.n_dofs, bool)
        mask[self.root_dofs] = False
        return mask

    def variant(self, **changes):
        """A copy with some fields replaced (re-checked); the rig and the
        per-frame arrays are shared, not copied."""
        return replace(self, _cache=None, **changes)

    def fixed_rows(self):
        """The cached rest data (X, N, W) of the markers and the key-vector
        endpoints (bound once per problem)."""
        c = self._cache.get("fixed")
        if c is None:
            rig = self.rig
            parts = []
            if len(self.marker_faces):
                b = rig.binding(self.marker_faces, self.marker_bary)
                parts.append((b.X, b.N, b.W))
            kv = self.key_vectors
            if kv is not None:
                for fa, ba in ((kv.origin_faces, kv.origin_bary), (kv.task_faces, kv.task_bary)):
                    b = rig.binding(fa, ba)
                    parts.append((b.X, b.N, b.W))
            B = rig.W.shape[1]
            c = tuple(np.concatenate([p[i] for p in parts]) if parts else np.zeros((0, 3 if i < 2 else B))
                      for i in range(3))
            self._cache["fixed"] = c
        return c

    def table_samples(self):
        """(binding of the sampled table vertices, covering radius): every
        rest-skin vertex lies within that radius (scene units) of a sample,
        so when all samples are farther than it above the table (the SDF is
        1-Lipschitz) no vertex can be below it (up to the skinning's
        stretch, which the full check after a solve covers anyway)."""
        c = self._cache.get("table")
        if c is None:
            from scipy.spatial import cKDTree
            X = self.rig.X
            d, _ = cKDTree(X[self.table_vertices]).query(X)
            c = (self.rig.vertex_binding(self.table_vertices), float(d.max()))
            self._cache["table"] = c
        return c

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_cache"] = {}
        return d
