# SPDX-License-Identifier: GPL-3.0-or-later
"""The GRAB-derived hand-object sequence format (thesis 6.2.1, 6.3), no bpy.

The thesis authors' tools read one ``.npz`` per motion whose arrays are all
stored **flattened**; ``numFrames`` (a 0-d int64) gives the frame count F to
reshape them by.  Units are metres, 120 fps:

=========================  ======================  ====================================
key                        shape after reshape     meaning
=========================  ======================  ====================================
numFrames                  ()  int64               F
handVertices               (F, V, 3) float32       the hand's world vertices per frame
objectRotations            (F, 3)                  axis-angle of the object per frame
objectTranslations         (F, 3)                  translation of the object per frame
tableRotations             (F, 3)  optional        the table's, likewise
tableTranslations          (F, 3)  optional
contactFrames              (C,) uint16             frames that have contacts
objectContactFrameCounts   (C,) uint16             contacts on each of those frames
objectContactLocations     (sum,) uint32           object vertex indices, frame after frame
objectContactValues        (sum,)  optional        a value per object contact
handContactFrameCounts     (C,)    optional        hand contacts per contact frame
handContactLocations       (sum,)  optional        hand vertex indices
handContactValues          (sum,)  optional
handJoints                 (F, J, 3) optional      joint positions
handJointOrientations      (F, J, k) optional      joint orientations (k values each)
handJointHierarchy         (J,)    optional        parent index per joint
tableHalfExtents           (3,)    optional        ContactEdit's addition: the table box
=========================  ======================  ====================================

V and J are taken from the data.  The topology (hand faces, object mesh)
is not in the file: the caller gives the object's vertices (its local
frame) and, optionally, the hand's faces.

Rotation conventions.  GRAB stores object poses for row vectors,
``v' = v R + t`` (``convention='row'``): a column-vector reader must apply
the rotation negated, which is what the authors' reader does.
``convention='column'`` stores ``v' = R v + t``.  :func:`read_grab` with
``sign='auto'`` tries both signs (``'+'``: ``R(a)``, ``'-'``: ``R(-a)``) on
the contact frames and keeps the one with the smaller contact gap (mean
distance from the contact object vertices to the nearest hand vertex).
"""
from dataclasses import dataclass, field

import numpy as np

from ...contact_edit.errors import ContactEditError

FPS = 120.0
REQUIRED = ("numFrames", "handVertices", "objectRotations", "objectTranslations",
            "contactFrames", "objectContactFrameCounts", "objectContactLocations")
CONVENTIONS = ("row", "column")
SIGNS = ("auto", "+", "-")
GAP_FRAMES = 64            # contact frames sampled for the sign test (evenly spread)


@dataclass
class GrabSequence:
    """One imported motion, in world space (metres), frames 0..F-1 at ``fps``.

    ``object_matrices`` / ``table_matrices`` (F, 4, 4) map the object's /
    the table box's local frame to world (column vectors); ``object_contacts``
    / ``hand_contacts`` are F int64 arrays of vertex indices (empty on frames
    without contact), ``*_values`` the matching float arrays.  ``sign`` is
    the rotation sign applied ('+' or '-'), ``gap`` the contact gap in
    metres per sign tried, ``dropped`` the file frames left out (a rest frame
    0), ``notes`` what the reader decided and why."""
    hand_vertices: np.ndarray
    object_matrices: np.ndarray
    object_contacts: list
    fps: float = FPS
    hand_faces: np.ndarray | None = None
    table_matrices: np.ndarray | None = None
    table_half_extents: np.ndarray | None = None
    object_contact_values: list | None = None
    hand_contacts: list | None = None
    hand_contact_values: list | None = None
    hand_joints: np.ndarray | None = None
    hand_joint_orientations: np.ndarray | None = None
    hand_joint_hierarchy: np.ndarray | None = None
    sign: str = "+"
    gap: dict = field(default_factory=dict)
    dropped: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    @property
    def n_frames(self):
        return len(self.hand_vertices)

    @property
    def contact_frames(self):
        """Frames (int64) with at least one object contact."""
        return np.array([f for f, c in enumerate(self.object_contacts) if len(c)], np.int64)

    def report(self):
        """A JSON-able summary (for operator reports)."""
        return {"frames": self.n_frames, "hand_vertices": int(self.hand_vertices.shape[1]),
                "fps": self.fps, "sign": self.sign,
                "gap_m": {k: float(v) for k, v in self.gap.items()},
                "contact_frames": int(len(self.contact_frames)),
                "object_contacts": int(sum(len(c) for c in self.object_contacts)),
                "table": self.table_matrices is not None, "dropped_frames": list(self.dropped),
                "notes": list(self.notes)}


