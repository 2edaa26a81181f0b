# SPDX-License-Identifier: GPL-3.0-or-later
"""The dataset export format (thesis §8.2: annotated hand-object data), no bpy.

A :class:`Dataset` holds every contact patch of some objects (the model's
own parameters — what its ``to_dict`` stores — and its reconstructed points
as rest-mesh face + barycentric + object-space position), the pair sets
between a hand and an object with their metrics, the hand poses (joint angle
per DOF as the rig reads them, and the armature's world matrix as the root)
and file-level metrics.  It is written as JSON (human-readable: numpy arrays
as ``{"dtype", "shape", "data"}``, floats as Python's shortest repr, which
reads back to the same float64) and/or ``.npz`` (every array under its path,
e.g. ``patches/3/faces``, the rest as JSON in the ``meta`` entry with
``{"npz": key}`` in place of each array).  :func:`read` gives back the same
structures: :func:`same` is True, arrays bit-identical with their dtypes.
Units: the objects' (Blender: scene units, metres for the default assets);
angles in radians.  The format page is docs/format.md.
"""
import json
import os
from dataclasses import dataclass, field, fields

import numpy as np

from .errors import ContactEditError

SCHEMA_VERSION = 1
FORMAT = "contact_edit.dataset"
FORMATS = ("JSON", "NPZ", "BOTH")
_DTYPES = {"float64", "float32", "int64", "int32", "bool"}


@dataclass
class MeshRecord:
    """An object the export holds patches of: its rest mesh's vertex and
    triangle counts and fingerprint (the topology the patches live on) and
    its world matrix (4, 4) at export."""
    object: str
    n_vertices: int
    n_faces: int
    fingerprint: str
    world: np.ndarray


@dataclass
class PatchRecord:
    """One stored patch.  ``params``: the model's own serialization (AE: the
    axis and, under ``points``, per-point ``axis_index`` (k,) int64, ``r``
    (k,) float64 in mesh units, ``theta`` (k,) radians, ``pack_error`` (k,)
    in mean edge lengths, ``missed`` (k,) bool).  Reconstructed points:
    ``faces`` (k,) int64 rest-mesh triangles, ``bary`` (k, 3) float64,
    ``positions`` (k, 3) float64 object-space rest positions.  ``pairs``
    (k,) int64: index of the paired point on the partner patch (-1 none);
    the partner is (``paired_object``, ``paired_uid``), "" / -1 when none."""
    object: str
    uid: int
    name: str
    model: str
    params: dict
    faces: np.ndarray
    bary: np.ndarray
    positions: np.ndarray
    pairs: np.ndarray
    color: list = field(default_factory=lambda: [1.0, 1.0, 1.0])
    visible: bool = True
    paired_object: str = ""
    paired_uid: int = -1

    @property
    def count(self):
        return len(self.faces)


@dataclass
class GroupRecord:
    """A patch group on ``object``: member uids, the lead first."""
    object: str
    name: str
    members: list


@dataclass
class PairSet:
    """The pairs between one hand and one object: ``patches`` lists
    [hand uid, object uid, number of paired points]; ``metrics`` (JSON
    numbers): ``n_pairs``, ``distance_mean`` / ``distance_max`` (world
    units, between paired points on the posed surfaces at export)."""
    hand: str
    object: str
    patches: list
    metrics: dict = field(default_factory=dict)


@dataclass
class PoseRecord:
    """A hand's pose: ``theta`` (n,) float64, one value per DOF named in
    ``dofs`` (radians for rotations, armature units for the root's
    location), the armature object's world matrix ``root`` (4, 4)."""
    armature: str
    skin: str
    dofs: list
    theta: np.ndarray
    root: np.ndarray
    frame: int = 0


@dataclass
class Dataset:
    meshes: list = field(default_factory=list)
    patches: list = field(default_factory=list)
    groups: list = field(default_factory=list)
    pair_sets: list = field(default_factory=list)
    poses: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)
    source: dict = field(default_factory=dict)
    schema: int = SCHEMA_VERSION

    def patches_of(self, name):
        return [p for p in self.patches if p.object == name]


_LISTS = {"meshes": MeshRecord, "patches": PatchRecord, "groups": GroupRecord, "pair_sets": PairSet,
          "poses": PoseRecord}


# ---------------------------------------------------------------- dict form
def to_dict(ds):
    """The dataset as nested dicts/lists holding numpy arrays."""
    d = {"format": FORMAT, "schema": ds.schema}
    for f in fields(Dataset):
        if f.name == "schema":
            continue
        v = getattr(ds, f.name)
        d[f.name] = [{g.name: getattr(r, g.name) for g in fields(r)} for r in v] if f.name in _LISTS else v
    return d


