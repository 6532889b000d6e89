"""Builds Blender scenes from ccap files (the bpy side; file logic is in ccapfile.py)."""

import os

import bpy
from mathutils import Vector

from . import ccapfile as cf

ROOT_KIND = "ccap_kind"


def _link(context, ob, collection):
    collection.objects.link(ob)
    return ob


def _new_collection(context, name):
    col = bpy.data.collections.new(name)
    context.scene.collection.children.link(col)
    return col


def _root(context, collection, name, kind, path, width, height, scale):
    root = bpy.data.objects.new(name, None)
    root.empty_display_type = "PLAIN_AXES"
    root.empty_display_size = max(width, height) * 0.05
    root.scale = (scale, scale, scale)
    root[ROOT_KIND] = kind
    root["ccap_file"] = os.path.abspath(path)
    root["ccap_sha1"] = cf.file_sha1(path)
    root["ccap_width"] = width
    root["ccap_height"] = height
    return _link(context, root, collection)


def add_markers(scene, labels):
    """Timeline markers {frame: text}, replacing earlier ccap markers on those frames."""
    for m in list(scene.timeline_markers):
        if m.name.startswith("ccap ") and m.frame in labels:
            scene.timeline_markers.remove(m)
    for f in sorted(labels):
        scene.timeline_markers.new("ccap " + labels[f], frame=f)


def set_frame_range(scene, first, last):
    scene.frame_start = first
    scene.frame_end = last
    scene.frame_current = first


def setup_camera(context, collection, root, width, height, plates_abs, first, last, use_background):
    """Orthographic camera looking down -Z at the plate rectangle [0,W]x[0,H] of @root's space;
    render size W x H, so camera view and render line up with the plates pixel for pixel."""
    scene = context.scene
    s = root.scale[0]
    cam_data = bpy.data.cameras.new(root.name + " camera")
    cam_data.type = "ORTHO"
    cam_data.ortho_scale = max(width, height) * s
    depth = max(width, height)
    cam_data.clip_start = 0.01 * depth * s
    cam_data.clip_end = 4.0 * depth * s
    cam = bpy.data.objects.new(root.name + " camera", cam_data)
    cam.location = root.matrix_basis @ Vector((width / 2.0, height / 2.0, depth))
    cam.rotation_euler = root.matrix_basis.to_euler()
    _link(context, cam, collection)
    scene.camera = cam
    scene.render.resolution_x = width
    scene.render.resolution_y = height
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0
    missing = None
    if use_background:
        first_plate = cf.frame_path(plates_abs, first)
        if os.path.exists(first_plate):
            img = bpy.data.images.load(first_plate, check_existing=True)
            img.source = "SEQUENCE"
            bg = cam_data.background_images.new()
            bg.image = img
            bg.alpha = 1.0
            bg.frame_method = "FIT"
            bg.display_depth = "BACK"
            # Blender shows file number (frame - frame_start + 1 + frame_offset): scene frame F -> plate F.
            bg.image_user.frame_start = first
            bg.image_user.frame_duration = last - first + 1
            bg.image_user.frame_offset = first - 1
            cam_data.show_background_images = True
        else:
            missing = first_plate
    return cam, missing


# ---------------------------------------------------------------------------------------------
# SNAPPED.json -> one Grease Pencil object, one layer per part, one drawing per frame
def _gp_material(name, rgb):
    mat = bpy.data.materials.get(name)
    if mat is None or mat.grease_pencil is None:
        mat = bpy.data.materials.new(name)
        bpy.data.materials.create_gpencil_data(mat)
    lin = [c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in rgb]  # Blender colours are linear
    mat.grease_pencil.color = (lin[0], lin[1], lin[2], 1.0)
    mat.grease_pencil.show_fill = False
    return mat


