# SPDX-License-Identifier: GPL-3.0-or-later
"""The procedural default hand: skeleton, skin parts and skinning weights.

No bpy here (numpy + trimesh); ``assets/build.py`` turns the result into a
Blender armature + skinned mesh.  Units are metres, in the hand's own frame:
the wrist joint at the origin, fingers along +Y, the palm facing -Z, the thumb
on the -X side (a right hand seen from its back).

Every bone's local frame follows Blender: Y along the bone, Z given by
``roll_z`` (the palm side), X = Y x Z.  A positive X rotation therefore curls
a finger toward its palm side (flexion); Z rotations spread it (abduction).
"""
from dataclasses import dataclass, field

import numpy as np

DEG = np.pi / 180.0


@dataclass
class FingerSpec:
    name: str
    base: tuple          # MCP (or thumb CMC) joint, metres
    direction: tuple     # rest direction of the first phalanx
    lengths: tuple       # phalanx lengths, metres (3 segments)
    radius: float        # proximal radius, metres; tapers toward the tip
    palm_side: tuple = (0.0, 0.0, -1.0)   # bone Z axis (flexion side)


def _default_fingers():
    return [
        FingerSpec("index", (-0.0285, 0.092, 0.0), (-0.10, 1.0, 0.0), (0.042, 0.025, 0.021), 0.0086),
        FingerSpec("middle", (-0.0095, 0.096, 0.0), (0.0, 1.0, 0.0), (0.046, 0.029, 0.022), 0.0088),
        FingerSpec("ring", (0.0095, 0.093, 0.0), (0.08, 1.0, 0.0), (0.043, 0.027, 0.021), 0.0083),
        FingerSpec("little", (0.0275, 0.085, 0.0), (0.17, 1.0, 0.0), (0.034, 0.020, 0.019), 0.0072),
    ]


@dataclass
class HandSpec:
    """Parameters of the procedural hand (the hand-design prototyping knobs)."""
    fingers: list = field(default_factory=_default_fingers)
    thumb: FingerSpec = field(default_factory=lambda: FingerSpec(
        "thumb", (-0.017, 0.018, -0.007), (-0.55, 0.78, -0.30), (0.044, 0.032, 0.027), 0.0118,
        palm_side=(0.72, 0.15, -0.68)))
    palm_half_width: float = 0.036      # metres, at the knuckles
    palm_thickness: float = 0.026       # metres
    wrist_half_width: float = 0.030
    mcp_torsion: bool = False           # optional MCP torsion DOF (bone Y)
    voxel_size: float = 0.0021          # skin remesh resolution, metres
    taper: float = 0.9                  # radius ratio from one phalanx to the next

    def finger_list(self):
        return [self.thumb] + list(self.fingers)


# anatomical bounds, radians: (flexion X, abduction Z, torsion Y)
MCP_LIMITS = {"X": (-20 * DEG, 90 * DEG), "Z": (-20 * DEG, 20 * DEG), "Y": (-10 * DEG, 10 * DEG)}
PIP_LIMITS = {"X": (-5 * DEG, 105 * DEG)}
DIP_LIMITS = {"X": (-5 * DEG, 80 * DEG)}
CMC_LIMITS = {"X": (-25 * DEG, 50 * DEG), "Z": (-35 * DEG, 35 * DEG)}
THUMB_MCP_LIMITS = {"X": (-10 * DEG, 60 * DEG)}
THUMB_IP_LIMITS = {"X": (-15 * DEG, 80 * DEG)}
ROOT_LIMITS = {"X": (-np.pi, np.pi), "Y": (-np.pi, np.pi), "Z": (-np.pi, np.pi)}


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def skeleton(spec=None):
    """Bones as dicts: name, parent, head, tail, z (roll axis), limits, connect.

    ``limits`` maps an unlocked Euler axis ('X', 'Y', 'Z') to (min, max)
    radians; the root additionally has unlocked location.
    """
    spec = spec or HandSpec()
    bones = [dict(name="wrist", parent=None, head=np.zeros(3), tail=np.array([0.0, 0.05, 0.0]),
                  z=np.array([0.0, 0.0, -1.0]), limits=dict(ROOT_LIMITS), connect=False, root=True)]
    for fs in spec.finger_list():
        thumb = fs.name == "thumb"
        lims = ([CMC_LIMITS, THUMB_MCP_LIMITS, THUMB_IP_LIMITS] if thumb else
                [{k: v for k, v in MCP_LIMITS.items() if k != "Y" or spec.mcp_torsion},
                 PIP_LIMITS, DIP_LIMITS])
        d = _unit(fs.direction)
        z = _unit(fs.palm_side)
        z = _unit(z - d * (z @ d))
        p = np.asarray(fs.base, float)
        parent = "wrist"
        for s, (length, lim) in enumerate(zip(fs.lengths, lims)):
            name = f"{fs.name}.{s + 1:02d}"
            # later phalanges bend slightly toward the palm at rest (natural cascade)
            tail = p + d * length
            bones.append(dict(name=name, parent=parent, head=p.copy(), tail=tail, z=z.copy(),
                              limits=dict(lim), connect=s > 0, root=False,
                              radius=fs.radius * spec.taper ** s))
            parent, p = name, tail
    return bones