# ------------------------------------------------------------------ rotations
def rotation_matrices(rotvec):
    """(n, 3, 3) rotation matrices of (n, 3) axis-angle vectors (radians)."""
    from scipy.spatial.transform import Rotation
    return Rotation.from_rotvec(np.asarray(rotvec, float).reshape(-1, 3)).as_matrix()


def rotation_vectors(R):
    """(n, 3) axis-angle vectors of (n, 3, 3) rotation matrices."""
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(np.asarray(R, float).reshape(-1, 3, 3)).as_rotvec()


def matrices(rotvec, transl, sign="+"):
    """(n, 4, 4) column-vector rigid matrices ``R(sign * a)`` and ``t``."""
    s = {"+": 1.0, "-": -1.0}[sign]
    R = rotation_matrices(s * np.asarray(rotvec, float))
    M = np.tile(np.eye(4), (len(R), 1, 1))
    M[:, :3, :3] = R
    M[:, :3, 3] = np.asarray(transl, float).reshape(-1, 3)
    return M


def _rigid(M, what):
    M = np.asarray(M, float)
    if M.ndim != 3 or M.shape[1:] != (4, 4) or not np.isfinite(M).all():
        raise ContactEditError(f"{what} must be finite (F, 4, 4) matrices, got shape {M.shape}")
    R = M[:, :3, :3]
    err = np.abs(R @ R.transpose(0, 2, 1) - np.eye(3)).max() if len(M) else 0.0
    if err > 1e-5 or (len(M) and np.linalg.det(R).min() < 0):
        raise ContactEditError(f"{what} must be rigid (rotation + translation, no scale or mirror)")
    return M


# ------------------------------------------------------------------ writing
def _pack(per_frame, dtype, what):
    frames, counts, flat = [], [], []
    for f, c in enumerate(per_frame):
        c = np.asarray(c).reshape(-1)
        if len(c):
            frames.append(f)
            counts.append(len(c))
            flat.append(c)
    if counts and max(counts) > np.iinfo(np.uint16).max:
        raise ContactEditError(f"{what}: more than 65535 contacts on one frame do not fit the format")
    flat = np.concatenate(flat) if flat else np.zeros(0)
    return np.array(frames), np.array(counts, np.uint16), flat.astype(dtype)


def write_grab(path, hand_vertices, object_matrices, object_contacts, table_matrices=None,
               table_half_extents=None, object_contact_values=None, hand_contacts=None,
               hand_contact_values=None, hand_joints=None, convention="row"):
    """Write a GRAB-derived ``.npz`` (every array flattened, ``numFrames`` 0-d).

    ``hand_vertices`` (F, V, 3) world metres; ``object_matrices`` /
    ``table_matrices`` (F, 4, 4) world <- local rigid matrices (column
    vectors); ``object_contacts`` F arrays of object vertex indices (and
    optionally ``hand_contacts`` F arrays of hand vertex indices on the same
    frames); ``convention`` 'row' (GRAB: the axis-angle of R^T is stored, so
    ``v' = v R + t``) or 'column' (``v' = R v + t``)."""
    if convention not in CONVENTIONS:
        raise ContactEditError(f"convention must be one of {CONVENTIONS}, got {convention!r}")
    Vh = np.asarray(hand_vertices, float)
    if Vh.ndim != 3 or Vh.shape[2] != 3 or len(Vh) == 0:
        raise ContactEditError(f"hand_vertices must be (F, V, 3), got shape {Vh.shape}")
    F = len(Vh)
    Mo = _rigid(object_matrices, "object_matrices")
    if len(Mo) != F or len(object_contacts) != F:
        raise ContactEditError(f"object_matrices and object_contacts need one entry per frame ({F})")
    s = 1.0 if convention == "column" else -1.0
    out = {"numFrames": np.array(F, np.int64), "handVertices": Vh.astype(np.float32).ravel(),
           "objectRotations": (s * rotation_vectors(Mo[:, :3, :3])).astype(np.float32).ravel(),
           "objectTranslations": Mo[:, :3, 3].astype(np.float32).ravel()}
    if table_matrices is not None:
        Mt = _rigid(table_matrices, "table_matrices")
        if len(Mt) != F:
            raise ContactEditError(f"table_matrices need one matrix per frame ({F})")
        out["tableRotations"] = (s * rotation_vectors(Mt[:, :3, :3])).astype(np.float32).ravel()
        out["tableTranslations"] = Mt[:, :3, 3].astype(np.float32).ravel()
    if table_half_extents is not None:
        out["tableHalfExtents"] = np.asarray(table_half_extents, np.float32).reshape(3)
    frames, counts, flat = _pack(object_contacts, np.uint32, "object contacts")
    out.update(contactFrames=frames.astype(np.uint16), objectContactFrameCounts=counts,
               objectContactLocations=flat)
    if object_contact_values is not None:
        out["objectContactValues"] = np.concatenate(
            [np.asarray(v, np.float32).reshape(-1) for v in object_contact_values]).ravel()
    if hand_contacts is not None:
        hand = [np.asarray(hand_contacts[f]).reshape(-1) for f in frames.astype(int)]
        out["handContactFrameCounts"] = np.array([len(h) for h in hand], np.uint16)
        out["handContactLocations"] = (np.concatenate(hand) if hand else np.zeros(0)).astype(np.uint32)
        if hand_contact_values is not None:
            out["handContactValues"] = np.concatenate(
                [np.asarray(hand_contact_values[f], np.float32).reshape(-1) for f in frames.astype(int)])
    if hand_joints is not None:
        out["handJoints"] = np.asarray(hand_joints, np.float32).ravel()
    if F > np.iinfo(np.uint16).max + 1:
        raise ContactEditError("More than 65536 frames do not fit the format's uint16 frame indices")
    np.savez(path, **out)
    return path


