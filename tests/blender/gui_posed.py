# SPDX-License-Identifier: GPL-3.0-or-later
"""Run in a real Blender window (Xvfb) with gui_tools.sh driving the mouse:
the artist's last-mile loop on a *posed* hand.

Setup: the default scene, the default mug pairs stored and solved (EXEC)
so the fingers curl around the mug, then those patches deleted on the hand
and the mug; the view looks at the posed index and middle fingertip pads
from the palm side (from inside the hidden mug).  Then, one xdotool action
at a time:

a. Paint Contact, brush radius 3 mm (scene settings = the tool header): a
   stroke of 8 screen points along the posed index fingertip pad;
b. brush radius 9 mm: a stroke of the same screen length on the middle
   fingertip pad (a new patch); the brush circle's pixel radius (overlay
   STATS) is read with the mouse resting on the index pad before each;
c. with the index patch active and Paint Contact still the tool, a stroke
   that starts on (and follows) its rotate disk's ring: it paints; then a
   plain click on the pad paints a dab (no "stroke is empty" popup, so the
   next shortcut, d, still works);
d. Select Box tool, the drag key (KEYS: contact_edit.drag), the mouse in
   steps to another point of the posed index pad, click;
e. a drag around the rotate disk's ring (Select Box): the patch turns;
f. overlay_geometry() of the hand, against the evaluated mesh;
g. the default pairs stored again, the solve key (KEYS:
   contact_edit.solve_grasp) over the viewport: Solve Grasp runs.

Before each stroke the script ray-casts the same pixels on the evaluated
hand (the cursor hits); after it, it records the stored patch mapped onto
the posed surface (PosedSurface.world of the stored surface points), its
distance to the evaluated mesh (mathutils BVH) and to the stroke, and the
rest positions of the same points.  State JSON: the path after '--'."""
import importlib
import json
import pathlib
import sys
import time

import addon_utils
import bpy
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from gui_common import (MOD, WAIT, Runner, addon_key, addon_keymap_item, count_edits,  # noqa: E402
                        dial_path, disks, free_angle, look_along, modal_running, ray_hits, ring_clearance,
                        set_tool, state_path, to_screen, view3d)

STATE = state_path("/tmp/ce_gui_posed.json")
CTX = {}
PAINT, SELECT = "contact_edit.paint_tool", "builtin.select_box"


def mod(name):
    return importlib.import_module(f"{MOD}.operators.{name}")


def hand():
    return bpy.data.objects["CE_Hand"]


def posed():
    return mod("bridge.surfaces").PosedSurface(hand())


def ui():
    return bpy.context.scene.contact_edit_ui


def rec(key_, **kw):
    R.S["records"].setdefault(key_, {}).update(kw)


# ---------------------------------------------------------------- geometry checks
def bvh():
    """BVH of the evaluated (posed) hand, object space."""
    from mathutils.bvhtree import BVHTree
    return BVHTree.FromObject(hand(), bpy.context.evaluated_depsgraph_get())


def surface_distance(W):
    """Distances (m) of world points to the evaluated hand mesh."""
    from mathutils import Vector
    tree = bvh()
    Mi = np.linalg.inv(np.array(hand().matrix_world))
    L = np.asarray(W, float) @ Mi[:3, :3].T + Mi[:3, 3]
    return np.array([tree.find_nearest(Vector(tuple(p)))[3] for p in L])


def polyline_distance(P, H):
    """Distance of points P to the polyline H, the segment parameter of the
    closest point (i + t) and the closest point."""
    P, H = np.asarray(P, float), np.asarray(H, float)
    best = np.full(len(P), np.inf)
    where = np.zeros(len(P))
    Q = np.zeros_like(P)
    for i in range(len(H) - 1):
        a, d = H[i], H[i + 1] - H[i]
        t = np.clip(((P - a) @ d) / max(d @ d, 1e-30), 0.0, 1.0)
        C = a + t[:, None] * d
        dist = np.linalg.norm(P - C, axis=1)
        better = dist < best
        best[better], where[better], Q[better] = dist[better], i + t[better], C[better]
    return best, where, Q


def view_direction():
    from mathutils import Vector
    _win, area, _region = view3d()
    return np.array(area.spaces.active.region_3d.view_rotation @ Vector((0.0, 0.0, -1.0)))


