# SPDX-License-Identifier: GPL-3.0-or-later
"""Operations across the three contact models: hierarchical composition of
patches of one model, and conversion through surface points (any model ->
points -> any model)."""
from .ae import AEPatch
from .boundary import BoundaryPatch
from .errors import ContactEditError
from .group import PatchGroup
from .models import ContactModel, unsupported
from .pointcloud import PointCloud
from .spe import SPEGroup, SPEPatch

CLASSES = {"AE": AEPatch, "SPE": SPEPatch, "Boundary": BoundaryPatch}
# models that live on a triangle mesh only (a point cloud has no faces)
MESH_ONLY = ("AE", "Boundary")


def _describe(x):
    return getattr(x, "MODEL", None) and f"{x.MODEL} patch" or type(x).__name__


def _article(model):
    return "An" if model[0] in "AS" else "A"


def _check_kwargs(model, kwargs):
    import inspect
    params = inspect.signature(CLASSES[model].from_points).parameters
    named = [n for n, p in params.items() if p.kind is p.KEYWORD_ONLY or
             (p.kind is p.POSITIONAL_OR_KEYWORD and p.default is not p.empty)]
    bad = sorted(set(kwargs) - set(named) | ({"name"} & set(kwargs)))
    if bad:
        raise ContactEditError(f"convert(..., {model!r}) got an unknown option {bad[0]!r}; "
                               f"{model} packing takes {', '.join(n for n in named if n != 'name')}")


def _check_patch(patch, what="patch"):
    if not isinstance(patch, ContactModel):
        raise ContactEditError(f"{what} must be an AE, SPE or Boundary patch, got {_describe(patch)}")


def group(patches, **kwargs):
    """Hierarchical composition of patches of one model (SPE or AE)."""
    if isinstance(patches, ContactModel) or not hasattr(patches, "__len__"):
        raise ContactEditError(f"patches must be a list of patches, got {_describe(patches)}")
    if not len(patches):
        raise ContactEditError("Select at least one patch to group")
    for i, p in enumerate(patches):
        _check_patch(p, f"patches[{i}]")
    kinds = {type(p) for p in patches}
    if len(kinds) > 1:
        names = ", ".join(sorted(k.MODEL for k in kinds))
        raise ContactEditError(f"A group holds patches of one model, got {names}: convert them first "
                               "(contact_edit.convert(patch, 'AE'))")
    surf = getattr(patches[0], "surface", None)
    if any(getattr(p, "surface", None) is not surf and
           getattr(getattr(p, "surface", None), "fingerprint", None) != getattr(surf, "fingerprint", None)
           for p in patches):
        raise ContactEditError("Grouped patches must all lie on the same surface")
    if kwargs:
        raise ContactEditError(f"group() takes no option {sorted(kwargs)[0]!r}")
    p0 = patches[0]
    if isinstance(p0, AEPatch):
        return PatchGroup(list(patches))
    if isinstance(p0, SPEPatch):
        return SPEGroup(p0, list(patches[1:]))
    raise unsupported(getattr(p0, "MODEL", type(p0).__name__), "group")


def convert(patch, model, **kwargs):
    """A patch of another model holding the same contact points:
    ``patch.reconstruct()`` packed by ``model`` ('AE', 'SPE', 'Boundary');
    keyword arguments go to that model's ``from_points``."""
    if not isinstance(model, str) or model not in CLASSES:
        raise ContactEditError(f"Unknown contact model {model!r}: choose AE, SPE or Boundary")
    _check_patch(patch)
    if model in MESH_ONLY and isinstance(patch.surface, PointCloud):
        raise ContactEditError(
            f"{_article(patch.MODEL)} {patch.MODEL} patch on a point cloud cannot become "
            f"{_article(model).lower()} {model} patch: {model} patches live on a triangle mesh. Keep it as an SPE patch, or "
            "mesh the cloud (e.g. a Poisson reconstruction), make the SurfaceMesh and pack the "
            "points there")
    _check_kwargs(model, kwargs)
    pts = patch.reconstruct()
    pts = pts if isinstance(pts, tuple) else (pts,)
    return CLASSES[model].from_points(patch.surface, *pts, name=patch.name, **kwargs)
