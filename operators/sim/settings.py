# SPDX-License-Identifier: GPL-3.0-or-later
"""The scene's MuJoCo Preview settings (the panel) and their translation to
``solvers.sim.SimSettings`` / ``solvers.sim.hold.HoldSettings``.

SI units (m, kg, s, rad); the scene's units are metres.  Only the settings
an artist tunes are here; everything else keeps the solver defaults.  The
last hold test's report (JSON) is kept on the settings so the panel can show
its verdicts after a reload."""
import dataclasses
import json

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, PointerProperty,
                       StringProperty)

from ...solvers.sim import SimSettings
from ...solvers.sim.hold import HoldSettings
from ..grasp.settings import _is_mesh   # the pointer poll, one definition

_D = SimSettings()
_H = HoldSettings()

CONDIM_ITEMS = [("1", "1 (frictionless)", "Normal force only"),
                ("3", "3 (sliding)", "Sliding friction"),
                ("4", "4 (+ torsion)", "Sliding and torsional friction (default: holds a mug)"),
                ("6", "6 (+ rolling)", "Sliding, torsional and rolling friction")]
DECOMPOSE_ITEMS = [("AUTO", "Auto", "Non-convex objects (a mug, scissors) collide as their convex parts (CoACD, "
                                    "computed once and cached on the object); convex ones as one hull"),
                   ("ON", "Always", "Every object collides as its convex parts"),
                   ("OFF", "Off", "Every object collides as one convex hull (fast; a cup's cavity is filled)")]
CONE_ITEMS = [("elliptic", "Elliptic", "Elliptic friction cones (default: grasps hold better)"),
              ("pyramidal", "Pyramidal", "Pyramidal friction cones (faster, looser)")]


def sim_props():
    """Model settings shared by the panel and the operators (annotations)."""
    return {
        "friction": FloatProperty(name="Friction", default=_D.friction[0], min=0.0, max=10.0,
                                  description="Sliding friction coefficient of every contact"),
        "torsional": FloatProperty(name="Torsional", default=_D.friction[1], min=0.0, max=1.0, precision=4,
                                   description="Torsional friction (m) for condim 4 and 6"),
        "rolling": FloatProperty(name="Rolling", default=_D.friction[2], min=0.0, max=1.0, precision=5,
                                 description="Rolling friction (m) for condim 6"),
        "condim": EnumProperty(name="Condim", items=CONDIM_ITEMS, default=str(_D.condim),
                               description="Contact dimensionality"),
        "cone": EnumProperty(name="Cone", items=CONE_ITEMS, default=_D.cone),
        "timestep": FloatProperty(name="Timestep", default=_D.timestep, min=1e-5, max=0.05, precision=4,
                                  unit="TIME_ABSOLUTE", description="Simulation step (s)"),
        "density": FloatProperty(name="Density", default=_D.density, min=1.0, max=50000.0,
                                 description="Object density (kg/m^3): mass = collider volume x density"),
        "decompose": EnumProperty(name="Decompose", items=DECOMPOSE_ITEMS, default=_D.decompose,
                                  description="Convex decomposition of the simulated objects"),
        "decompose_threshold": FloatProperty(name="Concavity", default=_D.decompose_threshold, min=0.01, max=1.0,
                                             description="CoACD's concavity threshold: lower makes more, finer "
                                                         "parts (the cache is per value)"),
        "use_ground": BoolProperty(name="Ground", default=False,
                                   description="A ground plane at Ground Height"),
        "ground_height": FloatProperty(name="Ground Height", default=0.0, min=-1e4, max=1e4,
                                       subtype="DISTANCE", description="World Z of the ground plane"),
    }