def build_snapped(context, path, data, scale=0.01, camera=True, background=True, frame_range=True, line_px=2.0):
    width, height = data["image"]["width"], data["image"]["height"]
    frames = cf.sorted_frames(data["frames"])
    stem = os.path.splitext(os.path.basename(path))[0]
    col = _new_collection(context, "ccap " + stem)
    root = _root(context, col, "ccap " + stem, "snapped", path, width, height, scale)

    gp = bpy.data.grease_pencils.new("ccap " + stem)
    gp.stroke_depth_order = "2D"
    # Legacy GP strokes (world-space thickness) are line_width / 1000 object units thick: object units are pixels.
    line_width = max(1, int(round(line_px * 1000.0)))
    ob = bpy.data.objects.new("ccap " + stem + " outlines", gp)
    ob.parent = root
    _link(context, ob, col)
    for p, name in enumerate(data["parts"]):
        gp.materials.append(_gp_material("ccap " + name, cf.part_colour(p)))
        layer = gp.layers.new(name, set_active=True)  # each new layer goes above the active one: file order
        for f in frames:
            outline = data["frames"][str(f)]["parts"][p]["outline"]
            gframe = layer.frames.new(f)
            stroke = gframe.strokes.new()
            stroke.display_mode = "3DSPACE"
            stroke.material_index = p
            stroke.use_cyclic = True
            stroke.line_width = line_width
            stroke.points.add(len(outline), pressure=1.0, strength=1.0)
            co = []
            for x, y in outline:
                co.extend(cf.px_to_local(x, y, height))
            stroke.points.foreach_set("co", co)
    ob["ccap_parts"] = list(data["parts"])

    # The fallbacks are the list to review: mark their frames on the timeline.
    per_frame = {}
    for fb in data.get("fallbacks", []):
        if isinstance(fb, dict) and isinstance(fb.get("frame"), int):
            per_frame[fb["frame"]] = per_frame.get(fb["frame"], 0) + 1
    add_markers(context.scene, {f: "%d fallback%s" % (n, "" if n == 1 else "s") for f, n in per_frame.items()})

    info = {"root": root, "object": ob, "frames": (frames[0], frames[-1]), "missing_plate": None}
    if frame_range:
        set_frame_range(context.scene, frames[0], frames[-1])
    if camera:
        plates = cf.resolve(path, data["plates"])
        _, info["missing_plate"] = setup_camera(context, col, root, width, height, plates, frames[0], frames[-1], background)
    return info


# ---------------------------------------------------------------------------------------------
# SOLVED.json -> one control empty per point (keyed every frame), one closed curve per part hooked to them
def control_empties(root):
    """Control empties under @root by point index."""
    out = {}
    for ob in root.children:
        if "ccap_point" in ob:
            out[int(ob["ccap_point"])] = ob
    return out


def _set_keys(ob, frames, xs, ys):
    """Replaces the location X/Y animation of @ob by linear keys (faster than keyframe_insert)."""
    if ob.animation_data is None:
        ob.animation_data_create()
    act = ob.animation_data.action
    if act is None:
        act = bpy.data.actions.new(ob.name)
        ob.animation_data.action = act
    for idx, vals in ((0, xs), (1, ys)):
        fc = act.fcurves.find("location", index=idx)
        if fc is not None:
            act.fcurves.remove(fc)
        fc = act.fcurves.new("location", index=idx, action_group="Object Transforms")
        fc.keyframe_points.add(len(frames))
        co = []
        for f, v in zip(frames, vals):
            co.extend((float(f), float(v)))
        fc.keyframe_points.foreach_set("co", co)
        for kp in fc.keyframe_points:
            kp.interpolation = "LINEAR"
        fc.update()


def apply_solved(root, solved):
    """Keys every control empty of @root on every SOLVED.json frame (used on import and re-solve)."""
    height = root["ccap_height"]
    frames = cf.sorted_frames(solved["frames"])
    for i, e in control_empties(root).items():
        xs, ys = [], []
        for f in frames:
            x, y = solved["frames"][str(f)]["xy"][i]
            X, Y, _ = cf.px_to_local(x, y, height)
            xs.append(X)
            ys.append(Y)
        _set_keys(e, frames, xs, ys)
        e.location = (xs[0], ys[0], 0.0)
        # Pinned points show as cubes, the rest as spheres; the frames are listed on the empty.
        pinned = [f for f in frames if solved["frames"][str(f)]["state"][i] == "pin"]
        e["ccap_pin_frames"] = pinned
        e.empty_display_type = "CUBE" if pinned else "SPHERE"


