# SPDX-License-Identifier: GPL-3.0-or-later
"""One vocabulary for the three contact models (thesis 4.1-4.5).

``OPERATIONS`` is the operation matrix of §4.2.4, §4.3.4 and §4.4.4: which
model supports which operation.  Every patch class derives from
:class:`ContactModel`, whose default for an operation a model does not
support raises a ContactEditError naming the models that do.  Grouping and
conversion between the models live in :mod:`.convert`.
"""
from contextlib import contextmanager

from . import args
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



@contextmanager
def reading_dict():
    """Saved patch data that is missing a key or holds a wrong type or value
    becomes one ContactEditError (ContactEditErrors pass unchanged)."""
    try:
        yield
    except ContactEditError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        raise ContactEditError(f"Patch data is incomplete or malformed: {exc!r}") from None


def read_pairing(d, count):
    """The (source, target) pairing stored in a patch dict, or None."""
    if "pairing" not in d:
        return None
    pr = [args.indices("pairing", x, max(count, 1), "points").reshape(-1) for x in d["pairing"]]
    if len(pr) != 2 or len(pr[0]) != len(pr[1]):
        raise ContactEditError("pairing must be two index lists of equal length")
    return tuple(pr)
