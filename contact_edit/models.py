# SPDX-License-Identifier: GPL-3.0-or-later
"""One vocabulary for the three contact models (thesis 4.1-4.5).

``OPERATIONS`` is the operation matrix of §4.2.4, §4.3.4 and §4.4.4: which
model supports which operation.  Every patch class derives from
:class:`ContactModel`, whose default for an operation a model does not
support raises a ContactEditError naming the models that do.  ``convert``
goes through surface points: any model -> points -> any model.
"""
from .errors import ContactEditError

MODELS = ("Boundary", "SPE", "AE")

# operation (method name) -> (label, models that support it)
OPERATIONS = {
    "translate": ("translation", ("Boundary", "SPE", "AE")),
    "rotate": ("rotation", ("SPE", "AE")),
    "bend": ("\"isometric\" deformation (bending)", ("AE",)),
    "deform": ("non-isometric deformation", ("Boundary",)),
    "interpolate": ("\"linear\" interpolation", ("Boundary", "SPE", "AE")),
    "group": ("hierarchical composition", ("SPE", "AE")),
    "transfer": ("transfer to another surface", ("SPE", "AE")),
}


def unsupported(model, op):
    label, models = OPERATIONS[op]
    others = [m for m in models if m != model]
    hint = " or ".join(f"an {m} patch" if m[0] in "AS" else f"a {m} patch" for m in others)
    return ContactEditError(f"{model} patches do not support {label}; use {hint} "
                            f"(contact_edit.convert(patch, {others[0]!r}))")


class ContactModel:
    """Base of BoundaryPatch, SPEPatch and AEPatch: unsupported operations
    raise a clear error instead of an AttributeError."""
    MODEL = "?"

    def rotate(self, angle):
        raise unsupported(self.MODEL, "rotate")

    def bend(self, k, angle):
        raise unsupported(self.MODEL, "bend")

    def deform(self, *args, **kwargs):
        raise unsupported(self.MODEL, "deform")

    def transfer(self, target, start, toward, mirror=True, **kwargs):
        raise unsupported(self.MODEL, "transfer")

    @classmethod
    def supports(cls, op):
        return cls.MODEL in OPERATIONS[op][1]


def check_dict(d, model, schema, surface, key="mesh"):
    """Validate a saved patch dict's header: model, schema version and the
    fingerprint of the surface it was made on."""
    if d.get("model") != model:
        raise ContactEditError(f"Not {'an' if model[0] in 'AS' else 'a'} {model} patch "
                               f"(model {d.get('model')!r})")
    if int(d.get("schema", 0)) > schema:
        raise ContactEditError(f"Patch was saved by a newer ContactEdit (schema {d['schema']}); please update")
    if d[key] != surface.fingerprint:
        raise ContactEditError(
            f"Patch '{d.get('name', '?')}' was made on a different mesh topology "
            f"({d[key]}, this one is {surface.fingerprint}): re-project or transfer it")


def group(patches, **kwargs):
    """Hierarchical composition of patches of one model (SPE or AE)."""
    from .ae import AEPatch
    from .group import PatchGroup
    from .spe import SPEPatch, SPEGroup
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
    from .ae import AEPatch
    from .boundary import BoundaryPatch
    from .spe import SPEPatch
    classes = {"AE": AEPatch, "SPE": SPEPatch, "Boundary": BoundaryPatch}
    if model not in classes:
        raise ContactEditError(f"Unknown contact model {model!r}: choose AE, SPE or Boundary")
    pts = patch.reconstruct()
    pts = pts if isinstance(pts, tuple) else (pts,)
    return classes[model].from_points(patch.surface, *pts, name=patch.name, **kwargs)
