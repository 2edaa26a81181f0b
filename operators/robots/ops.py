# SPDX-License-Identifier: GPL-3.0-or-later
"""``contact_edit.import_robot_hand``: a URDF or MJCF hand (compiled by
MuJoCo) as an armature + rigid link meshes + the manifold wrapper.  EXEC
for batch jobs (``filepath``, ``name``, ``wrapper_voxel``, ``report_path``),
a file browser when invoked; a failure leaves the scene as it was."""
import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from ...contact_edit.errors import ContactEditError
from ..reporting import reports_errors


class CONTACTEDIT_OT_import_robot_hand(bpy.types.Operator):
    """Import a robot hand from URDF or MJCF (MuJoCo compiles it) as an armature with its links and a wrapper mesh for the contact patches"""
    bl_idname = "contact_edit.import_robot_hand"
    bl_label = "Import Robot Hand"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(name="File", subtype="FILE_PATH", default="",
                             description="URDF (.urdf) or MJCF (.xml) file of the hand")
    filter_glob: StringProperty(default="*.xml;*.urdf;*.mjcf", options={"HIDDEN"})
    name: StringProperty(name="Name", default="", description="Armature name (empty: the model's name)")
    wrapper_voxel: FloatProperty(name="Wrapper Voxel", default=0.003, min=1e-4, max=0.05, subtype="DISTANCE",
                                 description="Voxel size of the manifold wrapper around the links (m)")
    wrapper: BoolProperty(name="Make Wrapper", default=True,
                          description="Wrap the links in one manifold mesh that carries the patches")
    geoms: EnumProperty(name="Link Meshes", default="visual",
                        items=(("visual", "Visual", "The visual meshes (collision meshes where a link has none)"),
                               ("collision", "Collision", "The colliding meshes (visual where a link has none)"),
                               ("all", "All", "Visual and collision meshes")))
    max_link_faces: IntProperty(name="Max Link Faces", default=10000, min=0, max=10_000_000,
                                description="Decimate link meshes above this many triangles for Blender "
                                            "(the MuJoCo model keeps the file's links; 0 = keep all)")
    fit_loops: BoolProperty(name="Fit Closed Loops", default=True,
                            description="Closed linkages (four-bars): the loop joints follow the loop's driver "
                                        "by polynomials fitted to MuJoCo's solution (else they move freely)")
    report_path: StringProperty(name="Report Path", subtype="FILE_PATH", default="",
                                description="Write the JSON report here ('//' = next to the .blend file)")

    @reports_errors
    def execute(self, context):
        from ..grasp.settings import settings
        from ..grasp.solve import write_report
        from .importer import import_robot_hand
        if not self.filepath:
            raise ContactEditError("Choose a URDF or MJCF file to import")
        rep = import_robot_hand(context, self.filepath, self.name, self.wrapper_voxel, self.geoms, self.wrapper,
                                self.max_link_faces, self.fit_loops)
        try:
            write_report(self.report_path, rep)
        except ContactEditError:
            from .importer import remove_import
            remove_import(rep)
            raise
        arm = bpy.data.objects[rep["armature"]]
        s = settings(context)
        s.rig = arm
        if rep["wrapper"]:
            s.hand = bpy.data.objects[rep["wrapper"]]
        extra = f"; approximated: {'; '.join(rep['approximated'])}" if rep["approximated"] else ""
        if rep["wrapper_pieces"] > 1:
            extra += (f"; the wrapper is {rep['wrapper_pieces']} separate pieces (a patch stays on one): "
                      "a smaller Wrapper Voxel joins them")
        if rep["unsolved_joints"]:
            extra += f"; the grasp solver cannot move joint(s) {', '.join(rep['unsolved_joints'])} yet"
        self.report({"WARNING"} if extra else {"INFO"},
                    f"{arm.name}: {rep['joints']} joints, {len(rep['parts'])} links, wrapper "
                    f"{rep['wrapper'] or 'none'}{extra}")
        return {"FINISHED"}

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}


def _menu(self, context):
    self.layout.operator(CONTACTEDIT_OT_import_robot_hand.bl_idname, text="Robot Hand (URDF/MJCF, ContactEdit)")


_classes = (CONTACTEDIT_OT_import_robot_hand,)
_register, _unregister = bpy.utils.register_classes_factory(_classes)


def register():
    _register()
    bpy.types.TOPBAR_MT_file_import.append(_menu)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(_menu)
    _unregister()
