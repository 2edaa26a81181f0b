# SPDX-License-Identifier: GPL-3.0-or-later
"""Operations across the three contact models: hierarchical composition of
patches of one model, and conversion through surface points (any model ->
points -> any model)."""
from .ae import AEPatch
from .boundary import BoundaryPatch
from .errors import ContactEditError
from .group import PatchGroup
from .models import unsupported
from .spe import SPEGroup, SPEPatch

CLASSES = {"AE": AEPatch, "SPE": SPEPatch, "Boundary": BoundaryPatch}


def group(patches, **kwargs):
    """Hierarchical composition of patches of one model (SPE or AE)."""
    if not patches:
        raise ContactEditError("Select at least one patch to group")
    kinds = {type(p) for p in patches}
    if len(kinds) > 1:
        raise ContactEditError("A group holds patches of one model; convert them first")
    p0 = patches[0]
    if isinstance(p0, AEPatch):
        return PatchGroup(list(patches), **kwargs)
    if isinstance(p0, SPEPatch):
        return SPEGroup(p0, list(patches[1:]))
    raise unsupported(getattr(p0, "MODEL", type(p0).__name__), "group")


def convert(patch, model, **kwargs):
    """A patch of another model holding the same contact points:
    ``patch.reconstruct()`` packed by ``model`` ('AE', 'SPE', 'Boundary');
    keyword arguments go to that model's ``from_points``."""
    if model not in CLASSES:
        raise ContactEditError(f"Unknown contact model {model!r}: choose AE, SPE or Boundary")
    pts = patch.reconstruct()
    pts = pts if isinstance(pts, tuple) else (pts,)
    return CLASSES[model].from_points(patch.surface, *pts, name=patch.name, **kwargs)
