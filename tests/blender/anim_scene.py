# SPDX-License-Identifier: GPL-3.0-or-later
"""Write the scene of the animated-contacts window test with the bpy module:
the default scene, the five default pairs on the mug, the mug's index-tip
patch keyed to slide 10 mm and turn 0.3 rad and the thumb tip to slide 5 mm
over frames 1-60 (bench/animation.py's setup), the Grasp panel's rig and
skin set, the Animation panel's range 1-60.  Usage: anim_scene.py OUT.blend"""
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT))


def main(out):
    import animation                     # bench/animation.py
    bpy = animation.setup()
    s = bpy.context.scene
    s.frame_start, s.frame_end = 1, 60
    g = s.contact_edit_grasp
    g.rig, g.hand = bpy.data.objects["CE_HandRig"], bpy.data.objects["CE_Hand"]
    g.prior = "REST"
    a = s.contact_edit_anim
    a.frame_start, a.frame_end = 1, 60
    s.frame_set(5)
    bpy.ops.wm.save_as_mainfile(filepath=str(out))
    print("WROTE", out)


if __name__ == "__main__":
    main(pathlib.Path(sys.argv[1]).resolve())
