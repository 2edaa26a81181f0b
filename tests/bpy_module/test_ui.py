# SPDX-License-Identifier: GPL-3.0-or-later
"""Tier (b): what an artist sees first.

1. The saved 3D Views of ``assets/default_scene.blend`` frame the hand and
   the mug (the hand's world bounding box projected through each view spans
   a good part of it) with a near clip that suits a 20 cm hand.  The
   projection is recomputed from the stored view (location, rotation,
   distance, lens, region size) the way Blender does it, checked against a
   perspective matrix read from a real Blender 5.2 window.
2. Every label of the sidebar panels fits at Blender's default sidebar width:
   each panel's ``draw()`` runs against a recording layout, a width model
   calibrated in real Blender 4.3/5.2 windows gives each item its room, and
   ``blf`` measures the text.

``python tests/bpy_module/test_ui.py [file.blend]`` prints the framing of a
file (the numbers of test 1) and the label margins of the panels.
"""
import pathlib
import sys
import types

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
from extpath import load_extension  # noqa: E402

load_extension()

SCENE = ROOT / "assets" / "default_scene.blend"


pytestmark = pytest.mark.usefixtures("registered")


# --------------------------------------------------------------------------
# 1. the saved 3D Views
# --------------------------------------------------------------------------

VIEW_SENSOR = 72.0     # mm: a 3D View's lens is relative to 36 mm times CAMERA_PARAM_ZOOM_INIT_PERSP (2)

# Read from a real Blender 5.2.2 window (1400x900, --factory-startup, the
# pre-fix default_scene.blend): the stored view and region_3d.perspective_matrix.
REAL_WINDOW_VIEW = dict(
    size=(1147, 786), lens=50.0, clip=(0.009999999776482582, 1000.0),
    location=(-0.020693248137831688, -0.04602546989917755, 0.0006694307667203248),
    distance=18.38804817199707,
    rotation=(0.7123758792877197, 0.4410620927810669, 0.28735825419425964, 0.4641229212284088),
    perspective_matrix=[
        [0.5611532330513, 1.2704801559448242, -1.7238210148207145e-07, 0.0700865238904953],
        [-0.8264721035957336, 0.3650413751602173, 1.814265489578247, -0.0015157152665778995],
        [-0.8188446164131165, 0.36167213320732117, -0.44578787684440613, 18.36841583251953],
        [-0.8188282251358032, 0.36166489124298096, -0.4457789361476898, 18.38804817199707]])


def view_projection(location, rotation, distance, lens, clip, size):
    """Blender's perspective matrix of a PERSP 3D View: view = inverse of
    T(location) R(rotation) T(0, 0, distance); the sensor (72 mm) spans the
    longer side of the region."""
    from mathutils import Quaternion
    w, h = size
    inv = np.eye(4)
    inv[:3, :3] = np.array(Quaternion(rotation).to_matrix())
    inv[:3, 3] = np.asarray(location) + inv[:3, :3] @ [0.0, 0.0, distance]
    f = 2.0 * lens / VIEW_SENSOR
    fx, fy = (f, f * w / h) if w >= h else (f * h / w, f)
    n, fa = clip
    P = np.array([[fx, 0, 0, 0], [0, fy, 0, 0],
                  [0, 0, -(fa + n) / (fa - n), -2 * fa * n / (fa - n)], [0, 0, -1, 0]])
    return P @ np.linalg.inv(inv)


def world_bbox(obj):
    M = np.array(obj.matrix_world)
    B = np.array([tuple(c) for c in obj.bound_box])
    return B @ M[:3, :3].T + M[:3, 3]


def project(persp, P):
    """Points -> (NDC xy, clip w); w > 0 in front of the eye."""
    H = np.c_[P, np.ones(len(P))] @ persp.T
    return H[:, :2] / H[:, 3:], H[:, 3]


