"""ccap for Nuke: Roto shapes from SNAPPED.json, plate/matte Reads, and a helper that runs ccap stages.

Put this file on NUKE_PATH (e.g. ~/.nuke) and, in the Script Editor:

    import ccap_nuke
    ccap_nuke.create_roto("/shots/sh010/ccap/snapped.json")      # Roto node, one shape per part
    ccap_nuke.create_reads("/shots/sh010/ccap/snapped.json")     # plates + mattes Read nodes
    ccap_nuke.run_stage("snap", "/shots/sh010/ccap/solved.json", "/shots/sh010/ccap/snapped.json")
    ccap_nuke.create_stage_node("solve", ".../shot.json", ".../solved.json")  # a node with a Run button

Layout: the pure-Python part (file reading, coordinate flip, resampling to a fixed vertex count,
command lines) needs no Nuke and is tested with plain python3 (tests/plugins/test_nuke_logic.py).
Only the functions in the "Nuke layer" section at the end call Nuke's API; they are NOT tested
here (no Nuke on the build machines), see plugins/README.md.

Coordinates: ccap pixels have pixel centres at integer coordinates, origin top-left, y down. Nuke
puts the origin at the bottom-left corner of the format, y up, so pixel centres sit at half
integers. A ccap point (x, y) on a plate H pixels high is Nuke (x + 0.5, H - 0.5 - y).
"""

import json
import math
import os
import re
import shutil
import subprocess

MAX_VERSION = {"snapped": 1, "solved": 1, "shot": 1, "centers": 1, "rig": 1, "pins": 1}

# The pipeline contract's command lines (shared/PIPELINE.md): positional input, then these flags.
STAGES = {
    "label": {"tool": "ccap-label", "input": "rig"},
    "pretrack": {"tool": "ccap-pretrack", "input": "shot"},
    "solve": {"tool": "ccap-solve", "input": "shot"},
    "snap": {"tool": "ccap-snap", "input": "solved"},
}


class CcapInputError(Exception):
    """A bad ccap file or failed stage: 'FILE: FIELD-OR-FRAME: message', as the tools print it."""

    def __init__(self, path, where, message):
        super().__init__("%s: %s: %s" % (path, where, message))
        self.path, self.where, self.message = path, where, message


# =============================================================================================
# Pure Python (tested without Nuke)
# =============================================================================================
def to_nuke(x, y, height):
    """ccap pixel (x right, y down, centres at integers) -> Nuke (origin bottom-left corner, y up)."""
    return (x + 0.5, height - 0.5 - y)


def from_nuke(X, Y, height):
    """Inverse of to_nuke."""
    return (X - 0.5, height - 0.5 - Y)


def resolve(json_path, rel):
    """Paths inside a ccap JSON file are relative to that file's folder."""
    return os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(json_path)), rel))


# A frame token as oiiotool reads it (docs/formats.md, "Frame patterns"): a run of '#'/'@' ('#' 4
# digits, '@' one, a run of 2+ '#' alone one digit per '#'), '%0Nd' / '%d', '$FN' / '$F' / '${FN}', each
# optionally after a frame range 'FIRST-LAST' (dropped). Same rules as cv::ccap::expandFramePattern.
_FRAME_TOKEN = re.compile(r"(\d+-\d+)?([#@]+|%(\d*)d|\$F(\d*)(?![A-Za-z0-9_])|\$\{F(\d*)\})")


def _frame_token(pattern):
    """(match, padding) of the first frame token, or (None, 0)."""
    m = _FRAME_TOKEN.search(pattern)
    if not m:
        return None, 0
    tok = m.group(2)
    if tok[0] in "#@":
        hashes, ats = tok.count("#"), tok.count("@")
        return m, hashes if ats == 0 and hashes >= 2 else 4 * hashes + ats
    digits = m.group(3) if tok[0] == "%" else m.group(4) if m.group(4) is not None else m.group(5)
    return m, int(digits) if digits else 0


