# SPDX-License-Identifier: GPL-3.0-or-later
"""The default contact set of the default hand, and default mug anchors.

``default_patches(hand_mesh, spec)`` paints the pads of the distal and
middle phalanges and the palm of the rest hand as surface-point sets, each
with an axis along its bone (so a transfer's direction click means "the
finger points this way").  ``MUG_ANCHORS`` places each patch on the mug for
a cylindrical power grasp opposite the handle: per patch, the azimuth and
height (mug frame, degrees and metres) of the first axis point, and the
azimuth step toward which the bone direction points.  The values were
designed as a wrap opposite the handle, then refined by
``assets/refine_anchors.py`` (each round moves every anchor to where the
solved hand put the patch's axis; 9 rounds).
No bpy; world = the hand's rest frame (the default scene puts the hand rig
at the origin).
"""
import numpy as np

from .hand import HandSpec, skeleton

# name -> (bone, radius of the painted disk (m), points, position along the bone)
PATCHES = {
    "palm": ("wrist", 0.021, 500, None),
    "thumb tip": ("thumb.03", 0.0085, 160, 0.55),
    "index tip": ("index.03", 0.0075, 140, 0.55),
    "middle tip": ("middle.03", 0.0075, 140, 0.55),
    "ring tip": ("ring.03", 0.0072, 140, 0.55),
    "little tip": ("little.03", 0.0065, 120, 0.55),
    "index middle": ("index.02", 0.0075, 110, 0.5),
    "middle middle": ("middle.02", 0.0078, 110, 0.5),
    "ring middle": ("ring.02", 0.0074, 110, 0.5),
    "little middle": ("little.02", 0.0066, 90, 0.5),
}

# patch -> (azimuth of a_1 (deg), height of a_1 (m), azimuth step toward (deg), height step (m))
MUG_ANCHORS = {
    "palm": (183.9, 0.033, 12.0, 0.005),
    "thumb tip": (98.5, 0.0706, -12.0, -0.0056),
    "index tip": (312.3, 0.079, 12.0, -0.0026),
    "middle tip": (325.6, 0.0574, 12.0, -0.0022),
    "ring tip": (318.8, 0.0393, 12.0, -0.002),
    "little tip": (296.2, 0.0225, 12.0, -0.0017),
    "index middle": (282.6, 0.0837, 12.0, -0.002),
    "middle middle": (292.1, 0.0633, 12.0, -0.0022),
    "ring middle": (287.0, 0.0442, 12.0, -0.0019),
    "little middle": (269.0, 0.0261, 12.0, -0.0015),
}


def _bone(bones, name):
    return [b for b in bones if b["name"] == name][0]


def default_patches(mesh, spec=None, seed=0, density=1.0):
    """{name: (faces, bary, axis)} on the rest hand (a SurfaceMesh):
    area-uniform random points on the pad disk and a two-point axis along
    the bone through the disk centre."""
    from contact_edit_ext.contact_edit.pairing import ray_hits   # loaded by scripts/extpath
    spec = spec or HandSpec()
    bones = skeleton(spec)
    rng = np.random.default_rng(seed)
    C = mesh.positions(np.arange(mesh.n_faces), np.full((mesh.n_faces, 3), 1 / 3))
    area = 0.5 * np.linalg.norm(np.cross(mesh.V[mesh.F[:, 1]] - mesh.V[mesh.F[:, 0]],
                                         mesh.V[mesh.F[:, 2]] - mesh.V[mesh.F[:, 0]]), axis=1)
    out = {}
    for name, (bone, radius, n, along) in PATCHES.items():
        b = _bone(bones, bone)
        z = b["z"]
        if along is None:                      # palm: centre of the palm, facing -Z
            origin, direction, ydir = np.array([0.0, 0.052, 0.0]), np.array([0.0, 0, -1]), np.array([0.0, 1, 0])
        else:
            origin = b["head"] + along * (b["tail"] - b["head"])
            direction = z
            ydir = (b["tail"] - b["head"]) / np.linalg.norm(b["tail"] - b["head"])
        f, bc, _ = ray_hits(mesh, origin[None], direction[None])
        if f[0] < 0:
            raise RuntimeError(f"no skin under {name}")
        p = mesh.positions(f, bc)[0]
        sel = np.flatnonzero((np.linalg.norm(C - p, axis=1) < radius) & (mesh.face_normals @ direction > 0.25))
        n = int(round(n * density))
        faces = rng.choice(sel, n, p=area[sel] / area[sel].sum())
        bary = rng.dirichlet([1, 1, 1], n)
        a0 = mesh.closest_points([p - 0.5 * radius * ydir])
        a1 = mesh.closest_points([p + 0.5 * radius * ydir])
        out[name] = (faces, bary, [(a0[0][0], a0[1][0]), (a1[0][0], a1[1][0])])
    return out


def mug_anchor_points(name, mug_radius, placement=(0, 0, 0)):
    """World positions (start, toward) of a patch's anchors just outside the
    mug wall (the caller snaps them to the surface with closest_points)."""
    az, h, daz, dh = MUG_ANCHORS[name]
    r = mug_radius + 0.001

    def at(a, z):
        a = np.radians(a)
        return np.array([r * np.cos(a), r * np.sin(a), z]) + np.asarray(placement, float)

    return at(az, h), at(az + daz, h + dh)


def default_mug_pairs(hand, mug, mug_location, names=None, density=1.0, errors=None):
    """The default contact set packed as AE patches on ``hand`` (rest skin,
    SurfaceMesh) and transferred (mirrored) onto ``mug`` (SurfaceMesh, world)
    at MUG_ANCHORS: a list of ContactPair.  ``names`` restricts the set;
    patches whose transfer hit the rim are reported into ``errors``."""
    from contact_edit_ext.contact_edit import AEPatch
    from contact_edit_ext.contact_edit.pairing import ContactPair
    from .objects import MUG
    pairs = []
    for name, (f, b, axis) in default_patches(hand, density=density).items():
        if names is not None and name not in names:
            continue
        patch = AEPatch.from_points(hand, f, b, axis=axis, name=name)
        s, w = mug_anchor_points(name, MUG["radius"], mug_location)
        sf, sb = mug.closest_points([s])
        tf, tb = mug.closest_points([w])
        moved = patch.transfer(mug, (sf[0], sb[0]), (tf[0], tb[0]), mirror=True)
        if moved.hit_boundary.any() and errors is not None:
            errors.append(f"{name}: {int(moved.hit_boundary.sum())} points hit the mug rim")
        pairs.append(ContactPair.from_transfer(patch, moved))
    return pairs
