# SPDX-License-Identifier: GPL-3.0-or-later
"""MuJoCo preview benchmark: the default hand (26 DOF) and the default objects.

* model build (``solvers.sim.build_scene``: hulls, MjSpec, compile) of the
  hand + each object, median of ``--repeats``, with the object as the MuJoCo
  Preview builds it (the default ``decompose='AUTO'``: the mug and the
  scissors as their cached convex parts, ``operators/sim/convex``) and as one
  hull; the convex decomposition itself (CoACD, computed once, then cached on
  the object / shipped in ``assets/convex``) timed once per non-convex object
  (``--no-coacd`` skips it: ~45 s);
* simulation speed: ``mj_step`` from the held mug grasp, as a multiple of
  real time, and one 24 fps frame of simulation (the live preview's work per
  frame, without the viewport);
* the whole hold test (open, close, settle, lift, six disturbances: 2.8 s
  simulated) with the default settings, per default object, with its
  verdict per phase (the grasps: the demo's mug grasp and
  ``assets/refine_anchors.default_grasp`` for the others).

Prints a Markdown table; ``--write FILE`` puts it into docs/benchmarks.md.
Target (issue 13): a whole hold test <= 1 s per 2 s simulated.
"""
import pathlib
import sys


import argparse
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench"
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))


def _bench_module(name):
    import importlib.util
    spec = importlib.util.spec_from_file_location(f"bench_{name}", BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod

OBJECTS = ("CE_Mug", "CE_Box", "CE_Sphere", "CE_Cylinder", "CE_Rock", "CE_Scissors")
SHORT = {"close": "close", "settle": "settle", "lift": "lift"}


def setup():
    from extpath import load_extension
    load_extension()
    import bpy
    from contact_edit_ext.operators import bridge
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "assets" / "default_scene.blend"))
    arm, hand_obj = bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"]
    return bpy, bridge, bridge.rig_from_blender(arm, hand_obj), bridge.surface_mesh(hand_obj)


