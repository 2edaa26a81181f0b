# SPDX-License-Identifier: GPL-3.0-or-later
"""Contact maps as they come from capture and datasets (thesis §8.2, §9.1)
into contact patches, without bpy.

A *contact map* is one scalar per mesh vertex (V,) float64 — a painted
vertex colour or float attribute, a ContactDB-style thermal map (values in
[0, 1]), a per-vertex property file, or an image texture sampled over the
mesh's UVs (:func:`sample_texture`).  :func:`regions` thresholds it: the
faces whose three vertices reach the threshold, split into edge-connected
components, components smaller than ``min_area`` (mesh units²) dropped.
:func:`boundary_patches` packs each region as a Boundary patch (thesis 4.2:
one loop per boundary component of the region, so a region with a hole has
two loops; the hole rule of :mod:`.loops` fills gaps at most ``noise`` × the
region's area), and :func:`import_map` turns those into AE patches with
their default axes (:func:`.convert.convert`), or keeps them as Boundary
patches.

Property files (:func:`read_property_file`): ``.npy`` holding (V,),
``.npz`` with key ``contact`` (or the only array in it), ``.ply`` with a
per-vertex scalar property (parsed by trimesh's PLY reader: its raw
per-vertex table in ``metadata['_ply_raw']``; property ``contact`` or the
only non-geometry scalar property, else the mean of the vertex colours,
scaled to [0, 1] for 8-bit colours).  Units: the mesh's; UVs in [0, 1]
with v = 0 at the bottom row of the image (Blender's convention).
"""
import os
from dataclasses import dataclass, field

import numpy as np

from . import args
from .errors import ContactEditError
from .loops import NOISE, _face_components, face_areas
from .mesh import SurfaceMesh

MODELS = ("AE", "Boundary")
# vertex properties of a .ply that are geometry, not a contact value
PLY_GEOMETRY = {"x", "y", "z", "nx", "ny", "nz", "s", "t", "u", "v", "texture_u", "texture_v",
                "red", "green", "blue", "alpha", "r", "g", "b", "a"}


@dataclass(frozen=True)
class ContactRegion:
    """One connected region of a thresholded contact map: ``faces`` bool
    (m,) of the mesh, ``vertices`` int64 (its faces' vertices), ``area`` in
    mesh units², ``peak``: the largest map value on it."""
    faces: np.ndarray
    vertices: np.ndarray
    area: float
    peak: float


@dataclass
class MapImport:
    """What :func:`import_map` made: the ``regions`` kept (largest first),
    one ``patches`` entry per region (AE or Boundary), and ``dropped``: the
    number of regions below the minimum area."""
    regions: list
    patches: list
    dropped: int = 0
    boundaries: list = field(default_factory=list)

    @property
    def areas(self):
        return [r.area for r in self.regions]


# ---------------------------------------------------------------- scalar maps
def check_values(mesh, values, what="contact map"):
    """Validated per-vertex scalars (V,) float64: one finite value per vertex."""
    try:
        v = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ContactEditError(f"The {what} must be numbers, one per vertex") from None
    if v.ndim == 2 and v.shape[1] == 1:
        v = v[:, 0]
    if v.ndim != 1:
        raise ContactEditError(f"The {what} must hold one value per vertex, got an array of shape {v.shape}")
    if len(v) != mesh.n_vertices:
        raise ContactEditError(f"The {what} has {len(v)} values but the mesh has {mesh.n_vertices} vertices "
                               f"(was it made for another mesh?)")
    bad = ~np.isfinite(v)
    if bad.any():
        raise ContactEditError(f"The {what} has {int(bad.sum())} values that are NaN or infinite "
                               f"(first at vertex {int(np.flatnonzero(bad)[0])})")
    return v