def build_solved(context, path, solved, shot, scale=0.01, camera=True, background=True, frame_range=True):
    width, height = shot["image"]["width"], shot["image"]["height"]
    frames = cf.sorted_frames(solved["frames"])
    stem = os.path.splitext(os.path.basename(path))[0]
    col = _new_collection(context, "ccap " + stem)
    root = _root(context, col, "ccap " + stem, "solved", path, width, height, scale)
    root["ccap_keys"] = sorted(cf.key_frames(solved, shot))

    ctl_col = bpy.data.collections.new("ccap " + stem + " controls")
    col.children.link(ctl_col)
    empties = []
    for i, pt in enumerate(shot["points"]):
        name = pt.get("name") if isinstance(pt, dict) else None
        e = bpy.data.objects.new("pt %03d%s" % (i, (" " + name) if name else ""), None)
        e.empty_display_type = "SPHERE"
        e.empty_display_size = max(1.0, max(width, height) / 250.0)
        e.parent = root
        e["ccap_point"] = i
        e.lock_location[2] = True
        _link(context, e, ctl_col)
        empties.append(e)
    apply_solved(root, solved)

    curves = []
    for p, part in enumerate(shot["parts"]):
        cu = bpy.data.curves.new("ccap " + part["name"], "CURVE")
        cu.dimensions = "3D"
        sp = cu.splines.new("POLY")
        sp.points.add(len(part["points"]) - 1)
        sp.use_cyclic_u = True
        ob = bpy.data.objects.new(part["name"], cu)
        ob.parent = root
        ob["ccap_part"] = part["name"]
        ob["ccap_points"] = list(part["points"])
        ob.color = (*cf.part_colour(p), 1.0)
        _link(context, ob, col)
        # Each curve point rests at the origin and its hook carries it to its control empty, so
        # a joint point shared by two parts is one empty and moves both outlines.
        for k, q in enumerate(part["points"]):
            sp.points[k].co = (0.0, 0.0, 0.0, 1.0)
            m = ob.modifiers.new("pt %03d" % q, "HOOK")
            m.object = empties[q]
            m.vertex_indices_set([k])
        curves.append(ob)

    add_markers(context.scene, {f: "key" for f in root["ccap_keys"]})  # keys come from RIG.json: not pinned here

    info = {"root": root, "curves": curves, "empties": empties, "frames": (frames[0], frames[-1]), "missing_plate": None}
    if frame_range:
        set_frame_range(context.scene, frames[0], frames[-1])
    if camera:
        plates = cf.resolve(cf.resolve(path, solved["shot"]), shot["plates"])
        _, info["missing_plate"] = setup_camera(context, col, root, width, height, plates, frames[0], frames[-1], background)
    return info


def find_solved_root(context):
    """The SOLVED import to work on: the active object's, else the only one in the scene."""
    ob = context.active_object
    while ob is not None:
        if ob.get(ROOT_KIND) == "solved":
            return ob
        ob = ob.parent
    roots = [o for o in context.scene.objects if o.get(ROOT_KIND) == "solved"]
    if len(roots) == 1:
        return roots[0]
    if not roots:
        raise cf.CcapInputError("scene", "objects", "no imported SOLVED.json (File > Import > ccap first)")
    raise cf.CcapInputError("scene", "objects", "%d SOLVED imports: select an object of the one to use" % len(roots))


def scene_positions(context, root, frames):
    """(frame, point) -> ccap pixel (x, y) of every control empty: its keyed animation on each
    frame, and on the current frame its live location (a move not keyed yet counts)."""
    height = root["ccap_height"]
    current = context.scene.frame_current
    out = {}
    for i, e in control_empties(root).items():
        fcs = {}
        if e.animation_data and e.animation_data.action:
            for idx in (0, 1):
                fcs[idx] = e.animation_data.action.fcurves.find("location", index=idx)
        for f in frames:
            if f == current or fcs.get(0) is None or fcs.get(1) is None:
                X, Y = e.location[0], e.location[1]
                if f != current:
                    continue
            else:
                X, Y = fcs[0].evaluate(f), fcs[1].evaluate(f)
            out[(f, i)] = cf.local_to_px(X, Y, height)
    return out