def skin_parts(spec=None):
    """Overlapping closed trimesh parts whose union is the skin (build.py
    unions them with Blender's voxel remesh): a rounded palm slab and one
    capsule per phalanx (the thumb's first one forms the thenar eminence)."""
    import trimesh
    spec = spec or HandSpec()
    bones = skeleton(spec)
    t = 0.5 * spec.palm_thickness
    centers, radii = [], []
    for x in (-spec.wrist_half_width, spec.wrist_half_width):
        centers.append((x * 0.8, 0.010, 0.0)); radii.append(t)
    centers.append((0.0, -0.004, 0.0)); radii.append(t)
    for b in bones:
        if b["name"].endswith(".01") and not b["name"].startswith("thumb"):
            centers.append(b["head"] - np.array([0.0, 0.004, 0.0])); radii.append(t * 0.95)
    pts = []
    ico = np.asarray(trimesh.creation.icosphere(3).vertices)
    for c, r in zip(centers, radii):
        pts.append(np.asarray(c) + ico * np.array([r * 0.55, r * 0.55, r]))
    parts = [trimesh.convex.convex_hull(np.vstack(pts))]
    # thenar eminence and thumb web: a hull around the thumb's first phalanx
    # and the palm edge below the index knuckle (keeps the skin genus 0)
    th = [b for b in bones if b["name"] == "thumb.01"][0]
    web = [th["head"] + ico * th["radius"] * 1.15, th["tail"] + ico * th["radius"] * 0.95,
           np.array([-spec.palm_half_width * 0.75, 0.055, -0.002]) + ico * t * 0.8,
           np.array([-spec.wrist_half_width * 0.6, 0.01, -0.004]) + ico * t * 0.9]
    parts.append(trimesh.convex.convex_hull(np.vstack(web)))
    for b in bones[1:]:
        h, tl = b["head"], b["tail"]
        L = np.linalg.norm(tl - h)
        r = b["radius"]
        cap = trimesh.creation.capsule(height=L, radius=r, count=[24, 24])
        # trimesh capsules run along +Z from 0 to height
        V = np.asarray(cap.vertices, float)
        V[:, 2] -= V[:, 2].min() + r
        z = _unit(tl - h)
        x = _unit(np.cross(b["z"], z)) if abs(b["z"] @ z) < 0.99 else _unit(np.cross([1, 0, 0], z))
        y = np.cross(z, x)
        # flatten the pad side a little
        V[:, 1] *= 0.9
        P = h + V @ np.vstack([x, y, z])
        parts.append(trimesh.Trimesh(P, np.asarray(cap.faces), process=False))
    return parts


def _segment_distance(P, a, b):
    ab = b - a
    t = np.clip(((P - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(P - (a + t[:, None] * ab), axis=1)


def skin_weights(V, spec=None, influences=4, softness=0.28):
    """Normalized LBS weights (V, B) for skin vertices V from distances to
    the bones (the wrist bone owns the palm: segments wrist -> each knuckle).
    A soft-min over distances divided by the local radius; ``influences``
    largest kept."""
    spec = spec or HandSpec()
    bones = skeleton(spec)
    V = np.asarray(V, float)
    D = np.empty((len(V), len(bones)))
    palm = [(np.array([x, 0.0, 0.0]), b["head"]) for b in bones[1:] if b["name"].endswith(".01")
            for x in (0.0,)]
    D[:, 0] = np.min([_segment_distance(V, a, b) for a, b in palm], axis=0)
    for i, b in enumerate(bones[1:], start=1):
        D[:, i] = _segment_distance(V, b["head"], b["tail"])
    scale = np.array([spec.palm_thickness * 0.5] + [b["radius"] for b in bones[1:]])
    d = D / scale
    logits = -(d - d.min(axis=1, keepdims=True)) / softness
    W = np.exp(logits)
    if influences < W.shape[1]:
        cut = np.sort(W, axis=1)[:, -influences][:, None]
        W[W < cut] = 0.0
    W /= W.sum(axis=1, keepdims=True)
    return W, [b["name"] for b in bones]