def regions(mesh, values, threshold, min_area=0.0):
    """Connected regions of ``values >= threshold``: faces whose three
    vertices pass, split into components joined across edges; regions of
    area below ``min_area`` (mesh units²) dropped.  Returns (regions,
    largest first; number dropped).  No passing face is a ContactEditError
    saying which values the map has."""
    if not isinstance(mesh, SurfaceMesh):
        raise ContactEditError(f"mesh must be a SurfaceMesh, got {type(mesh).__name__}")
    v = check_values(mesh, values)
    t = args.number("threshold", threshold)
    min_area = args.number("min_area", min_area, lo=0.0)
    fin = (v[mesh.F] >= t).all(axis=1)
    if not fin.any():
        raise ContactEditError(f"No triangle has all three vertices at or above the threshold {t:g} "
                               f"(the map's values run from {v.min():.4g} to {v.max():.4g}): lower the threshold")
    lab = _face_components(mesh, fin)
    ff = np.flatnonzero(fin)
    n = int(lab[ff].max()) + 1
    area = np.bincount(lab[ff], weights=face_areas(mesh)[ff], minlength=n)
    keep = np.flatnonzero(area >= min_area)
    if not len(keep):
        raise ContactEditError(f"Every region of the map above the threshold is smaller than the minimum "
                               f"area {min_area:g} (the largest is {area.max():.4g}): lower the minimum area")
    out = []
    for c in keep[np.argsort(-area[keep], kind="stable")]:
        faces = lab == c
        verts = np.unique(mesh.F[faces])
        out.append(ContactRegion(faces, verts, float(area[c]), float(v[verts].max())))
    return out, int(n - len(keep))


def boundary_patches(mesh, found, name="Contact", step=1, noise=NOISE):
    """One :class:`.boundary.BoundaryPatch` per region (its loops from the
    region's boundary edges: several for a region with holes), named
    ``name``, ``name.001``, ..."""
    from .boundary import BoundaryPatch
    return [BoundaryPatch.fit(mesh, _mask(mesh, r), step=step, name=_name(name, i), noise=noise)
            for i, r in enumerate(found)]


def _mask(mesh, region):
    m = np.zeros(mesh.n_vertices, bool)
    m[region.vertices] = True
    return m


def _name(name, i):
    return name if i == 0 else f"{name}.{i:03d}"


def import_map(mesh, values, threshold, min_area=0.0, model="AE", name="Contact", noise=NOISE):
    """Contact map -> patches: :func:`regions`, one Boundary patch per
    region (:func:`boundary_patches`), converted to ``model`` ('AE': the
    area's vertices packed with the default axis; 'Boundary': kept).
    Returns a :class:`MapImport` (``boundaries``: the Boundary patches)."""
    from .convert import convert
    if model not in MODELS:
        raise ContactEditError(f"Unknown contact model {model!r}: choose AE or Boundary")
    found, dropped = regions(mesh, values, threshold, min_area)
    bounds = boundary_patches(mesh, found, name, noise=noise)
    made = bounds if model == "Boundary" else [convert(b, "AE") for b in bounds]
    return MapImport(found, made, dropped, bounds)


def area_iou(mesh, faces_a, faces_b):
    """Intersection over union by surface area of two boolean face masks."""
    fa = face_areas(mesh)
    a, b = np.asarray(faces_a, bool), np.asarray(faces_b, bool)
    union = float(fa[a | b].sum())
    return float(fa[a & b].sum()) / union if union > 0 else 1.0


# ---------------------------------------------------------------- textures
def image_values(image, channel=None):
    """(H, W) float64 of an image array (H, W) or (H, W, C): ``channel`` an
    index, or None for the mean of the colour channels (alpha ignored)."""
    img = np.asarray(image, dtype=float)
    if img.ndim == 2:
        img = img[:, :, None]
    if img.ndim != 3 or img.shape[0] < 1 or img.shape[1] < 1 or img.shape[2] < 1:
        raise ContactEditError(f"The image must be an (H, W) or (H, W, channels) array, got shape {img.shape}")
    if not np.isfinite(img).all():
        raise ContactEditError("The image has NaN or infinite pixels")
    C = img.shape[2]
    if channel is None:
        return img[:, :, :3].mean(axis=2) if C >= 3 else img[:, :, 0]
    c = args.number("channel", channel, lo=0, hi=C - 1, integer=True)
    return img[:, :, c]


def bilinear(values, uv, wrap=True):
    """Bilinear lookup of an (H, W) image at UVs (n, 2): pixel centres at
    ((j + 0.5) / W, (i + 0.5) / H), row 0 at v = 0; ``wrap`` repeats the
    image outside [0, 1] (Blender's Repeat extension), else edges clamp."""
    H, W = values.shape
    uv = np.asarray(uv, float)
    x = uv[:, 0] * W - 0.5
    y = uv[:, 1] * H - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)

    def idx(i, n):
        return np.mod(i, n) if wrap else np.clip(i, 0, n - 1)
    xa, xb, ya, yb = idx(x0, W), idx(x0 + 1, W), idx(y0, H), idx(y0 + 1, H)
    top = values[ya, xa] * (1 - fx) + values[ya, xb] * fx
    bot = values[yb, xa] * (1 - fx) + values[yb, xb] * fx
    return top * (1 - fy) + bot * fy