def saved_views(path):
    """Open ``path`` with its UI; one record per VIEW_3D area of every screen
    (the active space), with the region size the file stores."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=True)
    shown = {w.screen.name for w in bpy.context.window_manager.windows}
    out = []
    for screen in bpy.data.screens:
        for area in screen.areas:
            if area.type != "VIEW_3D":
                continue
            space = area.spaces.active
            win = next((r for r in area.regions if r.type == "WINDOW"), None)
            size = (win.width, win.height) if win is not None and win.width > 1 else (area.width, area.height)
            r3d = space.region_3d
            out.append(dict(screen=screen.name, shown=screen.name in shown, space=space, size=size,
                            perspective=r3d.view_perspective, location=tuple(r3d.view_location),
                            rotation=tuple(r3d.view_rotation), distance=r3d.view_distance,
                            lens=space.lens, clip=(space.clip_start, space.clip_end),
                            all_clip=[(s.clip_start, s.clip_end) for s in area.spaces if s.type == "VIEW_3D"]))
    return out


def world_vertices(obj):
    V = np.empty(3 * len(obj.data.vertices))
    obj.data.vertices.foreach_get("co", V)
    M = np.array(obj.matrix_world)
    return V.reshape(-1, 3) @ M[:3, :3].T + M[:3, 3]


def framing(view, size=None, names=("CE_Hand",)):
    """How ``names`` sit in ``view`` (at ``size``): span = the fraction of
    the view's width and height their world bounding box covers, centre in
    NDC; inside = every vertex is in the view; in_front = past clip_start."""
    persp = view_projection(view["location"], view["rotation"], view["distance"], view["lens"],
                            view["clip"], size or view["size"])
    xy, _ = project(persp, np.vstack([world_bbox(bpy.data.objects[n]) for n in names]))
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    vxy, w = project(persp, np.vstack([world_vertices(bpy.data.objects[n]) for n in names]))
    return dict(span=((hi - lo) / 2).tolist(), centre=((hi + lo) / 2).tolist(),
                inside=bool((np.abs(vxy) <= 1.0).all()), in_front=bool((w > view["clip"][0]).all()))


def test_projection_matches_a_real_blender_window():
    v = REAL_WINDOW_VIEW
    P = view_projection(v["location"], v["rotation"], v["distance"], v["lens"], v["clip"], v["size"])
    assert np.abs(P - np.array(v["perspective_matrix"])).max() < 1e-5


# window sizes the Layout view opens at besides the stored one (area sizes of
# 1400x900 and 1920x1080 windows, a portrait and a square one)
OTHER_SIZES = [(1147, 786), (1571, 952), (700, 900), (800, 800)]


def test_default_scene_frames_the_hand_and_the_mug():
    views = saved_views(SCENE)
    assert views and any(v["shown"] for v in views)
    for v in views:
        where = f"{v['screen']} {v['size']}"
        assert v["perspective"] == "PERSP", where
        for start, end in v["all_clip"]:
            assert start <= 0.01 and 1.0 <= end <= 10_000, (where, start, end)
        for size in [v["size"]] + (OTHER_SIZES if v["shown"] else []):
            hand = framing(v, size)
            both = framing(v, size, ("CE_Hand", "CE_Mug"))
            assert max(hand["span"]) >= 0.25, (where, size, hand)
            assert all(abs(c) < 1 for c in hand["centre"]) and hand["in_front"], (where, size, hand)
            assert max(both["span"]) >= 0.6 and both["inside"] and both["in_front"], (where, size, both)


# --------------------------------------------------------------------------
# 2. sidebar labels at the default width
# --------------------------------------------------------------------------

# The width model, at UI scale 1, measured in real --factory-startup windows
# (Blender 4.3.2 and 5.2.2 under Xvfb, screenshots of probe panels):
SIDEBAR = 291          # px: the N-panel (UI region) width of a default 3D View: 291 in 4.3, 292 in 5.2
CONTENT = SIDEBAR - 56  # a top-level item's width: 235 (4.3) / 236 (5.2); the same in a sub-panel
# (56 = 20 category tabs + 2 * 8 panel margin + 2 * 8 panel padding + 4 widget inset)
BOX = 10               # a box's content is 10 px narrower (226 in a 236 panel)
ROW_GAP = 4            # between the items of a row that is not aligned (style spacing; estimate)
TEXT_PAD = 4           # a text button fits its text at text + 4 ("Drag Patch", 58 px, fits 62, not 61)
ICON = 19              # an icon adds 19 (icon + "Drag Patch" fits 81, not 80)
CHECK = 23             # a checkbox + its text: text + 23 (a 95 px text fits a 118 px item, 96 does not)
SPLIT = 0.4            # use_property_split: the label gets 40 %, less 7 px of padding
SPLIT_PAD = 7          # (at 236 a 87 px label fits and an 89 px one does not; at 226, 86 does not)
SPLIT_GAP = 6          # the value field is 60 % less 6 px (136 of 236, 130 of 226)
DECORATOR = 20         # use_property_decorate: the keyframe dot column (estimate)
NUMBER_PAD = 38        # a number field shows "label value" at label + value + 38 ("Size" 1.00 at 84 px)
VALUE_PAD = 28         # ... and its value alone at value + 28 ("1.00" shows whole from 52 px)
MENU_PAD = 23          # a menu / search field: icon or arrow + text padding (estimate: ICON + TEXT_PAD)
MIN_SLACK = 3          # px a label must keep free in the test

# real-window thresholds the model reproduces (text width in px, item width, fits?)
CALIBRATION = [("text", 58, 62, True), ("text", 58, 61, False), ("icon", 58, 81, True), ("icon", 58, 80, False),
               ("check", 95, 118, True), ("check", 96, 118, False), ("split", 87, 236, True),
               ("split", 89, 236, False), ("split", 86, 226, False), ("number", 22, 84, True),
               ("number", 22, 80, False)]     # number: "Size" (22 px) with the value "1.00" (24 px)

_FALLBACK_CHAR = 6.5   # px per character if blf cannot measure (the UI font averages 5.5-6 px at 11 px)


def text_width(text):
    import blf
    blf.size(0, 11)
    w = blf.dimensions(0, text)[0]
    if text and blf.dimensions(0, "W")[0] <= 0:      # no font loaded: calibrated per-character width
        return _FALLBACK_CHAR * len(text)
    return w


def _need(kind, text_w, extra=0.0):
    return {"text": text_w + TEXT_PAD, "icon": text_w + TEXT_PAD + ICON, "check": text_w + CHECK,
            "split": text_w, "number": text_w + extra + NUMBER_PAD}[kind]


def _room(kind, width):
    return SPLIT * width - SPLIT_PAD if kind == "split" else width


def test_width_model_reproduces_the_real_window_thresholds():
    for kind, text_w, width, fits in CALIBRATION:
        need = _need(kind, text_w, 24 if kind == "number" else 0)      # "1.00" is 24 px
        assert (need <= _room(kind, width)) == fits, (kind, text_w, width)
    assert text_width("Drag Patch") == 58 or text_width("W") <= 0


class OpProps:
    """What ``layout.operator()`` returns: takes any property."""

    def __setattr__(self, name, value):
        object.__setattr__(self, name, value)


class Item:
    def __init__(self, kind, **kw):
        self.kind = kind
        self.__dict__.update(kw)


class Layout:
    """A recording ``UILayout``: sub-layouts and items in order; unknown
    calls raise so that new draw code gets modelled here."""

    def __init__(self, kind="column", parent=None, align=False, factor=0.0, heading=""):
        self.kind, self.align, self.factor, self.heading = kind, align, factor, heading
        self.children = []
        self.use_property_split = parent.use_property_split if parent else False
        self.use_property_decorate = parent.use_property_decorate if parent else True
        self.enabled = self.active = True
        self.alert = False
        self.scale_x = self.scale_y = 1.0
        self.alignment = "EXPAND"
        self.emboss = "NORMAL"
        self.operator_context = "INVOKE_DEFAULT"

    def _sub(self, kind, **kw):
        sub = Layout(kind, self, **kw)
        self.children.append(sub)
        return sub

    def row(self, align=False, heading="", heading_ctxt="", translate=True):
        return self._sub("row", align=align, heading=heading)

    def column(self, align=False, heading="", heading_ctxt="", translate=True):
        return self._sub("column", align=align, heading=heading)

    def box(self):
        return self._sub("box")

    def split(self, factor=0.0, align=False):
        return self._sub("split", align=align, factor=factor)

    def prop(self, data, property, text=None, text_ctxt="", translate=True, icon="NONE", placeholder="",
             expand=False, slider=False, toggle=-1, icon_only=False, event=False, full_event=False,
             emboss=True, index=-1, icon_value=0, invert_checkbox=False):
        self.children.append(Item("prop", data=data, name=property, text=text, icon=icon, toggle=toggle,
                                  icon_only=icon_only, emboss=emboss, expand=expand,
                                  split=self.use_property_split, decorate=self.use_property_decorate))

    def operator(self, operator, text=None, text_ctxt="", translate=True, icon="NONE", emboss=True,
                 depress=False, icon_value=0, search_weights=0.0):
        props = OpProps()
        self.children.append(Item("operator", idname=operator, text=text, icon=icon, props=props))
        return props

    def label(self, text="", text_ctxt="", translate=True, icon="NONE", icon_value=0):
        self.children.append(Item("label", text=text, icon=icon))

    def separator(self, factor=1.0, type="AUTO"):
        self.children.append(Item("separator"))

    def template_list(self, listtype_name, list_id, dataptr, propname, active_dataptr, active_propname,
                      item_dyntip_propname="", rows=5, maxrows=5, type="DEFAULT", columns=9,
                      sort_reverse=False, sort_lock=False):
        self.children.append(Item("template_list", data=dataptr, name=propname))

    def __getattr__(self, name):
        raise AttributeError(f"the recording layout does not model UILayout.{name}: add it in test_ui.py")


class FakePanel:
    """``self`` for a Panel's draw(): its layout, and the class's methods."""

    def __init__(self, cls, layout):
        self._cls, self.layout = cls, layout

    def __getattr__(self, name):
        return types.MethodType(getattr(self._cls, name), self)


def operator_label(idname):
    mod, name = idname.split(".")
    return getattr(getattr(bpy.ops, mod), name).get_rna_type().name


def _value_text(data, name, rna):
    v = getattr(data, name)
    if rna.type == "ENUM":
        return next((e.name for e in rna.enum_items if e.identifier == v), str(v))
    if rna.type in ("FLOAT", "INT"):
        if rna.type == "FLOAT" and rna.subtype == "DISTANCE":
            return bpy.utils.units.to_string("METRIC", "LENGTH", v, precision=rna.precision)
        return f"{v:.{rna.precision}f}" if rna.type == "FLOAT" else str(v)
    if rna.type == "POINTER":
        return v.name if v is not None else ""
    return str(v)


def fits(layout, width, where=""):
    """(where, text, room, need) for every text the layout draws at
    ``width`` px; room - need is the margin."""
    out = []
    kids = [c for c in layout.children if not (isinstance(c, Item) and c.kind == "separator")]
    if layout.kind == "box":
        width -= BOX
    if layout.heading:                               # (Blender shows it beside checkboxes only)
        out.append((where + " heading", layout.heading, SPLIT * width - SPLIT_PAD, text_width(layout.heading)))
    if layout.kind in ("row", "split") and kids:
        gap = 0 if layout.align else ROW_GAP
        inner = width - gap * (len(kids) - 1)
        if layout.kind == "split" and layout.factor > 0 and len(kids) > 1:
            widths = [inner * layout.factor] + [inner * (1 - layout.factor) / (len(kids) - 1)] * (len(kids) - 1)
        else:                                        # equal shares, as Blender gives text items;
            widths = [inner / len(kids)] * len(kids)  # (an icon-only item takes less: conservative)
    else:
        widths = [width] * len(kids)
    for i, (c, w) in enumerate(zip(kids, widths)):
        here = f"{where}/{layout.kind}[{i}]"
        if isinstance(c, Layout):
            out += fits(c, w, here)
        else:
            out += item_fits(c, w, here)
    return out


def item_fits(it, width, where):
    if it.kind not in ("label", "operator", "prop"):
        return []                                    # template_list: the list draws user data
    icon = 0 if it.icon in ("NONE", "", None) else ICON
    if it.kind == "label":
        return [(where, it.text, width, text_width(it.text) + TEXT_PAD + icon)] if it.text else []
    if it.kind == "operator":
        text = operator_label(it.idname) if it.text is None else it.text
        return [(where + " " + it.idname, text, width, text_width(text) + TEXT_PAD + icon)] if text else []
    rna = it.data.bl_rna.properties[it.name]
    text = rna.name if it.text is None else it.text
    if it.icon_only or not text:
        return []
    where = f"{where} {it.name}"
    if it.split and it.decorate:
        width -= DECORATOR
    label_room, value_room = SPLIT * width - SPLIT_PAD, (1 - SPLIT) * width - SPLIT_GAP
    value = text_width(_value_text(it.data, it.name, rna))
    if rna.type == "BOOLEAN":
        if it.toggle is True or (it.toggle == -1 and icon and not it.split):
            return [(where, text, width, text_width(text) + TEXT_PAD + icon)]
        return [(where, text, value_room if it.split else width, text_width(text) + CHECK)]
    if it.split:                                     # label left, value right
        return [(where, text, label_room, text_width(text))]
    if rna.type in ("FLOAT", "INT"):
        return [(where, text, width, text_width(text) + value + NUMBER_PAD)]
    return [(where, text, width, text_width(text) + value + MENU_PAD)]


def value_fits(layout, width):
    """(prop, value text, room, need) for the values of split properties in
    their 60 % field: numbers, object names, every enum item."""
    out = []
    for c in layout.children:
        if isinstance(c, Layout):
            out += value_fits(c, width - (BOX if c.kind == "box" else 0))
        elif c.kind == "prop" and c.split:
            rna = c.data.bl_rna.properties[c.name]
            room = (1 - SPLIT) * (width - (DECORATOR if c.decorate else 0)) - SPLIT_GAP
            if rna.type == "ENUM":
                out += [(c.name, e.name, room, text_width(e.name) + MENU_PAD) for e in rna.enum_items]
            elif rna.type in ("FLOAT", "INT") and not rna.is_array:
                v = _value_text(c.data, c.name, rna)
                out.append((c.name, v, room, text_width(v) + VALUE_PAD))
            elif rna.type == "POINTER":
                out.append((c.name, _value_text(c.data, c.name, rna), room,
                            text_width(_value_text(c.data, c.name, rna)) + MENU_PAD + ICON))
    return out


def pad_stroke(bone="index.03", n=6):
    """World points along the palm-side pad of a finger bone."""
    from assets.hand import skeleton
    from contact_edit_ext.operators.store import patches
    b = [x for x in skeleton() if x["name"] == bone][0]
    t = np.linspace(0.2, 0.8, n)[:, None]
    P = b["head"] + t * (b["tail"] - b["head"]) + 0.02 * b["z"]
    mesh = patches.surface(bpy.data.objects["CE_Hand"])
    f, bb = mesh.closest_points(P)
    return mesh.positions(f, bb)


@pytest.fixture
def drawn():
    """The default scene, one painted patch on the active hand (transferred
    onto the mug, so the paired labels show), the grasp settings filled in;
    returns draw(variant) -> [(panel, layout)]."""
    from contact_edit_ext.operators.ui import panels
    bpy.ops.wm.open_mainfile(filepath=str(SCENE))
    hand, mug = bpy.data.objects["CE_Hand"], bpy.data.objects["CE_Mug"]
    ops = bpy.ops.contact_edit
    assert ops.paint(object=hand.name, stroke=[{"name": "", "co": tuple(p)} for p in pad_stroke()],
                     radius=0.004, spacing=0.0008) == {"FINISHED"}
    loc = np.array(mug.location)
    assert ops.transfer(object=hand.name, patches="0", target=mug.name, start=tuple(loc + [-0.042, 0, 0.05]),
                        toward=tuple(loc + [-0.042, 0.01, 0.05])) == {"FINISHED"}
    bpy.context.view_layer.objects.active = hand
    s = bpy.context.scene.contact_edit_grasp
    s.rig, s.hand, s.target = bpy.data.objects["CE_HandRig"], hand, mug

    def draw():
        ctx = types.SimpleNamespace(active_object=hand, object=hand, scene=bpy.context.scene,
                                    view_layer=bpy.context.view_layer)
        out = []
        for cls in (panels.CONTACTEDIT_PT_main, panels.CONTACTEDIT_PT_grasp):
            root = Layout()
            cls.draw(FakePanel(cls, root), ctx)
            out.append((cls.__name__, root))
        return out
    return hand, draw


def label_margins(drawn_panels):
    rows = []
    for name, root in drawn_panels:
        rows += [(room - need, name + where, text) for where, text, room, need in fits(root, CONTENT)]
    return sorted(rows)


def test_sidebar_labels_fit_the_default_width(drawn):
    hand, draw = drawn
    item = hand.contact_edit.patches[0]
    variants = {"paired": draw()}
    good = item.fingerprint
    item.fingerprint = "stale"                       # the "Mesh changed" / Re-project branch
    try:
        variants["stale"] = draw()
    finally:
        item.fingerprint = good
    seen = set()
    for variant, drawn_panels in variants.items():
        rows = label_margins(drawn_panels)
        assert len(rows) > 25, rows                  # the panels were drawn, texts found
        seen |= {t for _, _, t in rows}
        bad = [r for r in rows if r[0] < MIN_SLACK]
        assert not bad, (variant, bad)
        print(f"\n{variant}: narrowest label margins (px):",
              ", ".join(f"{t!r} {m:.0f}" for m, _, t in rows[:6]))
    for text in ("Drag", "Mirror", "Transfer", "Radius", "Spacing", "Disks", "Size", "Solve Grasp",
                 "Mesh changed", "Re-project", "Paired: CE_Mug", "Iterations", "Keyframe"):
        assert text in seen, text


# "Levenberg-Marquardt" showed as "Levenberg-Marqua..." in a real Blender 5.2 sidebar;
# its item name is now shorter, so no value is exempt
KNOWN_LONG_VALUES = set()


def test_split_values_fit_the_default_width(drawn):
    """Every enum item and the default scene's object names fit their 60 %
    value field."""
    hand, draw = drawn
    vals = sorted((room - need, name, v) for _, root in draw() for name, v, room, need in value_fits(root, CONTENT))
    assert len(vals) > 8
    print("\nnarrowest split values (px):", ", ".join(f"{n}={v!r} {m:.0f}" for m, n, v in vals[:4]))
    bad = [(n, v, round(m)) for m, n, v in vals if m < MIN_SLACK and (n, v) not in KNOWN_LONG_VALUES]
    assert not bad, bad


def test_a_truncating_row_is_flagged():
    """Three long operator labels in one aligned row of a box do not fit;
    three short ones do; one long label alone does."""
    def margins(build):
        root = Layout()
        build(root)
        return [room - need for _, _, room, need in fits(root, CONTENT)]

    def three(labels):
        def build(root):
            r = root.box().row(align=True)
            for t in labels:
                r.operator("contact_edit.patch_from_selection", text=t)
        return build
    assert min(margins(lambda root: root.box().row(align=True).operator("contact_edit.patch_from_selection"))) > 0
    long = margins(three([None, "Paint Contact Patch", "Transfer Patches"]))
    assert len(long) == 3 and all(m < MIN_SLACK for m in long)
    assert all(m >= MIN_SLACK for m in margins(three(["Selection", "Group", "Colors"])))
    # split labels and number fields are measured too
    assert min(margins(lambda root: _split_prop(root, "Much Too Long A Label"))) < 0
    assert min(margins(lambda root: _split_prop(root, "Radius"))) > MIN_SLACK


def _split_prop(root, text):
    col = root.box().column()
    col.use_property_split, col.use_property_decorate = True, False
    col.prop(bpy.context.scene.contact_edit_ui, "brush_radius", text=text)


if __name__ == "__main__":                           # the numbers, for a given file
    path = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else SCENE
    for v in saved_views(path):
        hand = framing(v)
        both = framing(v, None, ("CE_Hand", "CE_Mug"))
        print(f"{v['screen']:16s} {str(v['size']):12s} clip {v['clip'][0]:.3g}..{v['clip'][1]:.4g} "
              f"dist {v['distance']:.3f}  hand span {hand['span'][0]:.3f} x {hand['span'][1]:.3f} "
              f"centre ({hand['centre'][0]:+.2f}, {hand['centre'][1]:+.2f})  hand+mug "
              f"{max(both['span']):.3f} inside {both['inside']}{'  (shown)' if v['shown'] else ''}")
