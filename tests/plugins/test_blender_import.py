"""Headless test of the ccap Blender add-on, from the source tree.

blender --background --factory-startup --python-exit-code 1 --python tests/plugins/test_blender_import.py -- \
    SNAPPED.json SOLVED.json [--out DIR] [--tools DIR]

Checks: layers/objects per part, frame range, vertex positions at a frame against the JSON through the
documented mapping, the camera framing, errors on wrong files, the PINS.json export (and, with
--tools, the re-solve from Blender: pinned points sit exactly at their pins afterwards).
"""

import json
import os
import sys
import tempfile
import traceback

import addon_utils
import bpy
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector

HERE = os.path.dirname(os.path.abspath(__file__))
sys.dont_write_bytecode = True  # no __pycache__ in the source tree
sys.path.insert(0, os.path.normpath(os.path.join(HERE, "..", "..", "plugins", "blender")))
sys.path.insert(0, HERE)
import mini_schema  # noqa: E402

SCHEMAS = os.path.normpath(os.path.join(HERE, "..", "..", "data", "schema"))


def schema(kind):
    with open(os.path.join(SCHEMAS, kind + ".schema.json")) as f:
        return json.load(f)

argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
if len(argv) < 2:
    print("usage: blender ... --python test_blender_import.py -- SNAPPED.json SOLVED.json [--out DIR] [--tools DIR]")
    sys.exit(2)
SNAPPED, SOLVED = os.path.abspath(argv[0]), os.path.abspath(argv[1])
OUT = argv[argv.index("--out") + 1] if "--out" in argv else tempfile.mkdtemp(prefix="ccap-blender-")
TOOLS = argv[argv.index("--tools") + 1] if "--tools" in argv else None
os.makedirs(OUT, exist_ok=True)

failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)


def close(a, b, tol):
    return all(abs(x - y) <= tol for x, y in zip(a, b))


def clear_scene():
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    for col in list(bpy.data.collections):
        bpy.data.collections.remove(col)


def expect_error(fn, needle, what):
    try:
        fn()
    except RuntimeError as e:  # bpy.ops turns an ERROR report into RuntimeError
        check(needle in str(e), "%s (%s)" % (what, str(e).strip().splitlines()[-1]))
        return
    check(False, what + " (no error)")