def sample_texture(mesh, corner_uv, image, channel=None, wrap=True):
    """Per-vertex map (V,) of an image texture: the image (H, W[, C], row 0
    at v = 0) sampled bilinearly at each face corner's UV (``corner_uv``
    (m, 3, 2), in the mesh's triangle order), averaged over the corners of
    each vertex (vertices on UV seams get the mean of their corners)."""
    uv = np.asarray(corner_uv, dtype=float)
    if uv.shape != (mesh.n_faces, 3, 2):
        raise ContactEditError(f"The UVs must be one (u, v) per triangle corner, shape ({mesh.n_faces}, 3, 2); "
                               f"got {uv.shape}")
    if not np.isfinite(uv).all():
        raise ContactEditError("The UV map has NaN or infinite coordinates")
    vals = bilinear(image_values(image, channel), uv.reshape(-1, 2), wrap)
    corners = mesh.F.reshape(-1)
    total = np.bincount(corners, weights=vals, minlength=mesh.n_vertices)
    count = np.bincount(corners, minlength=mesh.n_vertices)
    return np.divide(total, count, out=np.zeros(mesh.n_vertices), where=count > 0)


# ---------------------------------------------------------------- property files
def read_property_file(path, key=None):
    """Per-vertex scalars (n,) float64 from a ``.npy`` / ``.npz`` / ``.ply``
    file (``key``: the array or property name; see the module docstring).
    The count is checked against the mesh by :func:`check_values`."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".npy", ".npz", ".ply"):
        raise ContactEditError(f"{path}: contact map files are .npy, .npz or .ply")
    if not os.path.isfile(path):
        raise ContactEditError(f"{path}: no such file")
    try:
        if ext == ".npy":
            return _scalars(np.load(path, allow_pickle=False), path)
        if ext == ".npz":
            with np.load(path, allow_pickle=False) as z:
                names = list(z.files)
                pick = key or ("contact" if "contact" in names else (names[0] if len(names) == 1 else None))
                if pick not in names:
                    raise ContactEditError(f"{path}: no array {key or 'contact'!r} "
                                           f"(it holds {', '.join(names) or 'none'})")
                return _scalars(z[pick], f"{path}[{pick}]")
        return _ply_values(path, key)
    except ContactEditError:
        raise
    except (OSError, ValueError, KeyError, EOFError) as e:
        raise ContactEditError(f"{path}: cannot read it ({type(e).__name__}: {e})") from None


def _scalars(a, where):
    a = np.asarray(a)
    if a.dtype.kind not in "biuf":
        raise ContactEditError(f"{where}: holds {a.dtype} values, not numbers")
    a = a.astype(float)
    if a.ndim == 2 and a.shape[1] == 1:
        a = a[:, 0]
    if a.ndim != 1:
        raise ContactEditError(f"{where}: needs one value per vertex, got an array of shape {a.shape}")
    return a


def _ply_values(path, key):
    import trimesh
    loaded = trimesh.load(path, file_type="ply", process=False, maintain_order=True)
    raw = getattr(loaded, "metadata", {}).get("_ply_raw", {}).get("vertex", {}).get("data")
    if raw is None or raw.dtype.names is None:
        raise ContactEditError(f"{path}: no per-vertex data in the file")
    names = list(raw.dtype.names)
    scalar = [n for n in names if raw.dtype[n].shape == ()]
    if key is not None:
        if key not in scalar:
            raise ContactEditError(f"{path}: no per-vertex property {key!r} (it has {', '.join(scalar)})")
        return _scalars(raw[key], f"{path}[{key}]")
    if "contact" in scalar:
        return _scalars(raw["contact"], f"{path}[contact]")
    extra = [n for n in scalar if n.lower() not in PLY_GEOMETRY]
    if len(extra) == 1:
        return _scalars(raw[extra[0]], f"{path}[{extra[0]}]")
    if extra:
        raise ContactEditError(f"{path}: several per-vertex properties ({', '.join(extra)}): name one")
    rgb = [n for n in ("red", "green", "blue") if n in scalar]
    if not rgb:
        raise ContactEditError(f"{path}: no per-vertex contact value or colour in the file")
    col = np.stack([raw[n].astype(float) for n in rgb], axis=1)
    scale = 255.0 if raw.dtype[rgb[0]].kind in "iu" else 1.0
    return col.mean(axis=1) / scale