# ------------------------------------------------------------------ reading
def _load(path):
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise ContactEditError(f"No such file: {path}") from None
    except (OSError, ValueError) as e:
        raise ContactEditError(f"{path} is not a readable .npz file ({e})") from None


def _per_frame(data, F, key, last=3):
    a = np.asarray(data[key]).ravel()
    if a.size % (F * last):
        raise ContactEditError(f"{key} holds {a.size} values: not {F} frames (numFrames) of "
                               f"{last}-vectors; is numFrames right?")
    return a.reshape(F, -1, last).astype(float)


def _unpack(frames, counts, locations, F, key):
    counts = np.asarray(counts).ravel().astype(np.int64)
    locations = np.asarray(locations).ravel()
    if len(counts) != len(frames):
        raise ContactEditError(f"{key}FrameCounts has {len(counts)} entries for {len(frames)} contactFrames")
    if counts.sum() != len(locations):
        raise ContactEditError(f"{key}FrameCounts add up to {int(counts.sum())} contacts but "
                               f"{key}Locations holds {len(locations)}")
    out = [np.zeros(0, np.int64) for _ in range(F)]
    for f, part in zip(frames, np.split(locations.astype(np.int64), np.cumsum(counts)[:-1])):
        out[f] = np.concatenate([out[f], part])
    return out


def _values(values, counts_like):
    v = np.asarray(values, float).ravel()
    n = sum(len(c) for c in counts_like)
    if len(v) != n:
        raise ContactEditError(f"contact values hold {len(v)} entries for {n} contacts")
    return np.split(v, np.cumsum([len(c) for c in counts_like])[:-1])


def contact_gap(hand_vertices, object_matrices, object_vertices, object_contacts, frames=None):
    """Mean distance (metres) from the contact object vertices (posed by
    ``object_matrices``) to the nearest hand vertex, over the contact frames
    (``frames``: which ones; default up to GAP_FRAMES evenly spread)."""
    from scipy.spatial import cKDTree
    if frames is None:
        cf = np.array([f for f, c in enumerate(object_contacts) if len(c)], np.int64)
        frames = cf[np.unique(np.linspace(0, len(cf) - 1, min(len(cf), GAP_FRAMES)).astype(int))] \
            if len(cf) else cf
    d = []
    for f in frames:
        P = object_vertices[object_contacts[f]] @ object_matrices[f, :3, :3].T + object_matrices[f, :3, 3]
        d.append(cKDTree(hand_vertices[f]).query(P)[0])
    return float(np.concatenate(d).mean()) if d else float("nan")