def stroke_report(item, hits, radius):
    """What a stroke stored, on the posed surface, against the cursor hits."""
    pk = mod("store.patches")
    ob = hand()
    W = posed().world(*pk.surface_points(ob, item))
    H = np.asarray(hits, float)
    d, where, Q = polyline_distance(W, H)
    to_stored = np.array([np.linalg.norm(W - h, axis=1).min() for h in H])
    M = np.array(ob.matrix_world)
    rest = pk.positions(item) @ M[:3, :3].T + M[:3, 3]
    rest_d = np.linalg.norm(rest - W, axis=1)
    # width across the stroke: on the interior of the polyline (not the end
    # caps), the points' distance to the stroke on either side of it (the
    # side from the lateral direction = segment x view direction), and the
    # flat extent of the band projected on the lateral direction of the chord
    v = view_direction()
    seg = np.clip(where.astype(int), 0, len(H) - 2)
    dirs = H[seg + 1] - H[seg]
    lat = np.cross(dirs, v)
    lat /= np.linalg.norm(lat, axis=1, keepdims=True)
    inner = (where > 1e-6) & (where < len(H) - 1 - 1e-6)
    side = np.einsum("ij,ij->i", W - Q, lat)
    left, right = inner & (side > 0), inner & (side < 0)
    reach = (d[left].max() if left.any() else 0.0) + (d[right].max() if right.any() else 0.0)
    chord = H[-1] - H[0]
    lat0 = np.cross(chord, v)
    lat0 /= np.linalg.norm(lat0)
    flat = float(np.ptp((W[inner] - H[0]) @ lat0)) if inner.any() else 0.0
    return dict(name=item.name, points=len(W), radius=radius, spacing=ui().brush_spacing,
                max_to_stroke_mm=1e3 * float(d.max()), max_hit_to_point_mm=1e3 * float(to_stored.max()),
                max_surface_mm=1e3 * float(surface_distance(W).max()),
                min_rest_mm=1e3 * float(rest_d.min()), median_rest_mm=1e3 * float(np.median(rest_d)),
                width_mm=1e3 * float(reach), flat_width_mm=1e3 * flat,
                stroke_mm=1e3 * float(np.linalg.norm(np.diff(H, axis=0), axis=1).sum()),
                hits=H.tolist())


# ---------------------------------------------------------------- setup
def setup():
    addon_utils.enable(MOD, default_set=True)
    pk = mod("store.patches")
    from extpath import load_extension
    load_extension()
    from contact_edit_ext import contact_edit as core
    from contact_edit_ext.operators import bridge
    from assets import build
    from assets.contacts import default_mug_pairs
    from assets.hand import skeleton
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    build.build_scene(bpy, core)
    h, mug = hand(), bpy.data.objects["CE_Mug"]
    for ob in bpy.data.objects:                    # the mug hidden: the camera sits inside it
        ob.hide_set(ob.name not in ("CE_Hand", "CE_HandRig"))
    CTX["pairs"] = default_mug_pairs(bridge.surface_mesh(h), bridge.surface_mesh(mug), mug.location)
    pk.store_pairs(h, mug, CTX["pairs"])
    t = time.time()
    r = bpy.ops.contact_edit.solve_grasp(armature="CE_HandRig", hand="CE_Hand")
    arm = bpy.data.objects["CE_HandRig"]
    rep = json.loads(arm["contact_edit_report"])
    rec("solve", op=sorted(r), status=rep["status"], seconds=round(time.time() - t, 2),
        contact_mean_mm=1e3 * rep["contact_distance"]["mean"])
    for ob in (h, mug):                            # only what the artist makes from here on
        for i in reversed(range(len(ob.contact_edit.patches))):
            pk.remove(ob, i)
    rec("solve", patches_left=len(h.contact_edit.patches) + len(mug.contact_edit.patches))
    bpy.context.view_layer.update()
    bpy.context.view_layer.objects.active = h
    h.select_set(True)

    bones = {b["name"]: b for b in skeleton()}
    mesh = pk.surface(h)

    def pad(name, t):
        """Rest surface points (faces, bary) of a fingertip pad (palm side)."""
        b = bones[name]
        P = b["head"] + np.asarray(t, float)[:, None] * (b["tail"] - b["head"]) + 0.02 * b["z"]
        return mesh.closest_points(P)
    CTX["pad"] = lambda name, t: posed().world(*pad(name, t))        # ... where the artist sees them
    ps = posed()
    f, b = pad("index.03", np.linspace(0.3, 0.7, 5))
    n = (ps.face_normals(f) @ np.array(h.matrix_world)[:3, :3].T).mean(axis=0)
    idx, mid = CTX["pad"]("index.03", [0.5])[0], CTX["pad"]("middle.03", [0.5])[0]
    rest_idx = mesh.positions(*pad("index.03", [0.5]))[0]
    rec("setup", index_pad=idx.tolist(), middle_pad=mid.tolist(), pad_normal=(n / np.linalg.norm(n)).tolist(),
        index_pad_rest_mm=1e3 * float(np.linalg.norm(idx - rest_idx)))
    # the fingers horizontal on the screen, the index above the middle finger
    n = n / np.linalg.norm(n)
    along = np.diff(CTX["pad"]("index.03", [0.15, 0.85]), axis=0)[0]
    up = np.cross(n, along)
    up *= np.sign(np.dot(up, idx - mid)) / np.linalg.norm(up)
    look_along(idx + 0.45 * (mid - idx), -n, up, 0.065)
    set_tool(PAINT)
    ui().brush_radius = 0.003
    count_edits(R.S.setdefault("edits", []))
    win, _area, region = view3d()
    rec("setup", window=[win.x, win.y, win.width, win.height], region=[region.x, region.y, region.width,
                                                                       region.height])


