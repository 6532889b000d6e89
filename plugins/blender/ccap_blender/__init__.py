"""ccap for Blender: import ccap-snap / ccap-solve results, export the artist's pins, re-solve.

File > Import > ccap SNAPPED/SOLVED (.json)
File > Export > ccap PINS (.json)
Object > ccap: Re-solve with Pins   (runs ccap-solve --pins --init, reloads the result)
See plugins/README.md.
"""

bl_info = {
    "name": "ccap: cartoon capture",
    "author": "ccap",
    "version": (1, 0, 0),
    "blender": (3, 4, 0),
    "location": "File > Import/Export > ccap",
    "description": "Import ccap SNAPPED.json / SOLVED.json (Zhou & Xiao 2010 cartoon capture), export PINS.json",
    "category": "Import-Export",
}

if "bpy" in locals():  # reload support (F8 / script reload)
    import importlib
    importlib.reload(ccapfile)  # noqa: F821
    importlib.reload(scene)  # noqa: F821

import os
import shutil
import subprocess

import bpy
from bpy.props import BoolProperty, FloatProperty, StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from . import ccapfile, scene


class CcapPreferences(bpy.types.AddonPreferences):
    bl_idname = __name__
    tools_dir: StringProperty(name="ccap tools folder", subtype="DIR_PATH",
                              description="Folder holding ccap-solve (empty: search PATH)")

    def draw(self, context):
        self.layout.prop(self, "tools_dir")


def _tool(context, name):
    prefs = context.preferences.addons.get(__name__)
    folder = prefs.preferences.tools_dir if prefs else ""
    folder = folder or os.environ.get("CCAP_TOOLS_DIR", "")
    if folder:
        exe = os.path.join(bpy.path.abspath(folder), name)
        if os.path.isfile(exe):
            return exe
    return shutil.which(name)


class CCAP_OT_import(bpy.types.Operator, ImportHelper):
    """Import a ccap SNAPPED.json (Grease Pencil outlines) or SOLVED.json (control points and part curves)"""
    bl_idname = "import_scene.ccap"
    bl_label = "Import ccap"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})
    scale: FloatProperty(name="Units per pixel", default=0.01, min=1e-6, soft_max=1.0,
                         description="Scale of the root empty: Blender units per plate pixel")
    camera: BoolProperty(name="Camera", default=True, description="Add an orthographic camera framing the plate")
    background: BoolProperty(name="Plates as background", default=True,
                             description="Show the plate sequence behind the camera view")
    frame_range: BoolProperty(name="Set frame range", default=True, description="Scene frame range = the shot's")

    def execute(self, context):
        try:
            kind = ccapfile.read_json(self.filepath, ["snapped", "solved"])["ccap"]
            if kind == "snapped":
                data = ccapfile.read_json(self.filepath, ["snapped"])
                info = scene.build_snapped(context, self.filepath, data, self.scale, self.camera, self.background,
                                           self.frame_range)
                what = "%d parts as Grease Pencil layers" % len(data["parts"])
            else:
                solved, shot = ccapfile.load_solved(self.filepath)
                info = scene.build_solved(context, self.filepath, solved, shot, self.scale, self.camera,
                                          self.background, self.frame_range)
                what = "%d part curves, %d control points" % (len(info["curves"]), len(info["empties"]))
        except ccapfile.CcapInputError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        if info["missing_plate"]:
            self.report({"WARNING"}, "plate not found, no background: %s" % info["missing_plate"])
        self.report({"INFO"}, "ccap: %s, frames %d-%d" % (what, info["frames"][0], info["frames"][1]))
        return {"FINISHED"}


def export_pins(context, filepath, tolerance=0.01, keep_previous=True):
    """Writes PINS.json from the control empties of the SOLVED import; returns (pins, warnings)."""
    root = scene.find_solved_root(context)
    src = root["ccap_file"]
    if not os.path.exists(src):
        raise ccapfile.CcapInputError(src, "file", "the imported SOLVED.json is gone")
    if ccapfile.file_sha1(src) != root["ccap_sha1"]:
        raise ccapfile.CcapInputError(src, "file", "changed since it was imported: re-import it (or re-solve) first")
    solved, shot = ccapfile.load_solved(src)
    frames = ccapfile.sorted_frames(solved["frames"])
    positions = scene.scene_positions(context, root, frames)
    pins, warnings = ccapfile.make_pins(solved, shot, positions, tolerance, keep_previous)
    doc = {"ccap": "pins", "version": 1, "pins": pins}
    ccapfile.check_pins_semantics(doc, solved, shot, filepath)
    ccapfile.write_text_atomic(filepath, ccapfile.dumps_pins(pins))
    root["ccap_pins"] = os.path.abspath(filepath)
    return pins, warnings


