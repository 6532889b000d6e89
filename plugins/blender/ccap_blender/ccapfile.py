"""ccap files for the Blender add-on: reading, checking, the pixel <-> Blender mapping, PINS.json.

Pure Python (no bpy), so it can be tested with plain python3 too.

Mapping (documented in plugins/README.md): ccap pixels have pixel centres at integer coordinates,
origin at the top-left of the display window, y down. In the import's root space (the "ccap ..."
empty, one Blender unit = one pixel before the root's scale) a pixel (x, y) sits at

    X = x + 0.5,   Y = H - 0.5 - y,   Z = 0

so the plate covers [0, W] x [0, H] with its bottom-left corner at the root's origin, y up.
"""

import colorsys
import hashlib
import json
import math
import os
import re
import tempfile

# Highest version of each kind this add-on reads.
MAX_VERSION = {"snapped": 1, "solved": 1, "shot": 1, "pins": 1}


class CcapInputError(Exception):
    """A bad ccap file: the text is 'FILE: FIELD-OR-FRAME: message', as the ccap tools print it."""

    def __init__(self, path, where, message):
        super().__init__("%s: %s: %s" % (path, where, message))
        self.path, self.where, self.message = path, where, message


# ---------------------------------------------------------------------------------------------
# Mapping
def px_to_local(x, y, height):
    """ccap pixel (x right, y down, centres at integers) -> root-space (X, Y, 0), y up."""
    return (x + 0.5, height - 0.5 - y, 0.0)


def local_to_px(X, Y, height):
    """Inverse of px_to_local."""
    return (X - 0.5, height - 0.5 - Y)


def part_colour(index):
    """RGB in 0..1 close to render.hpp partColour (golden-angle hues), so parts match the overlays."""
    hue = math.fmod(index * 137.50776405, 360.0) / 360.0
    sat = (200 + (index % 2) * 55) / 255.0
    return colorsys.hsv_to_rgb(hue, sat, 1.0)


# ---------------------------------------------------------------------------------------------
# Reading and checking
def file_sha1(path):
    with open(path, "rb") as f:
        return hashlib.sha1(f.read()).hexdigest()


def read_json(path, kinds):
    """Reads a ccap JSON file whose "ccap" is one of @kinds and whose version this add-on reads."""
    try:
        with open(path, "r", encoding="utf-8") as f:
            data = json.load(f)
    except FileNotFoundError:
        raise CcapInputError(path, "file", "not found")
    except (OSError, UnicodeDecodeError) as e:
        raise CcapInputError(path, "file", "cannot read (%s)" % e)
    except json.JSONDecodeError as e:
        raise CcapInputError(path, "line %d column %d" % (e.lineno, e.colno), "not JSON (%s)" % e.msg)
    if not isinstance(data, dict) or "ccap" not in data:
        raise CcapInputError(path, "/ccap", "not a ccap file (no \"ccap\" kind)")
    kind = data["ccap"]
    if kind not in kinds:
        raise CcapInputError(path, "/ccap", "is \"%s\", expected %s" % (kind, " or ".join('"%s"' % k for k in kinds)))
    version = data.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise CcapInputError(path, "/version", "missing or not a positive integer")
    if version > MAX_VERSION[kind]:
        raise CcapInputError(path, "/version", "%s version %d is newer than this add-on reads (%d): upgrade the ccap add-on"
                             % (kind, version, MAX_VERSION[kind]))
    CHECKS[kind](path, data)
    return data


def _is_num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_int(v):
    return isinstance(v, int) and not isinstance(v, bool)


def _need(path, cond, where, message):
    if not cond:
        raise CcapInputError(path, where, message)


def _check_xy_list(path, pts, where, min_items):
    _need(path, isinstance(pts, list) and len(pts) >= min_items, where, "expected a list of at least %d [x, y]" % min_items)
    for i, p in enumerate(pts):
        _need(path, isinstance(p, list) and len(p) == 2 and _is_num(p[0]) and _is_num(p[1]),
              "%s/%d" % (where, i), "expected [x, y] of finite numbers")


def _check_image(path, data):
    img = data.get("image")
    _need(path, isinstance(img, dict) and _is_int(img.get("width")) and _is_int(img.get("height"))
          and img["width"] >= 1 and img["height"] >= 1, "/image", "expected {\"width\", \"height\"} positive integers")


def _check_frames_keys(path, frames):
    _need(path, isinstance(frames, dict) and len(frames) > 0, "/frames", "expected a non-empty object of frames")
    for k in frames:
        _need(path, re.fullmatch(r"-?[0-9]+", k) is not None, "/frames/" + k, "frame key is not an integer")