def from_dict(d):
    """A :class:`Dataset` from :func:`to_dict` output (arrays decoded);
    missing or malformed fields raise ContactEditError naming them."""
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ContactEditError("Not a ContactEdit dataset export (no 'format': 'contact_edit.dataset')")
    schema = d.get("schema")
    if not isinstance(schema, int) or schema < 1:
        raise ContactEditError(f"The dataset has no valid schema version (got {schema!r})")
    if schema > SCHEMA_VERSION:
        raise ContactEditError(f"The dataset was written by a newer ContactEdit (schema {schema}, this one "
                               f"reads up to {SCHEMA_VERSION}): please update")
    out = {}
    for f in fields(Dataset):
        if f.name == "schema":
            continue
        if f.name not in d:
            raise ContactEditError(f"The dataset has no {f.name!r}")
        v = d[f.name]
        if f.name in _LISTS:
            cls = _LISTS[f.name]
            if not isinstance(v, list):
                raise ContactEditError(f"dataset {f.name!r} must be a list")
            names = {g.name for g in fields(cls)}
            recs = []
            for i, r in enumerate(v):
                if not isinstance(r, dict):
                    raise ContactEditError(f"dataset {f.name}[{i}] must be a dict")
                try:
                    recs.append(cls(**{k: r[k] for k in names if k in r}))
                except TypeError as e:
                    raise ContactEditError(f"dataset {f.name}[{i}] is incomplete: {e}") from None
            v = recs
        out[f.name] = v
    return Dataset(schema=schema, **out)