R = Runner(STATE, setup)
request, step = R.request, R.step


def stroke_pixels(name, length_px=None, n=8):
    """Screen points of a stroke along a posed fingertip pad (rescaled about
    its middle to ``length_px`` when given) and the cursor hits there."""
    px = np.array(to_screen(CTX["pad"](name, np.linspace(0.15, 0.85, n))), float)
    if length_px is not None:
        L = np.linalg.norm(np.diff(px, axis=0), axis=1).sum()
        c = px.mean(axis=0)
        px = c + (px - c) * (length_px / L)
    px = np.rint(px).astype(int).tolist()
    hits = ray_hits(hand(), px)
    if any(h is None for h in hits):
        raise RuntimeError(f"stroke pixels {px} miss the posed hand: {hits}")
    return px, hits


def hover_at(px, shot):
    request("hover", path=[[px[0] + 60, px[1] + 45], list(px)], shot=shot)


def brush_stats():
    st = mod("ui.overlay").STATS
    return {"draws": st["brush_draws"], "radius_px": st["brush_radius_px"]}


# ---------------------------------------------------------------- a. paint a stroke (3 mm)
@step
def hover_small():
    px, hits = stroke_pixels("index.03")
    CTX["a"] = px, hits
    rec("a", pixels=px, length_px=float(np.linalg.norm(np.diff(np.array(px), axis=0), axis=1).sum()))
    hover_at(px[len(px) // 2], "posed_0_brush_3mm.png")


@step
def stroke_a():
    rec("brush", small=brush_stats(), tool=mod("ui.overlay").active_tool(bpy.context))
    CTX["n0"] = len(hand().contact_edit.patches)
    request("drag", path=CTX["a"][0], shot="posed_1_paint.png")


# ---------------------------------------------------------------- b. a 3x brush
@step
def hover_large():
    items = hand().contact_edit.patches
    rec("a", patches_before=CTX["n0"], patches=len(items))
    rec("a", **stroke_report(items[hand().contact_edit.active_index], CTX["a"][1], ui().brush_radius))
    ui().brush_radius = 0.009
    hover_at(CTX["a"][0][len(CTX["a"][0]) // 2], "posed_2_brush_9mm.png")


@step
def stroke_b():
    rec("brush", large=brush_stats())
    px, hits = stroke_pixels("middle.03", length_px=R.S["records"]["a"]["length_px"])
    CTX["b"] = px, hits
    rec("b", pixels=px, length_px=float(np.linalg.norm(np.diff(np.array(px), axis=0), axis=1).sum()))
    CTX["n1"] = len(hand().contact_edit.patches)
    request("drag", path=px, shot="posed_3_paint_wide.png")


# ---------------------------------------------------------------- c. a stroke over the disks paints
@step
def stroke_on_disk():
    ob = hand()
    items = ob.contact_edit.patches
    rec("b", patches_before=CTX["n1"], patches=len(items))
    rec("b", **stroke_report(items[ob.contact_edit.active_index], CTX["b"][1], ui().brush_radius))
    ui().brush_radius = 0.003
    ob.contact_edit.active_index = 0                     # the index patch (a click in the list)
    ds = disks(ob)
    _k, c, n, r = ds[0]
    # a ring arc whose pixels hit the finger, as far from the bend disks as can be
    best = None
    for a in np.linspace(0, 2 * np.pi, 24, endpoint=False):
        pts = dial_path(c, n, r, a, a + 0.6, n=6)
        px = to_screen(pts)
        if all(hh is not None for hh in ray_hits(ob, px)):
            clear = ring_clearance(pts[0], ds[1:])
            if best is None or clear > best[0]:
                best = (clear, px, a)
    if best is None:
        raise RuntimeError("no arc of the rotate disk's ring lies over the finger")
    CTX["c_axis"] = items[0].axis_json
    CTX["n2"] = len(items)
    rec("c", tool=mod("ui.overlay").active_tool(bpy.context), disk_radius_mm=1e3 * r, clearance_mm=1e3 * best[0],
        pixels=best[1], ring_center=c.tolist())
    request("drag", path=best[1], shot="posed_4_paint_over_disk.png")


# ---------------------------------------------------------------- c2. a plain click paints a dab
@step
def dab():
    ob = hand()
    items = ob.contact_edit.patches
    rec("c", patches_before=CTX["n2"], patches=len(items), axis_unchanged=items[0].axis_json == CTX["c_axis"],
        new_points=len(items[ob.contact_edit.active_index].points))
    px = to_screen(CTX["pad"]("index.03", [0.5]))
    hit = ray_hits(ob, px)[0]
    if hit is None:
        raise RuntimeError(f"the dab pixel {px[0]} misses the hand")
    CTX["dab"] = dict(hit=hit, before=len(items))
    request("drag", path=px, shot="posed_4b_dab.png")         # press and release in place


# ---------------------------------------------------------------- d. drag on the posed hand
def a1_world(item=None):
    pk = mod("store.patches")
    ob = hand()
    st = pk.read(ob, item or pk.item_at(ob, -1)).axis_state()
    return posed().world(st.faces[:1], st.bary[:1])[0]


@step
def drag():
    ob = hand()
    items = ob.contact_edit.patches
    W = posed().world(*mod("store.patches").surface_points(ob, items[ob.contact_edit.active_index]))
    rec("dab", patches_before=CTX["dab"]["before"], patches=len(items), points=len(W), radius=ui().brush_radius,
        max_to_click_mm=1e3 * float(np.linalg.norm(W - np.asarray(CTX["dab"]["hit"]), axis=1).max()))
    set_tool(SELECT)
    ob.contact_edit.active_index = 0
    a1 = a1_world()
    # another point of the posed index pad, the farther of two
    cands = CTX["pad"]("index.03", [0.25, 0.75])
    dst = cands[int(np.argmax(np.linalg.norm(cands - a1, axis=1)))]
    src_px, dst_px = to_screen([a1])[0], to_screen([dst])[0]
    path = [src_px] + [[int(round(src_px[0] + (dst_px[0] - src_px[0]) * t)),
                        int(round(src_px[1] + (dst_px[1] - src_px[1]) * t))] for t in np.linspace(0.2, 1.0, 6)]
    last = ray_hits(ob, [path[-1]])[0]
    if last is None:
        raise RuntimeError(f"the drag target pixel {path[-1]} misses the hand")
    key = addon_key("contact_edit.drag")[0]
    CTX["d"] = dict(a1_before=a1.tolist(), last_hit=last, path=path, key=key,
                    keymap_item=addon_keymap_item("contact_edit.drag"))
    request("key_then_path", key=key, path=path, click=True, shot="posed_5_drag.png")


# ---------------------------------------------------------------- e. rotate with the disk
def start_angle():
    pk = mod("store.patches")
    return json.loads(pk.item_at(hand(), -1).axis_json)["start_angle"]


@step
def rotate():
    a1 = a1_world()
    d = CTX["d"]
    rec("d", **d, tool=mod("ui.overlay").active_tool(bpy.context), a1_after=a1.tolist(),
        a1_to_last_hit_mm=1e3 * float(np.linalg.norm(a1 - np.array(d["last_hit"]))),
        moved_mm=1e3 * float(np.linalg.norm(a1 - np.array(d["a1_before"]))),
        a1_surface_mm=1e3 * float(surface_distance([a1])[0]))
    ds = disks(hand())
    a, clear = free_angle(ds[0], ds[1:])
    _k, c, n, r = ds[0]
    path = to_screen(dial_path(c, n, r, a, a + 1.2))
    CTX["e_angle"] = start_angle()
    CTX["e_edits"] = len(R.S["edits"])
    rec("e", disk_radius_mm=1e3 * r, clearance_mm=1e3 * clear, path=path, start_angle_before=CTX["e_angle"])
    request("drag", path=path, shot="posed_6_rotate.png")


# ---------------------------------------------------------------- f. the overlay on the posed skin
@step
def overlay():
    turn = start_angle() - CTX["e_angle"]
    turn = (turn + np.pi) % (2 * np.pi) - np.pi
    rec("e", start_angle_after=start_angle(), turn=float(turn),
        edits=R.S["edits"][CTX["e_edits"]:][:40])
    win, area, region = view3d()
    with bpy.context.temp_override(window=win, area=area, region=region):
        geo = mod("ui.overlay").overlay_geometry(bpy.context)
    out = []
    for kind, P, _col in geo:
        d = surface_distance(P)
        out.append(dict(kind=kind, n=len(P), max_surface_mm=1e3 * float(d.max()) if len(d) else 0.0))
    rec("f", entries=out, hand_patches=len(hand().contact_edit.patches))
    request("hover", path=[[700, 120]], shot="posed_7_overlay.png")


# ---------------------------------------------------------------- g. the solve key
@step
def solve_key():
    pk = mod("store.patches")
    h, mug = hand(), bpy.data.objects["CE_Mug"]
    pk.store_pairs(h, mug, CTX["pairs"])             # the default pairs again (the artist's stay)
    mug.hide_set(False)
    look_along(np.array(mug.location) + [0.0, 0.0, 0.045], (-0.55, 0.7, -0.45), (0, 0, 1), 0.3)
    for ob in bpy.context.selected_objects:
        ob.select_set(False)
    bpy.context.view_layer.objects.active = h
    h.select_set(True)
    arm = bpy.data.objects["CE_HandRig"]
    CTX["g_report"] = arm.get("contact_edit_report")
    CTX["g_samples"] = []
    CTX["g_t0"] = time.time()

    def watch():
        CTX["g_samples"].append([round(time.time() - CTX["g_t0"], 2), modal_running("solve_grasp"),
                                 sorted({op.bl_idname for op in getattr(view3d()[0], "modal_operators", [])})])
    R.watch.append(watch)
    key = addon_key("contact_edit.solve_grasp")[0]
    _win, _area, region = view3d()
    at = [region.x + region.width // 2, view3d()[0].height - 1 - (region.y + region.height // 2)]
    rec("g", key=key, keymap_item=addon_keymap_item("contact_edit.solve_grasp"), at=at,
        paired_patches=sum(it.paired_object is not None for it in h.contact_edit.patches),
        hand_patches=len(h.contact_edit.patches))
    request("key", key=key, at=at, shot="posed_8_solve.png")


@step
def solve_wait():
    arm = bpy.data.objects["CE_HandRig"]
    s = CTX["g_samples"]
    seen = any(x[1] for x in s)
    changed = arm.get("contact_edit_report") != CTX["g_report"]
    running = modal_running("solve_grasp")
    if not ((seen or changed) and not running) and time.time() - CTX["g_t0"] < 90:
        return WAIT
    rep = json.loads(arm["contact_edit_report"]) if "contact_edit_report" in arm else {}
    rec("g", seen_running=seen, report_changed=changed, still_running=bool(running),
        status=rep.get("status"), seconds=round(time.time() - CTX["g_t0"], 2),
        modal_seen=sorted({n for x in s for n in x[2]}), samples=len(s))
    R.watch.clear()


R.start()