def _check_snapped(path, d):
    for field in ("plates", "parts", "frames"):
        _need(path, field in d, "/" + field, "missing")
    _check_image(path, d)
    parts = d["parts"]
    _need(path, isinstance(parts, list) and parts and all(isinstance(p, str) and p for p in parts), "/parts",
          "expected a non-empty list of part names")
    _need(path, len(set(parts)) == len(parts), "/parts", "part names are not unique")
    _check_frames_keys(path, d["frames"])
    for k, fr in d["frames"].items():
        where = "/frames/" + k
        _need(path, isinstance(fr, dict) and isinstance(fr.get("parts"), list), where + "/parts", "missing")
        _need(path, len(fr["parts"]) == len(parts), where + "/parts",
              "%d parts, the file lists %d" % (len(fr["parts"]), len(parts)))
        for i, p in enumerate(fr["parts"]):
            _need(path, isinstance(p, dict) and p.get("name") == parts[i], "%s/parts/%d/name" % (where, i),
                  "expected \"%s\" (the order of /parts)" % parts[i])
            _check_xy_list(path, p.get("outline"), "%s/parts/%d/outline" % (where, i), 2)


def _check_solved(path, d):
    for field in ("shot", "frames"):
        _need(path, field in d, "/" + field, "missing")
    _need(path, isinstance(d["shot"], str) and d["shot"], "/shot", "expected the SHOT.json path")
    _check_frames_keys(path, d["frames"])
    n = None
    for k, fr in d["frames"].items():
        where = "/frames/" + k
        _need(path, isinstance(fr, dict), where, "expected an object")
        _check_xy_list(path, fr.get("xy"), where + "/xy", 1)
        st = fr.get("state")
        _need(path, isinstance(st, list) and len(st) == len(fr["xy"]) and all(s in ("key", "pin", "solved") for s in st),
              where + "/state", "expected one of key/pin/solved per point")
        n = len(fr["xy"]) if n is None else n
        _need(path, len(fr["xy"]) == n, where + "/xy", "%d points, other frames have %d" % (len(fr["xy"]), n))


def _check_shot(path, d):
    for field in ("plates", "frames", "keys", "points", "parts"):
        _need(path, field in d, "/" + field, "missing")
    _check_image(path, d)
    n = len(d["points"]) if isinstance(d["points"], list) else -1
    _need(path, n > 0, "/points", "expected a non-empty list")
    _need(path, isinstance(d["keys"], list) and all(_is_int(k) for k in d["keys"]), "/keys", "expected frame numbers")
    fr = d["frames"]
    _need(path, isinstance(fr, list) and len(fr) == 2 and all(_is_int(f) for f in fr) and fr[0] <= fr[1], "/frames",
          "expected [first, last]")
    _need(path, isinstance(d["parts"], list) and d["parts"], "/parts", "expected a non-empty list")
    for i, p in enumerate(d["parts"]):
        _need(path, isinstance(p, dict) and isinstance(p.get("name"), str), "/parts/%d/name" % i, "missing")
        pts = p.get("points")
        _need(path, isinstance(pts, list) and len(pts) >= 3 and all(_is_int(q) and 0 <= q < n for q in pts),
              "/parts/%d/points" % i, "expected at least 3 point indices below %d" % n)


def _check_pins(path, d):
    pins = d.get("pins")
    _need(path, isinstance(pins, list), "/pins", "expected a list")
    for i, p in enumerate(pins):
        where = "/pins/%d" % i
        _need(path, isinstance(p, dict), where, "expected an object")
        _need(path, _is_int(p.get("frame")), where + "/frame", "expected an integer")
        _need(path, _is_int(p.get("point")) and p["point"] >= 0, where + "/point", "expected a point index")
        xy = p.get("xy")
        _need(path, isinstance(xy, list) and len(xy) == 2 and all(_is_num(v) for v in xy), where + "/xy",
              "expected [x, y] of finite numbers")


CHECKS = {"snapped": _check_snapped, "solved": _check_solved, "shot": _check_shot, "pins": _check_pins}


def resolve(json_path, rel):
    """A path inside a ccap JSON file is relative to that file's folder."""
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


def frame_path(pattern, frame):
    """Expands a ccap frame pattern ('####', '#', '@@@', '%04d', '$F4', 'plate.1-12#.exr', ...)."""
    m, width = _frame_token(pattern)
    if not m:
        return pattern
    num = ("-" if frame < 0 else "") + str(abs(frame)).zfill(width)
    return pattern[:m.start()] + num + pattern[m.end():]