class CCAP_OT_export_pins(bpy.types.Operator, ExportHelper):
    """Write PINS.json: every control point moved away from its solved position on an intermediate frame"""
    bl_idname = "export_scene.ccap_pins"
    bl_label = "Export ccap PINS"

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})
    tolerance: FloatProperty(name="Tolerance (px)", default=0.01, min=0.0,
                             description="A point counts as moved when this far from its solved position")
    keep_previous: BoolProperty(name="Keep previous pins", default=True,
                                description="Points that were pins in the imported solve stay pins")

    def invoke(self, context, event):
        # Default: the last pins file of this import, else pins.json beside the SOLVED.json.
        if not self.filepath:
            try:
                root = scene.find_solved_root(context)
                self.filepath = root.get("ccap_pins") or os.path.join(os.path.dirname(root["ccap_file"]), "pins.json")
            except ccapfile.CcapInputError:
                return ExportHelper.invoke(self, context, event)
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        try:
            pins, warnings = export_pins(context, self.filepath, self.tolerance, self.keep_previous)
        except ccapfile.CcapInputError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        for w in warnings:
            self.report({"WARNING"}, w)
        self.report({"INFO"}, "ccap: %d pins written to %s" % (len(pins), self.filepath))
        return {"FINISHED"}


def resolve_with_pins(context, pins_path, tool=None, extra_args=()):
    """The paper's refinement step: ccap-solve SHOT --centers --fields -o SOLVED --pins PINS --init SOLVED,
    then the control empties are re-keyed from the new SOLVED.json. Returns the tool's stderr."""
    root = scene.find_solved_root(context)
    src = root["ccap_file"]
    solved = ccapfile.read_json(src, ["solved"])
    for field in ("centers", "fields"):
        if field not in solved:
            raise ccapfile.CcapInputError(src, "/" + field, "missing: cannot re-solve")
    exe = tool or _tool(context, "ccap-solve")
    if not exe:
        raise ccapfile.CcapInputError("ccap-solve", "tool", "not found: set the add-on's tools folder or PATH")
    cmd = [exe, ccapfile.resolve(src, solved["shot"]), "--centers", ccapfile.resolve(src, solved["centers"]),
           "--fields", ccapfile.resolve(src, solved["fields"]), "-o", src, "--pins", os.path.abspath(pins_path),
           "--init", src, "--quiet", *extra_args]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        last = (run.stderr.strip().splitlines() or ["exit status %d" % run.returncode])[-1]
        raise ccapfile.CcapInputError(src, "ccap-solve", last)
    new_solved, _ = ccapfile.load_solved(src)
    scene.apply_solved(root, new_solved)
    root["ccap_sha1"] = ccapfile.file_sha1(src)
    context.scene.frame_set(context.scene.frame_current)
    return run.stderr


class CCAP_OT_resolve(bpy.types.Operator):
    """Export PINS.json beside the SOLVED.json, run ccap-solve --pins --init on it and reload the result"""
    bl_idname = "object.ccap_resolve"
    bl_label = "ccap: Re-solve with Pins"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        try:
            root = scene.find_solved_root(context)
            pins_path = root.get("ccap_pins") or os.path.join(os.path.dirname(root["ccap_file"]), "pins.json")
            pins, warnings = export_pins(context, pins_path)
            for w in warnings:
                self.report({"WARNING"}, w)
            resolve_with_pins(context, pins_path)
        except ccapfile.CcapInputError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, "ccap: re-solved with %d pins" % len(pins))
        return {"FINISHED"}


class CCAP_PT_panel(bpy.types.Panel):
    """3D View sidebar > ccap: the loop's buttons and what is loaded."""
    bl_label = "ccap"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "ccap"

    def draw(self, context):
        col = self.layout.column(align=True)
        col.operator(CCAP_OT_import.bl_idname, text="Import SNAPPED/SOLVED", icon="IMPORT")
        col.operator(CCAP_OT_export_pins.bl_idname, text="Export PINS", icon="EXPORT")
        col.operator(CCAP_OT_resolve.bl_idname, text="Re-solve with Pins", icon="FILE_REFRESH")
        try:
            root = scene.find_solved_root(context)
        except ccapfile.CcapInputError:
            return
        box = self.layout.box()
        box.label(text=os.path.basename(root["ccap_file"]))
        box.label(text="%d x %d px, keys %s" % (root["ccap_width"], root["ccap_height"],
                                              ", ".join(str(k) for k in root.get("ccap_keys", []))))
        if root.get("ccap_pins"):
            box.label(text="pins: " + os.path.basename(root["ccap_pins"]))


def _menu_import(self, context):
    self.layout.operator(CCAP_OT_import.bl_idname, text="ccap SNAPPED/SOLVED (.json)")


def _menu_export(self, context):
    self.layout.operator(CCAP_OT_export_pins.bl_idname, text="ccap PINS (.json)")


def _menu_object(self, context):
    self.layout.operator(CCAP_OT_resolve.bl_idname)


_classes = (CcapPreferences, CCAP_OT_import, CCAP_OT_export_pins, CCAP_OT_resolve, CCAP_PT_panel)


def register():
    for c in _classes:
        bpy.utils.register_class(c)
    bpy.types.TOPBAR_MT_file_import.append(_menu_import)
    bpy.types.TOPBAR_MT_file_export.append(_menu_export)
    bpy.types.VIEW3D_MT_object.append(_menu_object)


def unregister():
    bpy.types.VIEW3D_MT_object.remove(_menu_object)
    bpy.types.TOPBAR_MT_file_export.remove(_menu_export)
    bpy.types.TOPBAR_MT_file_import.remove(_menu_import)
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)