def median_time(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return out, float(np.median(times))


def step_speed(scene, theta, seconds):
    """(x real time, s per 24 fps frame) of mj_step from the closed grasp:
    the hold test's close phase first, then ``seconds`` of free simulation."""
    import mujoco
    from contact_edit_ext.solvers.sim.hold import HoldSettings, hold_test
    r = hold_test(scene, theta, next(iter(scene.object_qpos)),
                  HoldSettings(settle_s=0.0, lift_s=0.0, disturb=()), record=True)
    m, d = scene.model, mujoco.MjData(scene.model)
    d.qpos[:] = r.trajectory.qpos[-1]
    d.ctrl[:] = scene.ctrl(r.trajectory.theta[-1], r.trajectory.base[-1])
    mujoco.mj_forward(m, d)
    n = int(round(seconds / m.opt.timestep))
    t = time.perf_counter()
    mujoco.mj_step(m, d, n)
    wall = time.perf_counter() - t
    per_frame = int(round(1 / 24 / m.opt.timestep))
    frames = []
    for _ in range(24):
        t = time.perf_counter()
        mujoco.mj_step(m, d, per_frame)
        scene.theta_of(d)
        frames.append(time.perf_counter() - t)
    return n * m.opt.timestep / wall, float(np.median(frames)), int(d.ncon)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--objects", nargs="*", default=list(OBJECTS))
    ap.add_argument("--write", help="write the Markdown table to this file")
    ap.add_argument("--no-coacd", action="store_true", help="do not time the convex decomposition itself")
    args = ap.parse_args(argv)
    bpy, bridge, rig, hand = setup()
    from assets.refine_anchors import default_grasp
    from contact_edit_ext.operators.sim.convex import local_mesh, object_parts
    from contact_edit_ext.solvers.sim import SimObject, SimSettings, build_scene, decompose
    from contact_edit_ext.solvers.sim.hold import hold_test
    rows, lines, held, parts_rows = [], [], 0, []
    speed = None
    for name in args.objects:
        ob = bpy.data.objects[name]
        solved = default_grasp(rig, hand, bridge.surface_mesh(ob), name, tuple(ob.location))
        V, _ = bridge.world_arrays(ob)
        parts, info = object_parts(ob, SimSettings())
        objs = [SimObject(name, V, parts=parts)]
        scene, t_build = median_time(lambda: build_scene(rig, solved.theta, objects=objs), args.repeats)
        if parts is not None:
            hull, t_hull = median_time(lambda: build_scene(rig, solved.theta, objects=[SimObject(name, V)]),
                                       args.repeats)
            t_coacd = float("nan")
            if not args.no_coacd:
                Vl, Fl, _ = local_mesh(ob)
                s = SimSettings()
                _, t_coacd = median_time(lambda: decompose.convex_parts(Vl, Fl, s.decompose_threshold,
                                                                        s.decompose_parts), 1)
            m_hull = hull.model.body_mass[hull.object_body[name]] * 1000
            parts_rows.append(f"| {name[3:].lower()} | {len(parts)} | {t_coacd:.1f} | {t_build * 1000:.0f} | "
                              f"{t_hull * 1000:.0f} | {scene.model.body_mass[scene.object_body[name]] * 1000:.0f} | "
                              f"{m_hull:.0f} |")
        if speed is None:
            speed = (name, t_build, scene.model.ngeom) + step_speed(scene, solved.theta, 1.0)
        r, t_hold = median_time(lambda: hold_test(scene, solved.theta, name, record=False), args.repeats)
        held += r.held
        sim = r.timings["simulated_s"]
        mass = scene.model.body_mass[scene.object_body[name]] * 1000
        verdicts = " / ".join(p.verdict for p in r.phases)
        worst = max(r.phases[1:], key=lambda p: p.displacement_m)
        rows.append(f"| {name[3:].lower()} | {mass:.0f} | {solved.contact_distance['mean'] * 1000:.1f} | "
                    f"{t_build * 1000:.0f} | {t_hold:.2f} | {t_hold * 2.0 / sim:.2f} | {sim / t_hold:.1f} | "
                    f"{verdicts} | {worst.displacement_m * 1000:.1f} mm, {max(p.rotation_deg for p in r.phases):.1f} deg |")
    name, t_build, ngeom, x_real, frame, ncon = speed
    lines.append(f"Default hand: 26 DOF, {ngeom} collision geoms (hand hulls + the object's colliders); "
                 f"timestep 2 ms; median of {args.repeats} runs. Hold test: close 0.3 s, settle 0.5 s, lift 10 cm "
                 f"in 0.5 s, disturbances +-x, +-y, +-z 0.25 s each (2.8 s simulated).")
    lines.append("")
    lines.append(f"Hand + {name[3:].lower()}: model build {t_build * 1000:.0f} ms (cached convex parts); "
                 f"mj_step from the closed grasp ({ncon} contacts): {x_real:.1f}x real time; one 24 fps frame "
                 f"of simulation (live preview, without the viewport): {frame * 1000:.1f} ms.")
    lines.append("")
    lines.append("| object | mass (g) | solve: mean contact distance (mm) | build (ms) | hold test (s) | "
                 "per 2 s simulated (s) | x real time | verdicts: close / settle / lift / +x / -x / +y / -y / +z / -z "
                 "| largest drift |")
    lines.append("|---|---|---|---|---|---|---|---|---|")
    lines += rows
    lines.append("")
    lines.append(f"Held through every phase: {held} of {len(args.objects)}. Target: a whole hold test <= 1 s "
                 "per 2 s simulated.")
    if parts_rows:
        lines.append("")
        lines.append("Convex decomposition (CoACD, threshold 0.05, at most 16 parts; computed once, then cached on "
                     "the object, and shipped for the default objects in `assets/convex`):")
        lines.append("")
        lines.append("| object | parts | CoACD (s, once) | build with the cached parts (ms) | build as one hull (ms) | "
                     "mass from the parts (g) | mass as one hull (g) |")
        lines.append("|---|---|---|---|---|---|---|")
        lines += parts_rows
    text = "\n".join(lines)
    print(text)
    if args.write:
        write_block = _bench_module("_report").write_block
        machine = _bench_module("core").machine
        write_block(args.write, "bench/sim.py", f"## MuJoCo preview (`make bench`, bench/sim.py)\n\n"
                    f"Machine: {machine()}.\n\n{text}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