def sorted_frames(frames_obj):
    return sorted(int(k) for k in frames_obj)


def load_solved(path):
    """SOLVED.json plus its SHOT.json (the parts and keys are only there). Returns (solved, shot)."""
    solved = read_json(path, ["solved"])
    shot_path = resolve(path, solved["shot"])
    shot = read_json(shot_path, ["shot"])
    n = len(shot["points"])
    for k, fr in solved["frames"].items():
        _need(path, len(fr["xy"]) == n, "/frames/%s/xy" % k,
              "%d points, %s has %d: SOLVED.json and SHOT.json do not match" % (len(fr["xy"]), shot_path, n))
    return solved, shot


# ---------------------------------------------------------------------------------------------
# PINS.json
def key_frames(solved, shot):
    """Frames the solve must not pin: the shot's keys (and any frame whose points are all keys)."""
    keys = set(shot.get("keys", []))
    for k, fr in solved["frames"].items():
        if all(s == "key" for s in fr["state"]):
            keys.add(int(k))
    return keys


def previous_pins(solved):
    """Pins already in SOLVED.json (state "pin"): (frame, point) -> [x, y]."""
    out = {}
    for k, fr in solved["frames"].items():
        for i, s in enumerate(fr["state"]):
            if s == "pin":
                out[(int(k), i)] = list(fr["xy"][i])
    return out


def make_pins(solved, shot, positions, tolerance=0.01, keep_previous=True):
    """Pins from the positions an artist left in the scene.

    @positions: (frame, point) -> (x, y) in ccap pixels, for any frames/points (typically all).
    A point becomes a pin on an intermediate frame when it is more than @tolerance px from its
    SOLVED.json position there, or when it was a pin already (@keep_previous) - pins are what the
    next solve must honour, so a pin the artist did not touch stays. xy is rounded to 1/1000 px.
    Returns (pins sorted by frame then point, warnings).
    """
    keys = key_frames(solved, shot)
    prev = previous_pins(solved) if keep_previous else {}
    pins, warnings = {}, []
    for (frame, point), (x, y) in sorted(positions.items()):
        fr = solved["frames"].get(str(frame))
        if fr is None or point >= len(fr["xy"]):
            continue
        sx, sy = fr["xy"][point]
        moved = math.hypot(x - sx, y - sy) > tolerance
        if frame in keys:
            if moved:
                warnings.append("point %d moved on key frame %d: ignored (key frames come from RIG.json)" % (point, frame))
            continue
        if moved or (frame, point) in prev:
            pins[(frame, point)] = [round(x, 3), round(y, 3)]
    for fp, xy in prev.items():  # previous pins whose positions were not given
        pins.setdefault(fp, [round(xy[0], 3), round(xy[1], 3)])
    out = [{"frame": f, "point": p, "xy": pins[(f, p)]} for (f, p) in sorted(pins)]
    return out, warnings


def check_pins_semantics(pins_doc, solved, shot, where="PINS.json"):
    """The checks ccap-solve makes (docs/formats.md, PINS.json): raises CcapInputError."""
    _check_pins(where, pins_doc)
    _need(where, pins_doc.get("ccap") == "pins" and pins_doc.get("version") == 1, "/ccap", "expected pins version 1")
    first, last = shot["frames"]
    keys = set(shot["keys"])
    n = len(shot["points"])
    seen = set()
    for i, p in enumerate(pins_doc["pins"]):
        w = "/pins/%d" % i
        _need(where, first <= p["frame"] <= last, w + "/frame", "frame %d outside the shot" % p["frame"])
        _need(where, p["frame"] not in keys, w + "/frame", "frame %d is a key frame" % p["frame"])
        _need(where, p["point"] < n, w + "/point", "unknown point %d" % p["point"])
        _need(where, (p["frame"], p["point"]) not in seen, w, "second pin for point %d on frame %d" % (p["point"], p["frame"]))
        seen.add((p["frame"], p["point"]))


def dumps_pins(pins):
    """PINS.json text in ccap's layout: one pin a line."""
    lines = ['  {"frame": %d, "point": %d, "xy": [%s, %s]}' % (p["frame"], p["point"], _num(p["xy"][0]), _num(p["xy"][1]))
             for p in pins]
    body = ",\n".join(lines)
    return '{\n  "ccap": "pins",\n  "version": 1,\n  "pins": [%s]\n}\n' % (("\n" + body + "\n  ") if pins else "")


def _num(v):
    return json.dumps(float(v))


def write_text_atomic(path, text):
    """Temporary file in the same folder, then rename: readers never see half a file."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".ccap-", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