def nuke_pattern(pattern):
    """ccap frame pattern ('####', '#', '@@', '%04d', '$F4', 'a.1-12#.exr') -> Nuke's Read notation ('%04d')."""
    m, width = _frame_token(pattern)
    if not m:
        return pattern
    return pattern[:m.start()] + ("%%0%dd" % width if width else "%d") + pattern[m.end():]


def _is_num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _need(path, cond, where, message):
    if not cond:
        raise CcapInputError(path, where, message)


def read_json(path, kinds):
    """Reads a ccap JSON file of one of @kinds, checking kind, version and what this module uses."""
    try:
        with open(path, "r", encoding="utf-8") as f:
            data = json.load(f)
    except FileNotFoundError:
        raise CcapInputError(path, "file", "not found")
    except json.JSONDecodeError as e:
        raise CcapInputError(path, "line %d column %d" % (e.lineno, e.colno), "not JSON (%s)" % e.msg)
    _need(path, isinstance(data, dict) and "ccap" in data, "/ccap", "not a ccap file (no \"ccap\" kind)")
    kind = data["ccap"]
    _need(path, kind in kinds, "/ccap", "is \"%s\", expected %s" % (kind, " or ".join('"%s"' % k for k in kinds)))
    v = data.get("version")
    _need(path, isinstance(v, int) and not isinstance(v, bool) and v >= 1, "/version", "missing or not a positive integer")
    _need(path, v <= MAX_VERSION[kind], "/version",
          "%s version %d is newer than this script reads (%d): upgrade ccap_nuke" % (kind, v, MAX_VERSION[kind]))
    if kind == "snapped":
        _check_snapped(path, data)
    elif kind == "shot":
        _check_shot(path, data)
    return data


def _check_xy_list(path, pts, where):
    _need(path, isinstance(pts, list) and len(pts) >= 2, where, "expected a list of at least 2 [x, y]")
    for i, p in enumerate(pts):
        _need(path, isinstance(p, list) and len(p) == 2 and _is_num(p[0]) and _is_num(p[1]),
              "%s/%d" % (where, i), "expected [x, y] of finite numbers")


def _check_snapped(path, d):
    for field in ("image", "plates", "parts", "segments", "frames"):
        _need(path, field in d, "/" + field, "missing")
    img = d["image"]
    _need(path, isinstance(img, dict) and isinstance(img.get("width"), int) and isinstance(img.get("height"), int)
          and img["width"] > 0 and img["height"] > 0, "/image", "expected positive width and height")
    parts = d["parts"]
    _need(path, isinstance(parts, list) and parts and all(isinstance(p, str) and p for p in parts), "/parts",
          "expected a non-empty list of part names")
    nseg = len(d["segments"])
    _need(path, isinstance(d["frames"], dict) and d["frames"], "/frames", "expected a non-empty object")
    for k, fr in d["frames"].items():
        w = "/frames/" + k
        _need(path, re.fullmatch(r"-?[0-9]+", k) is not None, w, "frame key is not an integer")
        _need(path, isinstance(fr, dict) and isinstance(fr.get("parts"), list) and len(fr["parts"]) == len(parts),
              w + "/parts", "expected %d parts" % len(parts))
        _need(path, isinstance(fr.get("segments"), list) and len(fr["segments"]) == nseg, w + "/segments",
              "expected %d segments" % nseg)
        for i, p in enumerate(fr["parts"]):
            _need(path, isinstance(p, dict) and p.get("name") == parts[i], "%s/parts/%d/name" % (w, i),
                  "expected \"%s\" (the order of /parts)" % parts[i])
            _check_xy_list(path, p.get("outline"), "%s/parts/%d/outline" % (w, i))
        for i, s in enumerate(fr["segments"]):
            _check_xy_list(path, s.get("path") if isinstance(s, dict) else None, "%s/segments/%d/path" % (w, i))