def read_grab(path, object_vertices, hand_faces=None, sign="auto", drop_rest_frame=False,
              rest_distance=0.10, table_half_extents=None):
    """Read a GRAB-derived ``.npz`` into a :class:`GrabSequence`.

    ``object_vertices`` (N, 3): the object mesh in its own frame (metres; the
    contact indices refer to it); ``hand_faces`` (T, 3) the hand topology
    (checked against V).  ``sign``: 'auto' (the smaller contact gap), '+' or
    '-' (see the module doc).  ``drop_rest_frame``: leave out frame 0 when it
    looks like a rest frame (no contacts and the hand farther than
    ``rest_distance`` metres from the object); otherwise the frame is kept
    and ``notes`` say why.  ``table_half_extents`` overrides the file's."""
    if sign not in SIGNS:
        raise ContactEditError(f"sign must be one of {SIGNS}, got {sign!r}")
    data = _load(path) if not isinstance(path, dict) else path
    missing = [k for k in REQUIRED if k not in data]
    if missing:
        raise ContactEditError(f"{path} is not a GRAB-derived sequence: missing {', '.join(missing)}")
    nf = np.asarray(data["numFrames"])
    if nf.ndim != 0 or not np.issubdtype(nf.dtype, np.integer) or int(nf) < 1:
        raise ContactEditError(f"numFrames must be a positive 0-d integer, got {nf!r}")
    F = int(nf)
    Vh = _per_frame(data, F, "handVertices")
    rot = _per_frame(data, F, "objectRotations")
    tra = _per_frame(data, F, "objectTranslations")
    for key, a in (("objectRotations", rot), ("objectTranslations", tra)):
        if a.shape[1] != 1:
            raise ContactEditError(f"{key} holds {a.shape[1]} vectors per frame; expected 1 for "
                                   f"numFrames = {F}: does numFrames match the file?")
    rot, tra = rot[:, 0], tra[:, 0]
    if not (np.isfinite(Vh).all() and np.isfinite(rot).all() and np.isfinite(tra).all()):
        raise ContactEditError(f"{path}: the hand vertices or object poses contain NaN or infinite values")
    Xo = np.asarray(object_vertices, float)
    if Xo.ndim != 2 or Xo.shape[1] != 3 or len(Xo) == 0:
        raise ContactEditError(f"The object mesh must give (N, 3) vertices, got shape {Xo.shape}")
    frames = np.asarray(data["contactFrames"]).ravel().astype(np.int64)
    if len(frames) and (frames.min() < 0 or frames.max() >= F):
        raise ContactEditError(f"contactFrames refer to frame {int(frames.max())} but the file has {F} frames")
    if len(np.unique(frames)) != len(frames):
        raise ContactEditError("contactFrames lists a frame twice")
    obj_c = _unpack(frames, data["objectContactFrameCounts"], data["objectContactLocations"], F, "objectContact")
    top = max((int(c.max()) for c in obj_c if len(c)), default=-1)
    if top >= len(Xo):
        raise ContactEditError(f"The contacts refer to object vertex {top} but the object mesh has "
                               f"{len(Xo)} vertices: is it the object of this sequence (same vertex order)?")
    seq = GrabSequence(hand_vertices=Vh, object_matrices=np.zeros((F, 4, 4)), object_contacts=obj_c)
    if hand_faces is not None:
        hf = np.asarray(hand_faces)
        if hf.ndim != 2 or hf.shape[1] != 3 or len(hf) == 0 or not np.issubdtype(hf.dtype, np.integer):
            raise ContactEditError(f"The hand faces must be (T, 3) vertex indices, got shape {hf.shape}")
        if hf.min() < 0 or hf.max() >= Vh.shape[1]:
            raise ContactEditError(f"The hand faces use vertex {int(hf.max())} but the file's hand has "
                                   f"{Vh.shape[1]} vertices: wrong topology file?")
        seq.hand_faces = hf.astype(np.int64)
    if "objectContactValues" in data:
        seq.object_contact_values = _values(data["objectContactValues"], obj_c)
    if "handContactLocations" in data:
        seq.hand_contacts = _unpack(frames, data.get("handContactFrameCounts", ()), data["handContactLocations"],
                                    F, "handContact")
        top = max((int(c.max()) for c in seq.hand_contacts if len(c)), default=-1)
        if top >= Vh.shape[1]:
            raise ContactEditError(f"handContactLocations refer to hand vertex {top} of {Vh.shape[1]}")
        if "handContactValues" in data:
            seq.hand_contact_values = _values(data["handContactValues"], seq.hand_contacts)
    if "handJoints" in data:
        seq.hand_joints = _per_frame(data, F, "handJoints")
    if "handJointOrientations" in data:
        a = np.asarray(data["handJointOrientations"], float).ravel()
        if a.size % F:
            raise ContactEditError(f"handJointOrientations holds {a.size} values, not {F} frames")
        J = seq.hand_joints.shape[1] if seq.hand_joints is not None else None
        seq.hand_joint_orientations = a.reshape(F, J, -1) if J and a.size % (F * J) == 0 else a.reshape(F, -1)
    if "handJointHierarchy" in data:
        seq.hand_joint_hierarchy = np.asarray(data["handJointHierarchy"]).ravel().astype(np.int64)
    # the rotation sign: the one that brings the contacts onto the hand
    tried = ("+", "-") if sign == "auto" else (sign,)
    mats = {s: matrices(rot, tra, s) for s in tried}
    seq.gap = {s: contact_gap(Vh, mats[s], Xo, obj_c) for s in tried}
    if sign == "auto":
        if not len(frames):
            seq.sign = "-"
            seq.notes.append("no contact frames to choose the rotation sign: used '-' (GRAB's row vectors)")
        elif abs(seq.gap["+"] - seq.gap["-"]) <= 1e-9 + 1e-6 * max(seq.gap.values()):
            seq.sign = "-"
            seq.notes.append(f"both rotation signs give the same contact gap ({seq.gap['-'] * 1000:.3g} mm: the "
                             "object does not turn on the contact frames): used '-' (GRAB's row vectors)")
        else:
            seq.sign = min(seq.gap, key=seq.gap.get)
            seq.notes.append(f"rotation sign '{seq.sign}' (contact gap {seq.gap[seq.sign] * 1000:.3g} mm; "
                             f"the other sign {seq.gap['+' if seq.sign == '-' else '-'] * 1000:.3g} mm)")
    else:
        seq.sign = sign
        seq.notes.append(f"rotation sign '{sign}' as asked (contact gap {seq.gap[sign] * 1000:.3g} mm)")
    seq.object_matrices = mats[seq.sign]
    if ("tableRotations" in data) != ("tableTranslations" in data):
        raise ContactEditError("The file has only one of tableRotations / tableTranslations")
    if "tableRotations" in data:
        tr = _per_frame(data, F, "tableRotations")
        tt = _per_frame(data, F, "tableTranslations")
        if tr.shape[1] != 1 or tt.shape[1] != 1:
            raise ContactEditError(f"tableRotations/tableTranslations must hold one vector per frame ({F})")
        seq.table_matrices = matrices(tr[:, 0], tt[:, 0], seq.sign)
        ext = table_half_extents if table_half_extents is not None else data.get("tableHalfExtents")
        if ext is not None:
            ext = np.asarray(ext, float).reshape(-1)
            if ext.shape != (3,) or not (np.isfinite(ext).all() and (ext > 0).all()):
                raise ContactEditError(f"The table half extents must be 3 positive numbers, got {ext}")
            seq.table_half_extents = ext
    if drop_rest_frame:
        _drop_rest_frame(seq, Xo, rest_distance)
    return seq


