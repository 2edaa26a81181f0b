# SPDX-License-Identifier: GPL-3.0-or-later
"""Write ``assets/convex/<key>.npz``: the convex decompositions of the
default scene's non-convex objects (the mug, the scissors), which the
MuJoCo Preview looks up by mesh fingerprint before running CoACD
(``operators/sim/convex.py``).  Deterministic (CoACD seed 0).

    .venv/bin/python assets/convex_library.py      (~40 s)
"""
import argparse
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(ROOT / "assets" / "default_scene.blend"))
    ap.add_argument("--out", default=str(ROOT / "assets" / "convex"))
    args = ap.parse_args(argv)
    from extpath import load_extension
    load_extension()
    import bpy
    import numpy as np
    from contact_edit_ext.operators.sim.convex import local_mesh
    from contact_edit_ext.solvers.sim import SimSettings, decompose as dc
    s = SimSettings()
    bpy.ops.wm.open_mainfile(filepath=args.scene)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for ob in sorted(bpy.data.objects, key=lambda o: o.name):
        if ob.type != "MESH" or not ob.name.startswith("CE_") or ob.name == "CE_Hand":
            continue
        V, F, _ = local_mesh(ob)
        if not dc.needs_decomposition(V, F):
            print(f"{ob.name:12s} convex: one hull")
            continue
        t0 = time.perf_counter()
        parts = dc.convex_parts(V, F, s.decompose_threshold, s.decompose_parts)
        key = dc.fingerprint(V, F, s.decompose_threshold, s.decompose_parts)
        counts, points = dc.pack(parts)
        np.savez_compressed(out / f"{key}.npz", key=key, counts=np.asarray(counts, np.int64),
                            points=points.astype(np.float64), object=ob.name,
                            threshold=s.decompose_threshold, max_parts=s.decompose_parts)
        print(f"{ob.name:12s} {len(parts)} parts, {len(points) // 3} points, {time.perf_counter() - t0:.1f} s "
              f"-> {key}.npz")


if __name__ == "__main__":
    main()
