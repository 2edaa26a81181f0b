# SPDX-License-Identifier: GPL-3.0-or-later
"""The default contact set of the default hand, and default mug anchors.

``default_patches(hand_mesh, spec)`` paints the pads of the distal and
middle phalanges and the palm of the rest hand as surface-point sets, each
with an axis along its bone (so a transfer's direction click means "the
finger points this way").  ``MUG_ANCHORS`` places each patch on the mug for
a cylindrical power grasp opposite the handle: per patch, the azimuth and
height (mug frame, degrees and metres) of the first axis point, and the
azimuth step toward which the bone direction points.  The values were
designed as a wrap opposite the handle, then refined in 9 rounds, each
moving every anchor to where the solved hand put the patch's axis (the
mug's table predates ``assets/refine_anchors.py``, which does not rewrite
it).

``OBJECT_ANCHORS`` places the set on the other default objects (box,
sphere, cylinder, rock, scissors) in the same (azimuth, height, azimuth
step, height step) terms about each object's vertical axis through its
origin (the centre of its base), or as (start xyz, toward xyz) offsets from
the origin: wraps for the box, sphere and cylinder, a grasp from above for
the low rock (palm on top, given as xyz points; fingers down its +Y side),
a three-fingertip pinch across the scissors' +X ring (xyz points).  The
anchor points are the outermost surface points on horizontal rays toward
that axis, or the surface points closest to the xyz points
(:func:`anchor_points`).  Designed and refined by
``assets/refine_anchors.py`` (``--write`` rewrites the table below).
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


# object -> {patch: (azimuth of a_1 (deg), height of a_1 (m), azimuth step (deg), height step (m))}
# BEGIN OBJECT_ANCHORS (written by assets/refine_anchors.py --write)
OBJECT_ANCHORS = {
    "CE_Box": {
        "palm": (189.2, 0.0309, 33.3, 0.0089),
        "thumb tip": (72.6, 0.0644, -10.8, -0.0062),
        "index tip": (349.8, 0.0753, 12.9, -0.0015),
        "middle tip": (10.2, 0.0554, 12.8, -0.0014),
        "ring tip": (358.2, 0.0379, 13.0, -0.0011),
        "little tip": (334.6, 0.0203, 11.6, -0.0007),
        "index middle": (313.8, 0.0785, 12.2, -0.0011),
        "middle middle": (324.0, 0.0599, 13.2, -0.0014),
        "ring middle": (317.7, 0.0411, 11.8, -0.0010),
        "little middle": (301.7, 0.0219, 12.3, -0.0005),
    },
    "CE_Sphere": {
        "palm": (182.5, 0.0231, 28.2, 0.0093),
        "thumb tip": (88.5, 0.0546, -8.9, -0.0057),
        "index tip": (339.3, 0.0657, 9.9, -0.0044),
        "middle tip": (335.6, 0.0471, 10.2, -0.0024),
        "ring tip": (326.9, 0.0302, 10.5, -0.0008),
        "little tip": (307.4, 0.0129, 13.1, -0.0006),
        "index middle": (298.2, 0.0742, 14.7, -0.0028),
        "middle middle": (300.4, 0.0533, 11.0, -0.0019),
        "ring middle": (293.4, 0.0332, 10.0, -0.0009),
        "little middle": (272.7, 0.0151, 10.1, -0.0007),
    },
    "CE_Cylinder": {
        "palm": (189.6, 0.0437, 36.6, 0.0090),
        "thumb tip": (72.4, 0.0774, -6.1, -0.0080),
        "index tip": (358.9, 0.0872, 13.7, -0.0015),
        "middle tip": (15.0, 0.0676, 13.9, -0.0015),
        "ring tip": (5.5, 0.0494, 13.4, -0.0014),
        "little tip": (338.2, 0.0328, 12.5, -0.0008),
        "index middle": (319.0, 0.0906, 13.4, -0.0012),
        "middle middle": (329.5, 0.0720, 14.7, -0.0014),
        "ring middle": (322.1, 0.0531, 13.6, -0.0012),
        "little middle": (301.8, 0.0349, 11.5, -0.0006),
    },
    "CE_Rock": {
        "palm": ((0.0009, -0.0148, 0.0636), (0.0025, 0.0059, 0.0673)),
        "thumb tip": (218.4, 0.0178, 28.0, 0.0044),
        "index tip": (132.9, 0.0208, 3.6, -0.0059),
        "middle tip": (102.1, 0.0186, 0.5, -0.0064),
        "ring tip": (79.2, 0.0193, 0.5, -0.0054),
        "little tip": (54.1, 0.0215, 1.9, -0.0054),
        "index middle": (126.7, 0.0413, 1.8, -0.0062),
        "middle middle": (101.6, 0.0396, -0.2, -0.0052),
        "ring middle": (77.5, 0.0392, 0.1, -0.0055),
        "little middle": (48.0, 0.0393, 2.2, -0.0062),
    },
    "CE_Scissors": {
        "thumb tip": ((0.0220, -0.0200, 0.0100), (0.0220, -0.0200, 0.0000)),
        "index tip": ((0.0140, 0.0200, 0.0100), (0.0140, 0.0200, 0.0000)),
        "middle tip": ((0.0320, 0.0200, 0.0100), (0.0320, 0.0200, 0.0000)),
    },
}
# END OBJECT_ANCHORS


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


def anchor_points(mesh, location, anchor):
    """World (start, toward) anchor points of one OBJECT_ANCHORS entry on
    ``mesh`` (SurfaceMesh, world).  An entry (start, toward) of two xyz
    offsets from ``location`` (m) gives the closest surface points to them;
    an entry (azimuth, height, azimuth step, height step) the first hits of
    horizontal rays cast
    from 0.5 m out toward the object's vertical axis through ``location``
    (so the outermost surface at that azimuth and height); where the ray
    misses (under a rounded bottom), the surface point closest to the
    point 5 cm out along it."""
    from contact_edit_ext.contact_edit.pairing import ray_hits
    c = np.asarray(location, float)
    if len(anchor) == 2:                   # (start xyz, toward xyz) about location: closest points
        f, b = mesh.closest_points(c + np.asarray(anchor, float))
        return [(int(f[0]), b[0]), (int(f[1]), b[1])]
    az, h, daz, dh = anchor
    out = []
    for a, z in ((az, h), (az + daz, h + dh)):
        u = np.array([np.cos(np.radians(a)), np.sin(np.radians(a)), 0.0])
        f, b, _ = ray_hits(mesh, (c + [0.0, 0.0, z] + 0.5 * u)[None], -u[None])
        if f[0] < 0:                       # below a rounded bottom: the closest point instead
            f, b = mesh.closest_points((c + [0.0, 0.0, z] + 0.05 * u)[None])
        out.append((int(f[0]), b[0]))
    return out


def _transferred_pairs(hand, obj, anchors_of, names, density, errors, label):
    from contact_edit_ext.contact_edit import AEPatch
    from contact_edit_ext.contact_edit.pairing import ContactPair
    pairs = []
    for name, (f, b, axis) in default_patches(hand, density=density).items():
        if names is not None and name not in names:
            continue
        anchors = anchors_of(name)
        if anchors is None:
            continue
        patch = AEPatch.from_points(hand, f, b, axis=axis, name=name)
        moved = patch.transfer(obj, *anchors, mirror=True)
        if moved.hit_boundary.any() and errors is not None:
            errors.append(f"{name}: {int(moved.hit_boundary.sum())} points hit the {label} rim")
        pairs.append(ContactPair.from_transfer(patch, moved))
    return pairs


def default_object_pairs(hand, obj, obj_name, location, names=None, density=1.0, errors=None, anchors=None):
    """The default contact set transferred (mirrored) onto the default object
    ``obj_name`` (e.g. 'CE_Box'; SurfaceMesh ``obj``, world, origin at
    ``location``) at its OBJECT_ANCHORS (or ``anchors``, same form): a list
    of ContactPair for the patches that have an anchor (``names`` restricts
    them).  The mug uses :func:`default_mug_pairs`."""
    table = OBJECT_ANCHORS[obj_name] if anchors is None else anchors

    def anchors_of(name):
        return anchor_points(obj, location, table[name]) if name in table else None

    return _transferred_pairs(hand, obj, anchors_of, names, density, errors, obj_name)


def default_mug_pairs(hand, mug, mug_location, names=None, density=1.0, errors=None):
    """The default contact set packed as AE patches on ``hand`` (rest skin,
    SurfaceMesh) and transferred (mirrored) onto ``mug`` (SurfaceMesh, world)
    at MUG_ANCHORS: a list of ContactPair.  ``names`` restricts the set;
    patches whose transfer hit the rim are reported into ``errors``."""
    from .objects import MUG

    def anchors_of(name):
        s, w = mug_anchor_points(name, MUG["radius"], mug_location)
        sf, sb = mug.closest_points([s])
        tf, tb = mug.closest_points([w])
        return (sf[0], sb[0]), (tf[0], tb[0])

    return _transferred_pairs(hand, mug, anchors_of, names, density, errors, "mug")