def _check_shot(path, d):
    for field in ("image", "parts", "points", "segments", "frames", "keys"):
        _need(path, field in d, "/" + field, "missing")
    n = len(d["points"])
    for i, p in enumerate(d["parts"]):
        pts = p.get("points") if isinstance(p, dict) else None
        _need(path, isinstance(pts, list) and len(pts) >= 3 and all(isinstance(q, int) and 0 <= q < n for q in pts),
              "/parts/%d/points" % i, "expected at least 3 point indices below %d" % n)


def polyline_length(pts):
    return sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(pts, pts[1:]))


def resample(pts, count):
    """@count points along the open polyline @pts at equal arc-length steps, from pts[0] (exact)
    up to but excluding pts[-1] (the next piece starts there)."""
    total = polyline_length(pts)
    if count <= 0:
        return []
    if total == 0.0:
        return [tuple(pts[0])] * count
    out, j, acc = [], 0, 0.0
    for i in range(count):
        target = total * i / count
        while j < len(pts) - 2 and acc + math.hypot(pts[j + 1][0] - pts[j][0], pts[j + 1][1] - pts[j][1]) < target:
            acc += math.hypot(pts[j + 1][0] - pts[j][0], pts[j + 1][1] - pts[j][1])
            j += 1
        seg = math.hypot(pts[j + 1][0] - pts[j][0], pts[j + 1][1] - pts[j][1])
        t = 0.0 if seg == 0.0 else min(1.0, max(0.0, (target - acc) / seg))
        out.append((pts[j][0] + t * (pts[j + 1][0] - pts[j][0]), pts[j][1] + t * (pts[j + 1][1] - pts[j][1])))
    return out


def part_segments(shot, snapped, where="SNAPPED.json"):
    """For each part, its edges in drawing order as (segment index, reversed)."""
    index = {}
    for s, (a, b) in enumerate(snapped["segments"]):
        index[(a, b)] = (s, False)
        index[(b, a)] = (s, True)
    out = []
    for p, part in enumerate(shot["parts"]):
        pts = part["points"]
        edges = []
        for k in range(len(pts)):
            e = index.get((pts[k], pts[(k + 1) % len(pts)]))
            _need(where, e is not None, "/segments",
                  "no segment for points %d-%d of part %s: SNAPPED.json and SHOT.json do not match"
                  % (pts[k], pts[(k + 1) % len(pts)], part["name"]))
            edges.append(e)
        out.append(edges)
    return out


def roto_shapes(snapped, shot=None, spacing=4.0):
    """One shape per part with the same vertex count on every frame (Roto shapes need that; the
    snapped outlines' counts change from frame to frame). Every vertex lies on the part's outline.

    With the SHOT.json, the outline is cut into its segments' pieces (a piece has as many vertices
    as the segment's path, less the shared end; that holds for the centre, outer and inner outlines
    of ccap-snap --outline) and each piece is resampled to a fixed count (its segment's longest
    path over the shot / @spacing px, at least 1), so each control point keeps one shape vertex on
    every frame - exactly at the point for centre outlines. Without it, or if the pieces do not add
    up, the whole outline is resampled from its first vertex (the part's first control point).
    Returns [{"name", "count", "frames": {frame: [(X, Y) Nuke coordinates]}}].
    """
    height = snapped["image"]["height"]
    frames = sorted(int(k) for k in snapped["frames"])
    fr_of = {f: snapped["frames"][str(f)] for f in frames}
    edges, counts = None, {}
    if shot is not None:
        edges = part_segments(shot, snapped)
        for s in range(len(snapped["segments"])):
            longest = max(polyline_length(fr_of[f]["segments"][s]["path"]) for f in frames)
            counts[s] = max(1, int(math.ceil(longest / spacing)))
    shapes = []
    for p, name in enumerate(snapped["parts"]):
        by_piece = edges is not None and all(
            sum(len(fr_of[f]["segments"][s]["path"]) - 1 for s, _ in edges[p]) == len(fr_of[f]["parts"][p]["outline"])
            for f in frames)
        if not by_piece:
            n = max(3, int(math.ceil(max(polyline_length(o + [o[0]]) for o in
                                         (fr_of[f]["parts"][p]["outline"] for f in frames)) / spacing)))
        per_frame = {}
        for f in frames:
            outline = fr_of[f]["parts"][p]["outline"]
            if by_piece:
                pts, at = [], 0
                for s, _ in edges[p]:
                    size = len(fr_of[f]["segments"][s]["path"]) - 1
                    piece = outline[at:at + size] + [outline[(at + size) % len(outline)]]
                    pts.extend(resample(piece, counts[s]))
                    at += size
            else:
                pts = resample(outline + [outline[0]], n)
            per_frame[f] = [to_nuke(x, y, height) for x, y in pts]
        shapes.append({"name": name, "count": len(per_frame[frames[0]]), "frames": per_frame})
    return shapes


