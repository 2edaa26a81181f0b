# SPDX-License-Identifier: GPL-3.0-or-later
"""The solvers' defaults, in one place: the solver functions, the Blender
operators' properties and the panel settings all read them from here.

Units: lengths in scene units (metres in a default scene) unless named
otherwise; weights as in thesis Table 5.1 (area contacts, centimetres)."""
from dataclasses import dataclass, replace


@dataclass(frozen=True)
class GraspDefaults:
    method: str = "LD_SLSQP"          # NLopt SLSQP with the analytic gradient
    max_iter: int = 500               # objective evaluations (NLopt) or iterations (LM)
    weight_distance: float = 1.0      # lambda_d, per length_unit^2
    weight_normal: float = 1.0        # lambda_n
    weight_prior: float = 10.0        # lambda_p, per rad^2
    weight_intersection: float = 0.0  # lambda_i, per length_unit^2 of skin depth in the object (0: off, Eq. 5.1)
    length_unit: float = 0.01         # scene units per objective length unit (0.01: cm in a metre scene)
    prior: str = "AUTO"               # rest on the first solve, then the last solution or the artist's edit


@dataclass(frozen=True)
class ContactsDefaults:
    distance: float = 0.005           # hand regions this close to the object are paired (scene units)
    cutoff: float = 0.01              # pairs longer than this are dropped (scene units)
    min_points: int = 12              # a bone's region with fewer pairs is dropped


@dataclass(frozen=True)
class CheckTolerances:
    """``contact_edit check``: allowed change per metric: ``pose`` rad, ``location`` armature units,
    ``distance`` / ``penetration`` scene units (metres in a default scene),
    ``quality`` Ferrari-Canny (unitless).  The defaults absorb the float
    noise between platforms and Blender versions, not a changed rig."""
    pose: float = 0.01
    location: float = 1e-4
    distance: float = 1e-4
    penetration: float = 2e-4
    quality: float = 5e-3

    def merged(self, values):
        """These tolerances with ``values`` (name -> float or None) over them."""
        return replace(self, **{k: float(v) for k, v in values.items() if v is not None})


GRASP = GraspDefaults()
CONTACTS = ContactsDefaults()