# ---------------------------------------------------------------- JSON
def _enc_json(x):
    if isinstance(x, np.ndarray):
        if x.dtype.name not in _DTYPES:
            raise ContactEditError(f"Internal: cannot export a {x.dtype} array")
        return {"dtype": x.dtype.name, "shape": list(x.shape), "data": x.reshape(-1).tolist()}
    if isinstance(x, dict):
        return {str(k): _enc_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_enc_json(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


def _is_array(x):
    return isinstance(x, dict) and set(x) == {"dtype", "shape", "data"}


def _dec_json(x):
    if _is_array(x):
        if x["dtype"] not in _DTYPES:
            raise ContactEditError(f"The dataset holds an array of unknown type {x['dtype']!r}")
        try:
            return np.array(x["data"], dtype=x["dtype"]).reshape(x["shape"])
        except (TypeError, ValueError) as e:
            raise ContactEditError(f"The dataset holds a malformed array: {e}") from None
    if isinstance(x, dict):
        return {k: _dec_json(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_dec_json(v) for v in x]
    return x


def dumps(ds):
    """JSON text of a dataset (float64 exact: repr round-trip)."""
    try:
        return json.dumps(_enc_json(to_dict(ds)), indent=1, allow_nan=False)
    except ValueError as e:
        raise ContactEditError(f"The dataset holds a NaN or infinite number ({e}): it cannot be exported") from None


def loads(text):
    try:
        d = json.loads(text)
    except ValueError as e:
        raise ContactEditError(f"The dataset file is not valid JSON: {e}") from None
    return from_dict(_dec_json(d))


# ---------------------------------------------------------------- npz
def _enc_npz(x, path, arrays):
    def sub(k):
        return f"{path}/{k}" if path else str(k)
    if isinstance(x, np.ndarray):
        if x.dtype.name not in _DTYPES:
            raise ContactEditError(f"Internal: cannot export a {x.dtype} array")
        arrays[path] = x
        return {"npz": path}
    if isinstance(x, dict):
        return {str(k): _enc_npz(v, sub(k), arrays) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_enc_npz(v, sub(i), arrays) for i, v in enumerate(x)]
    if isinstance(x, np.generic):
        return x.item()
    return x


def _dec_npz(x, z):
    if isinstance(x, dict) and set(x) == {"npz"}:
        if x["npz"] not in z:
            raise ContactEditError(f"The dataset .npz has no array {x['npz']!r}")
        return z[x["npz"]]
    if isinstance(x, dict):
        return {k: _dec_npz(v, z) for k, v in x.items()}
    if isinstance(x, list):
        return [_dec_npz(v, z) for v in x]
    return x


def _npz_payload(ds):
    arrays = {}
    meta = _enc_npz(to_dict(ds), "", arrays)
    return meta, arrays


# ---------------------------------------------------------------- files
def write(ds, path, fmt="BOTH"):
    """Write ``ds`` to ``path`` (its extension is replaced by .json / .npz;
    ``fmt`` JSON, NPZ or BOTH).  Returns the paths written."""
    if fmt not in FORMATS:
        raise ContactEditError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    path = os.fspath(path)
    if not path.strip():
        raise ContactEditError("Give a path for the dataset export")
    base = os.path.splitext(path)[0] if path.lower().endswith((".json", ".npz")) else path
    os.makedirs(os.path.dirname(os.path.abspath(base)) or ".", exist_ok=True)
    out = []
    try:
        if fmt in ("JSON", "BOTH"):
            p = base + ".json"
            text = dumps(ds)
            with open(p + ".tmp", "w") as f:
                f.write(text)
            os.replace(p + ".tmp", p)
            out.append(p)
        if fmt in ("NPZ", "BOTH"):
            p = base + ".npz"
            meta, arrays = _npz_payload(ds)
            with open(p + ".tmp", "wb") as f:
                try:
                    text = json.dumps(meta, allow_nan=False)
                except ValueError as e:
                    raise ContactEditError(f"The dataset holds a NaN or infinite number ({e}): it cannot be "
                                           f"exported") from None
                np.savez_compressed(f, meta=np.array(text), **arrays)
            os.replace(p + ".tmp", p)
            out.append(p)
    except OSError as e:
        raise ContactEditError(f"Cannot write the dataset to {base}: {e.strerror or e}") from None
    return out


def read(path):
    """A :class:`Dataset` from a .json or .npz export."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".json", ".npz"):
        raise ContactEditError(f"{path}: a dataset export is a .json or .npz file")
    if not os.path.isfile(path):
        raise ContactEditError(f"{path}: no such file")
    try:
        if ext == ".json":
            with open(path) as f:
                return loads(f.read())
        with np.load(path, allow_pickle=False) as z:
            if "meta" not in z.files:
                raise ContactEditError(f"{path}: not a ContactEdit dataset (no 'meta' entry)")
            try:
                meta = json.loads(str(z["meta"]))
            except ValueError as e:
                raise ContactEditError(f"{path}: its 'meta' entry is not valid JSON: {e}") from None
            arrays = {k: z[k] for k in z.files if k != "meta"}
        return from_dict(_dec_npz(meta, arrays))
    except ContactEditError:
        raise
    except (OSError, ValueError, EOFError) as e:
        raise ContactEditError(f"{path}: cannot read it ({type(e).__name__}: {e})") from None


# ---------------------------------------------------------------- comparison
def same(a, b):
    """Deep equality of two datasets (or their parts): arrays equal in
    dtype, shape and every bit (NaN == NaN), floats exactly."""
    if hasattr(a, "__dataclass_fields__"):
        return type(a) is type(b) and same(_fields(a), _fields(b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


def _fields(r):
    return {f.name: getattr(r, f.name) for f in fields(r)}


def summary(ds):
    """File-level metrics: counts of objects, patches, points, pairs, missed points."""
    missed = sum(int(np.asarray(p.params.get("points", {}).get("missed", np.zeros(0, bool))).sum())
                 for p in ds.patches)
    return {"objects": len(ds.meshes), "patches": len(ds.patches),
            "points": int(sum(p.count for p in ds.patches)),
            "paired_points": int(sum(int((np.asarray(p.pairs) >= 0).sum()) for p in ds.patches)),
            "pair_sets": len(ds.pair_sets), "poses": len(ds.poses), "missed_points": missed}


# ---------------------------------------------------------------- patches
# per-point parameters of each model's to_dict and their dtypes
_POINT_DTYPES = {"axis_index": np.int64, "r": np.float64, "theta": np.float64, "pack_error": np.float64,
                 "missed": np.bool_, "faces": np.int64, "bary": np.float64, "offsets": np.int64}


def params_of(patch):
    """A core patch's own serialization (``to_dict``) with its per-point
    lists as numpy arrays (AE: ``points/*``; Boundary: ``faces``, ``bary``,
    ``offsets``), for :class:`PatchRecord.params`."""
    d = patch.to_dict()
    d.pop("pairing", None)
    if isinstance(d.get("points"), dict):
        d["points"] = {k: np.asarray(v, _POINT_DTYPES[k]) if k in _POINT_DTYPES else v
                       for k, v in d["points"].items()}
    for k in ("faces", "bary", "offsets"):
        if k in d:
            d[k] = np.asarray(d[k], _POINT_DTYPES[k])
    return d


def core_patch(rec, mesh):
    """The core patch of a :class:`PatchRecord` on ``mesh`` (its topology is
    checked against the record's fingerprint by the model's ``from_dict``)."""
    from .convert import CLASSES
    cls = CLASSES.get(rec.model)
    if cls is None or rec.model == "SPE":
        raise ContactEditError(f"Patch {rec.name!r} on {rec.object}: model {rec.model!r} cannot be imported "
                               f"(AE or Boundary)")
    return cls.from_dict(rec.params, mesh)