def load_roto_shapes(snapped_path, spacing=4.0):
    """roto_shapes() of a SNAPPED.json, using its SHOT.json when that file is there."""
    snapped = read_json(snapped_path, ["snapped"])
    shot = None
    if snapped.get("shot"):
        shot_path = resolve(snapped_path, snapped["shot"])
        if os.path.exists(shot_path):
            shot = read_json(shot_path, ["shot"])
    return snapped, roto_shapes(snapped, shot, spacing)


def tool_path(name, tools_dir=None):
    """A ccap tool: in @tools_dir, else $CCAP_TOOLS_DIR, else on PATH."""
    for folder in (tools_dir, os.environ.get("CCAP_TOOLS_DIR")):
        if folder:
            exe = os.path.join(folder, name)
            if os.path.isfile(exe):
                return exe
    return shutil.which(name)


def stage_command(stage, input_json, output_json, tools_dir=None, fields=None, centers=None, pins=None, init=None,
                  mattes=None, overlay=None, threads=None, extra=()):
    """The command line of one ccap stage, as the pipeline contract writes it.

    pretrack and solve need @fields (the distance-field folder); solve needs @centers. Defaults:
    beside @output_json ('fields', 'centers.json')."""
    if stage not in STAGES:
        raise CcapInputError(stage, "stage", "unknown stage (label, pretrack, solve, snap)")
    exe = tool_path(STAGES[stage]["tool"], tools_dir)
    if not exe:
        raise CcapInputError(STAGES[stage]["tool"], "tool", "not found: give tools_dir, set CCAP_TOOLS_DIR or PATH")
    out_dir = os.path.dirname(os.path.abspath(output_json))
    cmd = [exe, input_json, "-o", output_json]
    if stage in ("pretrack", "solve"):
        cmd += ["--fields", fields or os.path.join(out_dir, "fields")]
    if stage == "solve":
        cmd += ["--centers", centers or os.path.join(out_dir, "centers.json")]
        if pins:
            cmd += ["--pins", pins]
        if init:
            cmd += ["--init", init]
    if stage == "snap" and mattes:
        cmd += ["--mattes", mattes]
    if overlay:
        cmd += ["--overlay", overlay]
    if threads is not None:
        cmd += ["-j", str(int(threads))]
    return cmd + list(extra)


def run_stage(stage, input_json, output_json, quiet=True, **kwargs):
    """Runs one stage and waits. Raises CcapInputError with the tool's own one-line message on
    failure (exit 2: bad input, nothing written; exit 1: other failure). Returns the stderr text."""
    cmd = stage_command(stage, input_json, output_json, **kwargs)
    if quiet:
        cmd.append("--quiet")
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        lines = run.stderr.strip().splitlines()
        raise CcapInputError(input_json, STAGES[stage]["tool"],
                             "exit %d: %s" % (run.returncode, lines[-1] if lines else "no message"))
    return run.stderr