def _drop_rest_frame(seq, object_vertices, rest_distance):
    """Leave out frame 0 when it has no contacts and the hand is far from
    the object; otherwise a note saying why it was kept."""
    from scipy.spatial import cKDTree
    if seq.n_frames < 2:
        seq.notes.append("frame 0 kept: it is the only frame")
        return
    if len(seq.object_contacts[0]):
        seq.notes.append(f"frame 0 kept: it has {len(seq.object_contacts[0])} contacts, so it is not a rest frame")
        return
    M = seq.object_matrices[0]
    gap = float(cKDTree(seq.hand_vertices[0]).query(object_vertices @ M[:3, :3].T + M[:3, 3])[0].min())
    if gap < rest_distance:
        seq.notes.append(f"frame 0 kept: the hand is {gap * 100:.3g} cm from the object (a rest frame is "
                         f"farther than {rest_distance * 100:.3g} cm)")
        return
    for name in ("hand_vertices", "object_matrices", "table_matrices", "hand_joints", "hand_joint_orientations"):
        a = getattr(seq, name)
        if a is not None:
            setattr(seq, name, a[1:])
    for name in ("object_contacts", "object_contact_values", "hand_contacts", "hand_contact_values"):
        a = getattr(seq, name)
        if a is not None:
            setattr(seq, name, a[1:])
    seq.dropped.append(0)
    seq.notes.append(f"frame 0 dropped as a rest frame (no contacts, hand {gap * 100:.3g} cm from the object)")