def hold_props():
    """Hold-test timings (annotations), defaults from ``HoldSettings``."""
    return {
        "close_time": FloatProperty(name="Close", default=_H.close_s, min=0.01, max=10.0, unit="TIME_ABSOLUTE",
                                    description="Closing the opened fingers onto the object (s)"),
        "settle_time": FloatProperty(name="Settle", default=_H.settle_s, min=0.0, max=10.0, unit="TIME_ABSOLUTE",
                                     description="Settling under gravity after the release (s)"),
        "lift_time": FloatProperty(name="Lift", default=_H.lift_s, min=0.01, max=10.0, unit="TIME_ABSOLUTE",
                                   description="Lifting the wrist (s)"),
        "lift_height": FloatProperty(name="Lift Height", default=_H.lift_m, min=0.0, max=10.0, subtype="DISTANCE",
                                     description="How far the wrist is lifted (m)"),
        "disturb_time": FloatProperty(name="Disturb", default=_H.disturb_s, min=0.0, max=10.0, unit="TIME_ABSOLUTE",
                                      description="Each of the six disturbances (+-x, +-y, +-z) (s)"),
        "squeeze": FloatProperty(name="Squeeze", default=_H.squeeze_m, min=0.0, max=0.05, subtype="DISTANCE",
                                 description="Extra closing along the contact normals (m)"),
        "disturb": BoolProperty(name="Disturbances", default=True,
                                description="Shake the held object along +-x, +-y, +-z after the lift"),
    }


def _track_props():
    """Track Motion's settings (``track.track_props``; panel fields ``track_<name>``)."""
    from .track import track_props
    props = track_props()
    del props["duration"]
    return props


class ContactEditSimSettings(bpy.types.PropertyGroup):
    __annotations__ = {
        **sim_props(), **hold_props(),
        "table": PointerProperty(name="Table", type=bpy.types.Object, poll=_is_mesh,
                                 description="A box object simulated as a fixed table (empty: none)"),
        "bake_mode": EnumProperty(name="Bake", default="HOLD_TEST", items=[
            ("HOLD_TEST", "Hold Test", "Bake the hold test's motion"),
            ("SIMULATE", "Simulate", "Bake the hand holding its pose while the object falls or rests")]),
        "duration": FloatProperty(name="Duration", default=1.0, min=0.01, max=600.0, unit="TIME_ABSOLUTE",
                                  description="Simulated time of a Simulate bake / a batch live run (s)"),
        "last_report": StringProperty(name="Last Hold Test", default="",
                                      description="JSON report of the last hold test (shown in the panel)"),
        **{f"track_{k}": v for k, v in _track_props().items()},
        "track_last_report": StringProperty(name="Last Track", default="",
                                            description="Summary of the last Track Motion (shown in the panel)"),
    }


def settings(context):
    return context.scene.contact_edit_sim


def sim_settings(src):
    """``SimSettings`` from the panel or an operator with the same
    properties; the ground plane when ``use_ground`` is on."""
    return dataclasses.replace(
        SimSettings(), friction=(src.friction, src.torsional, src.rolling), condim=int(src.condim),
        cone=src.cone, timestep=src.timestep, density=src.density, decompose=src.decompose,
        decompose_threshold=src.decompose_threshold,
        ground_height=float(src.ground_height) if src.use_ground else None)


def hold_settings(src, record_fps=None):
    """``solvers.sim.hold.HoldSettings`` from the panel's timings; the
    disturbances off leaves only close, settle and lift.  ``record_fps``:
    the trajectory's frame rate (a bake passes the scene's)."""
    d = _H
    return HoldSettings(close_s=src.close_time, settle_s=src.settle_time, lift_s=src.lift_time,
                        lift_m=src.lift_height, disturb_s=src.disturb_time, squeeze_m=src.squeeze,
                        disturb=d.disturb if src.disturb else (),
                        record_fps=d.record_fps if record_fps is None else float(record_fps))


def last_verdicts(s):
    """[(phase name, verdict)] of the last hold test and whether it held
    (None when there is none or it cannot be read)."""
    if not s.last_report:
        return [], None
    try:
        rep = json.loads(s.last_report)
        return [(p["name"], p["verdict"]) for p in rep.get("phases", [])], rep.get("held")
    except (ValueError, KeyError, TypeError):
        return [], None


def register():
    bpy.utils.register_class(ContactEditSimSettings)
    bpy.types.Scene.contact_edit_sim = PointerProperty(type=ContactEditSimSettings)


def unregister():
    del bpy.types.Scene.contact_edit_sim
    bpy.utils.unregister_class(ContactEditSimSettings)