# =============================================================================================
# Nuke layer (needs Nuke; NOT tested without it)
# =============================================================================================
def _nuke():
    import nuke  # noqa: F401  (only inside Nuke)
    return nuke


def _vec2(x, y):
    """A key position for AnimControlPoint.addPositionKey: the curve library's CVec2
    (nuke.curvelib from Nuke 14, _curvelib before)."""
    try:
        from nuke import curvelib
    except ImportError:
        import _curvelib as curvelib
    return curvelib.CVec2(x, y)


def create_roto(snapped_path, spacing=4.0, node_class="Roto", node=None):
    """A Roto (or RotoPaint) node with one shape per part, keyed on every frame of the SNAPPED.json."""
    nuke = _nuke()
    import nuke.rotopaint as rp
    snapped, shapes = load_roto_shapes(snapped_path, spacing)
    w, h = snapped["image"]["width"], snapped["image"]["height"]
    if node is None:
        node = nuke.createNode(node_class, inpanel=False)
        node.setName("ccap_roto")
    fmt = "%d %d 1 ccap_%dx%d" % (w, h, w, h)
    nuke.addFormat(fmt)
    if "format" in node.knobs():
        node["format"].setValue("ccap_%dx%d" % (w, h))
    curves = node["curves"]
    layer = curves.rootLayer
    for sh in shapes:
        shape = rp.Shape(curves)
        shape.name = sh["name"]
        frames = sorted(sh["frames"])
        for X, Y in sh["frames"][frames[0]]:
            shape.append(rp.ShapeControlPoint(X, Y))
        for f in frames:
            for i, (X, Y) in enumerate(sh["frames"][f]):
                shape[i].center.addPositionKey(f, _vec2(X, Y))
        layer.append(shape)
    curves.changed()
    node["label"].setValue("ccap %s" % os.path.basename(snapped_path))
    return node


def create_reads(snapped_path):
    """Read nodes for the plates and (when written) the mattes of a SNAPPED.json."""
    nuke = _nuke()
    snapped = read_json(snapped_path, ["snapped"])
    frames = sorted(int(k) for k in snapped["frames"])
    out = []
    for key in ("plates", "mattes"):
        if key in snapped:
            r = nuke.nodes.Read(file=nuke_pattern(resolve(snapped_path, snapped[key])).replace(os.sep, "/"),
                                first=frames[0], last=frames[-1], origfirst=frames[0], origlast=frames[-1])
            r.setName("ccap_" + key)
            out.append(r)
    return out


def create_stage_node(stage, input_json, output_json, **kwargs):
    """A NoOp holding the stage's files with a 'Run' button (a script node for the farm or the artist)."""
    nuke = _nuke()
    n = nuke.nodes.NoOp(name="ccap_" + stage)
    n.addKnob(nuke.Tab_Knob("ccap"))
    n.addKnob(nuke.String_Knob("ccap_stage", "stage", stage))
    n.addKnob(nuke.File_Knob("ccap_input", "input"))
    n.addKnob(nuke.File_Knob("ccap_output", "output"))
    n.addKnob(nuke.String_Knob("ccap_tools", "tools folder", kwargs.pop("tools_dir", "") or ""))
    n["ccap_input"].setValue(input_json)
    n["ccap_output"].setValue(output_json)
    n.addKnob(nuke.PyScript_Knob("ccap_run", "Run", "import ccap_nuke; ccap_nuke.run_stage_node(nuke.thisNode())"))
    return n


def run_stage_node(node):
    """The 'Run' button of create_stage_node: runs the stage, shows the tool's message on failure."""
    nuke = _nuke()
    try:
        run_stage(node["ccap_stage"].value(), node["ccap_input"].value(), node["ccap_output"].value(),
                  tools_dir=node["ccap_tools"].value() or None)
    except CcapInputError as e:
        nuke.message(str(e))
        return False
    return True