def main():
    mod = addon_utils.enable("ccap_blender", default_set=True, handle_error=None)
    check(mod is not None and hasattr(bpy.ops.import_scene, "ccap"), "add-on enabled from the source tree")
    from ccap_blender import ccapfile as cf
    import ccap_blender

    snapped = json.load(open(SNAPPED))
    solved = json.load(open(SOLVED))
    mini_schema.validate(snapped, schema("snapped"))
    mini_schema.validate(solved, schema("solved"))
    check(True, "input files conform to their schemas")
    shot = json.load(open(cf.resolve(SOLVED, solved["shot"])))
    W, H = snapped["image"]["width"], snapped["image"]["height"]
    sframes = sorted(int(k) for k in snapped["frames"])
    scale = 0.01
    clear_scene()
    sc = bpy.context.scene

    # --- SNAPPED: one Grease Pencil object, one layer per part, one drawing per frame
    check(bpy.ops.import_scene.ccap(filepath=SNAPPED, scale=scale) == {"FINISHED"}, "import SNAPPED finished")
    gps = [o for o in sc.objects if o.type == "GPENCIL"]
    check(len(gps) == 1, "one Grease Pencil object")
    gp = gps[0]
    layers = gp.data.layers
    check(len(layers) == len(snapped["parts"]), "layers = parts (%d)" % len(snapped["parts"]))
    check([l.info for l in layers] == snapped["parts"], "layer names = part names, in order: %s" % [l.info for l in layers])
    check(all(len(l.frames) == len(sframes) for l in layers), "one drawing per frame per layer")
    check((sc.frame_start, sc.frame_end) == (sframes[0], sframes[-1]), "frame range %d-%d" % (sframes[0], sframes[-1]))
    root = gp.parent
    mid = sframes[len(sframes) // 2]
    p = len(snapped["parts"]) // 2
    outline = snapped["frames"][str(mid)]["parts"][p]["outline"]
    gframe = [f for f in layers[p].frames if f.frame_number == mid][0]
    pts = gframe.strokes[0].points
    check(len(pts) == len(outline), "stroke has the outline's %d vertices" % len(outline))
    worst = 0.0
    for k in range(len(outline)):
        X, Y, Z = cf.px_to_local(*outline[k], H)
        worst = max(worst, abs(pts[k].co[0] - X), abs(pts[k].co[1] - Y), abs(pts[k].co[2]))
    check(worst < 1e-3, "every vertex of part %d on frame %d = (x+0.5, H-0.5-y) (max error %.2g px)" % (p, mid, worst))
    x0, y0 = outline[3]
    wexp = Vector(((x0 + 0.5) * scale, (H - 0.5 - y0) * scale, 0.0))
    check((root.matrix_world @ gp.matrix_world.inverted() @ gp.matrix_world @ Vector(pts[3].co) - wexp).length < 1e-5,
          "world position = local * units-per-pixel")
    nfb = {}
    for fb in snapped["fallbacks"]:
        nfb[fb["frame"]] = nfb.get(fb["frame"], 0) + 1
    marks = {m.frame: m.name for m in sc.timeline_markers}
    check(all(marks.get(f, "").startswith("ccap %d fallback" % n) for f, n in nfb.items()) and len(marks) == len(nfb),
          "a timeline marker per frame with fallbacks (%d frames)" % len(nfb))
    cam = sc.camera
    check(cam is not None and cam.data.type == "ORTHO", "orthographic camera")
    check((sc.render.resolution_x, sc.render.resolution_y) == (W, H), "render size = plate size")
    # Pixel centre (x, y) must project to ((x + 0.5) / W, 1 - (y + 0.5) / H) in the camera view.
    for (x, y) in ((0.0, 0.0), (W - 1.0, H - 1.0), (x0, y0)):
        v = world_to_camera_view(sc, cam, root.matrix_world @ Vector(cf.px_to_local(x, y, H)))
        check(close(v[:2], ((x + 0.5) / W, 1.0 - (y + 0.5) / H), 1e-5), "camera view of pixel (%g, %g)" % (x, y))
    bgs = cam.data.background_images
    if bgs:
        iu = bgs[0].image_user
        check((iu.frame_start, iu.frame_duration, iu.frame_offset) == (sframes[0], len(sframes), sframes[0] - 1),
              "plate background: scene frame F shows plate F")
    else:
        print("note: no plate background (plates not found)")

    # --- errors: wrong kind, newer version, broken JSON
    shot_path = cf.resolve(SOLVED, solved["shot"])
    expect_error(lambda: bpy.ops.import_scene.ccap(filepath=shot_path), "expected \"snapped\" or \"solved\"",
                 "SHOT.json refused with the kind")
    v2 = os.path.join(OUT, "snapped_v2.json")
    json.dump(dict(snapped, version=2), open(v2, "w"))
    expect_error(lambda: bpy.ops.import_scene.ccap(filepath=v2), "upgrade", "version 2 refused: upgrade")
    bad = os.path.join(OUT, "bad.json")
    d = json.loads(json.dumps(snapped))
    d["frames"][str(mid)]["parts"][p]["outline"][1] = [1.0]
    json.dump(d, open(bad, "w"))
    expect_error(lambda: bpy.ops.import_scene.ccap(filepath=bad), "/frames/%d/parts/%d/outline/1" % (mid, p),
                 "bad outline vertex named by its JSON pointer")

    # --- SOLVED: one curve per part hooked to one control empty per point
    clear_scene()
    check(bpy.ops.import_scene.ccap(filepath=SOLVED, scale=scale) == {"FINISHED"}, "import SOLVED finished")
    curves = [o for o in sc.objects if o.type == "CURVE"]
    check(len(curves) == len(shot["parts"]), "curve objects = parts (%d)" % len(shot["parts"]))
    empties = [o for o in sc.objects if "ccap_point" in o]
    check(len(empties) == len(shot["points"]), "control empties = points (%d)" % len(shot["points"]))
    vframes = sorted(int(k) for k in solved["frames"])
    check((sc.frame_start, sc.frame_end) == (vframes[0], vframes[-1]), "frame range %d-%d" % (vframes[0], vframes[-1]))
    root = empties[0].parent
    keys = set(shot["keys"])
    check({m.frame for m in sc.timeline_markers if m.name == "ccap key"} == keys, "key frames marked on the timeline")
    inter = [f for f in vframes if f not in keys]
    F = inter[len(inter) // 2]

    def curve_px(ob, frame):
        sc.frame_set(frame)
        dg = bpy.context.evaluated_depsgraph_get()
        oe = ob.evaluated_get(dg)
        me = oe.to_mesh()
        inv = root.matrix_world.inverted() @ oe.matrix_world
        out = [cf.local_to_px(*(inv @ v.co)[:2], H) for v in me.vertices]
        oe.to_mesh_clear()
        return out

    worst = 0.0
    for ob in curves:
        got = curve_px(ob, F)
        want = [solved["frames"][str(F)]["xy"][q] for q in ob["ccap_points"]]
        check(len(got) == len(want), "curve %s has its part's %d points" % (ob.name, len(want)))
        worst = max([worst] + [max(abs(a[0] - b[0]), abs(a[1] - b[1])) for a, b in zip(got, want)])
    check(worst < 1e-3, "every curve vertex on frame %d = SOLVED xy through the mapping (max error %.2g px)" % (F, worst))

    # The sidebar panel draws (a recording layout stands in for the UI, absent in background mode).
    labels = []

    class Layout:
        def column(self, align=False):
            return self

        def box(self):
            return self

        def operator(self, idname, text="", icon="NONE"):
            labels.append("op " + idname)

        def label(self, text=""):
            labels.append(text)

    ccap_blender.CCAP_PT_panel.draw(type("P", (), {"layout": Layout()})(), bpy.context)
    check(os.path.basename(SOLVED) in labels and any("keys " in t for t in labels)
          and "op object.ccap_resolve" in labels, "sidebar panel draws: %s" % labels)

    # --- the refinement loop: move points on an intermediate frame, export PINS.json
    byidx = {int(e["ccap_point"]): e for e in empties}
    # A joint point (in two parts) shows the hooks share it.
    count = {}
    for part in shot["parts"]:
        for q in part["points"]:
            count[q] = count.get(q, 0) + 1
    joint = min(q for q, c in count.items() if c > 1)
    other = max(q for q in count if q != joint)
    sc.frame_set(F)
    e = byidx[joint]
    x, y = solved["frames"][str(F)]["xy"][joint]
    moved = (x + 3.25, y - 2.5)
    e.location = cf.px_to_local(*moved, H)
    e.keyframe_insert("location", frame=F)           # the artist keys the move (or auto-key)
    F2 = inter[0]
    sc.frame_set(F2)
    x2, y2 = solved["frames"][str(F2)]["xy"][other]
    moved2 = (x2 - 1.5, y2 + 4.0)
    byidx[other].location = cf.px_to_local(*moved2, H)   # live, not keyed: counts on the current frame
    parts_with_joint = [ob for ob in curves if joint in list(ob["ccap_points"])]
    for ob in parts_with_joint:
        k = list(ob["ccap_points"]).index(joint)
        sc.frame_set(F)
        got = curve_px(ob, F)[k]
        check(close(got, moved, 1e-3), "joint %d moves part %s on frame %d" % (joint, ob.name, F))
    sc.frame_set(F2)
    byidx[other].location = cf.px_to_local(*moved2, H)
    pins_path = os.path.join(OUT, "pins.json")
    check(bpy.ops.export_scene.ccap_pins(filepath=pins_path) == {"FINISHED"}, "export PINS finished")
    doc = json.load(open(pins_path))
    mini_schema.validate(doc, schema("pins"))                # data/schema/pins.schema.json
    cf.check_pins_semantics(doc, solved, shot, pins_path)   # raises on a key frame, unknown point, duplicate...
    try:
        mini_schema.validate({"ccap": "pins", "version": 1, "pins": [{"frame": F, "point": -1, "xy": [0, 0]}]},
                             schema("pins"))
        check(False, "schema check refuses a negative point")
    except ValueError as e:
        check("/pins/0/point" in str(e), "schema check refuses a negative point (%s)" % e)
    check(doc["ccap"] == "pins" and doc["version"] == 1, "PINS.json kind and version")
    prev = cf.previous_pins(solved)
    got = {(p_["frame"], p_["point"]): tuple(p_["xy"]) for p_ in doc["pins"]}
    want = {(F, joint): tuple(round(v, 3) for v in moved), (F2, other): tuple(round(v, 3) for v in moved2)}
    for k_, v in prev.items():
        want.setdefault(k_, tuple(round(c, 3) for c in v))
    check(set(got) == set(want), "pins = the two moved points (+ %d previous pins): %s" % (len(prev), sorted(got)))
    check(all(close(got[k_], want[k_], 1e-6) for k_ in want if k_ in got), "pin xy = moved position (1/1000 px)")
    sorted_ok = [(p_["frame"], p_["point"]) for p_ in doc["pins"]] == sorted(got)
    check(sorted_ok, "pins sorted by frame, point")
    check(all(set(p_) == {"frame", "point", "xy"} for p_ in doc["pins"]), "pins carry exactly frame, point, xy")

    # Moving a point on a key frame is not a pin.
    K = sorted(keys)[0]
    sc.frame_set(K)
    byidx[joint].location = cf.px_to_local(x + 10.0, y, H)
    pins2, warnings = ccap_blender.export_pins(bpy.context, os.path.join(OUT, "pins_key.json"))
    check(all(p_["frame"] != K for p_ in pins2) and any("key frame" in w for w in warnings),
          "a move on key frame %d is a warning, not a pin" % K)
    sc.frame_set(K)   # back to the keyed position

    # --- re-solve from Blender (the tools write SOLVED.json in place, so work on a copy)
    if TOOLS:
        work = os.path.join(OUT, "resolve")
        os.makedirs(work, exist_ok=True)
        copy = os.path.join(work, "solved.json")
        d = json.loads(open(SOLVED).read())
        for field in ("shot", "centers", "fields"):
            d[field] = os.path.relpath(cf.resolve(SOLVED, d[field]), work)
        open(copy, "w").write(json.dumps(d))
        clear_scene()
        bpy.ops.import_scene.ccap(filepath=copy, scale=scale, background=False)
        empties = {int(o["ccap_point"]): o for o in sc.objects if "ccap_point" in o}
        sc.frame_set(F)
        empties[joint].location = cf.px_to_local(*moved, H)
        empties[joint].keyframe_insert("location", frame=F)
        pins_copy = os.path.join(work, "pins.json")
        ccap_blender.export_pins(bpy.context, pins_copy)
        ccap_blender.resolve_with_pins(bpy.context, pins_copy, tool=os.path.join(TOOLS, "ccap-solve"))
        new = json.load(open(copy))
        check(new.get("pins") == "pins.json" and new.get("init") == "solved.json", "re-solve recorded --pins and --init")
        check(new["frames"][str(F)]["state"][joint] == "pin", "re-solved point %d is a pin on frame %d" % (joint, F))
        nx, ny = new["frames"][str(F)]["xy"][joint]
        check(close((nx, ny), (round(moved[0], 3), round(moved[1], 3)), 1e-9), "re-solved pin sits exactly at its xy")
        sc.frame_set(F)
        ex, ey = cf.local_to_px(*empties[joint].location[:2], H)
        check(close((ex, ey), (nx, ny), 1e-3), "scene re-keyed from the new SOLVED.json")
        other_pt = next(q for q in range(len(shot["points"])) if q != joint)
        sc.frame_set(F)
        ox, oy = cf.local_to_px(*empties[other_pt].location[:2], H)
        check(close((ox, oy), new["frames"][str(F)]["xy"][other_pt], 1e-3), "unpinned points follow the new solve")
        check(list(empties[joint]["ccap_pin_frames"]) == [F] and empties[joint].empty_display_type == "CUBE",
              "the pinned point shows as a cube, pinned on frame %d" % F)


try:
    main()
except Exception:
    traceback.print_exc()
    failures.append("exception")
print("%d failure(s)" % len(failures))
if failures:
    sys.exit(1)
