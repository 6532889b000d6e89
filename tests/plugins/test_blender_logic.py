"""The bpy-free part of the Blender add-on (plugins/blender/ccap_blender/ccapfile.py), with plain python3.

python3 tests/plugins/test_blender_logic.py

Runs without Blender, so the PINS logic is checked even where Blender is not installed.
"""

import json
import os
import shutil
import sys
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.dont_write_bytecode = True  # no __pycache__ in the source tree
sys.path.insert(0, os.path.normpath(os.path.join(HERE, "..", "..", "plugins", "blender", "ccap_blender")))
sys.path.insert(0, HERE)
import ccapfile as cf  # noqa: E402  (the module imports no bpy)
import mini_schema  # noqa: E402

with open(os.path.join(HERE, "..", "..", "data", "schema", "pins.schema.json")) as _f:
    PINS_SCHEMA = json.load(_f)


def shot_and_solved():
    """4 points, frames 1-4, keys 1 and 4; point 2 pinned on frame 3."""
    shot = {"ccap": "shot", "version": 1, "plates": "p.####.png", "image": {"width": 20, "height": 10},
            "frames": [1, 4], "keys": [1, 4], "points": [{}, {}, {}, {}],
            "parts": [{"name": "a", "points": [0, 1, 2, 3]}]}
    frames = {}
    for f in range(1, 5):
        st = ["key"] * 4 if f in (1, 4) else ["solved"] * 4
        if f == 3:
            st[2] = "pin"
        frames[str(f)] = {"xy": [[1.0 + f, 1.0], [5.0 + f, 1.0], [5.0 + f, 5.0], [1.0 + f, 5.0]], "state": st}
    solved = {"ccap": "solved", "version": 1, "shot": "shot.json", "options": {}, "subsequences": [], "frames": frames}
    return shot, solved


def positions_of(solved):
    return {(int(f), i): tuple(xy) for f, fr in solved["frames"].items() for i, xy in enumerate(fr["xy"])}


class Mapping(unittest.TestCase):
    def test_mapping(self):
        self.assertEqual(cf.px_to_local(0, 0, 10), (0.5, 9.5, 0.0))
        self.assertEqual(cf.px_to_local(-0.5, 9.5, 10), (0.0, 0.0, 0.0))   # bottom-left corner = root origin
        self.assertEqual(cf.local_to_px(*cf.px_to_local(3.25, 7.75, 10)[:2], 10), (3.25, 7.75))

    def test_frame_path(self):
        self.assertEqual(cf.frame_path("a/shot.####.png", 1001), "a/shot.1001.png")
        self.assertEqual(cf.frame_path("shot.######.exr", 7), "shot.000007.exr")
        self.assertEqual(cf.frame_path("shot.%04d.png", 12), "shot.0012.png")
        self.assertEqual(cf.frame_path("shot.%d.png", 12), "shot.12.png")
        self.assertEqual(cf.frame_path("shot.##.png", 1001), "shot.1001.png")   # longer than the padding: in full
        # oiiotool's wildcards, as the tools read them (tests/test_sequence.cpp has the same cases).
        self.assertEqual(cf.frame_path("plate.#.exr", 7), "plate.0007.exr")
        self.assertEqual(cf.frame_path("plate.@@@.exr", 7), "plate.007.exr")
        self.assertEqual(cf.frame_path("plate.#@@.exr", 7), "plate.000007.exr")
        self.assertEqual(cf.frame_path("plate.$F4.exr", 7), "plate.0007.exr")
        self.assertEqual(cf.frame_path("plate.$F.exr", 7), "plate.7.exr")
        self.assertEqual(cf.frame_path("plate.$FF.exr", 7), "plate.$FF.exr")
        self.assertEqual(cf.frame_path("plate_${F3}_v2.exr", 12), "plate_012_v2.exr")
        self.assertEqual(cf.frame_path("plate_$F3_v2.exr", 7), "plate_$F3_v2.exr")
        self.assertEqual(cf.frame_path("/mnt/$Foo/p.#.exr", 7), "/mnt/$Foo/p.0007.exr")
        self.assertEqual(cf.frame_path("plate.1001-1012#.exr", 1005), "plate.1005.exr")
        self.assertEqual(cf.frame_path("shot-1001.#.exr", 2), "shot-1001.0002.exr")


class Pins(unittest.TestCase):
    def setUp(self):
        self.shot, self.solved = shot_and_solved()

    def test_nothing_moved_keeps_previous_pins_only(self):
        pins, warnings = cf.make_pins(self.solved, self.shot, positions_of(self.solved))
        self.assertEqual(pins, [{"frame": 3, "point": 2, "xy": [8.0, 5.0]}])
        self.assertEqual(warnings, [])
        pins, _ = cf.make_pins(self.solved, self.shot, positions_of(self.solved), keep_previous=False)
        self.assertEqual(pins, [])

    def test_moves(self):
        pos = positions_of(self.solved)
        pos[(2, 1)] = (7.0 + 0.5, 1.0 - 0.25)          # moved: a pin
        pos[(3, 0)] = (4.0 + 0.004, 1.0)               # within 0.01 px: not a pin
        pos[(3, 2)] = (8.1234567, 5.5)                 # a previous pin moved again: new xy, rounded
        pos[(1, 3)] = (0.0, 0.0)                       # key frame: warning only
        pins, warnings = cf.make_pins(self.solved, self.shot, pos)
        self.assertEqual(pins, [{"frame": 2, "point": 1, "xy": [7.5, 0.75]},
                                {"frame": 3, "point": 2, "xy": [8.123, 5.5]}])
        self.assertEqual(len(warnings), 1)
        self.assertIn("key frame 1", warnings[0])

    def test_previous_pin_kept_when_not_given(self):
        pins, _ = cf.make_pins(self.solved, self.shot, {})
        self.assertEqual(pins, [{"frame": 3, "point": 2, "xy": [8.0, 5.0]}])

    def test_file_round_trip(self):
        pos = positions_of(self.solved)
        pos[(2, 0)] = (10.0, 2.5)
        pins, _ = cf.make_pins(self.solved, self.shot, pos)
        text = cf.dumps_pins(pins)
        doc = json.loads(text)
        self.assertEqual(doc, {"ccap": "pins", "version": 1, "pins": pins})
        mini_schema.validate(doc, PINS_SCHEMA)
        cf.check_pins_semantics(doc, self.solved, self.shot)
        self.assertEqual(json.loads(cf.dumps_pins([])), {"ccap": "pins", "version": 1, "pins": []})
        d = tempfile.mkdtemp()
        try:
            path = os.path.join(d, "sub", "pins.json")
            cf.write_text_atomic(path, text)
            self.assertEqual(cf.read_json(path, ["pins"])["pins"], pins)
            self.assertEqual(os.listdir(os.path.dirname(path)), ["pins.json"])   # no temporary left
        finally:
            shutil.rmtree(d)

    def test_semantics_refusals(self):
        def doc(*pins):
            return {"ccap": "pins", "version": 1, "pins": [{"frame": f, "point": p, "xy": [1.0, 2.0]} for f, p in pins]}
        for bad, msg in (((1, 0),), "key frame"), (((9, 0),), "outside the shot"), (((2, 7),), "unknown point"), \
                         (((2, 0), (2, 0)), "second pin"):
            with self.assertRaisesRegex(cf.CcapInputError, msg):
                cf.check_pins_semantics(doc(*bad), self.solved, self.shot)
        with self.assertRaises(ValueError):
            mini_schema.validate({"ccap": "pins", "version": 1, "pins": [{"frame": 2, "point": 0}]}, PINS_SCHEMA)


class Reading(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp()

    def tearDown(self):
        shutil.rmtree(self.dir)

    def write(self, name, text):
        path = os.path.join(self.dir, name)
        with open(path, "w") as f:
            f.write(text if isinstance(text, str) else json.dumps(text))
        return path

    def test_errors(self):
        shot, solved = shot_and_solved()
        cases = [
            (self.write("a.json", "{"), "not JSON"),
            (self.write("b.json", {"x": 1}), "/ccap: not a ccap file"),
            (self.write("c.json", shot), '/ccap: is "shot", expected "snapped" or "solved"'),
            (self.write("d.json", dict(solved, version=3)), "/version: solved version 3 is newer .*upgrade"),
            (self.write("e.json", dict(solved, version="1")), "/version: missing"),
            (os.path.join(self.dir, "none.json"), "file: not found"),
        ]
        bad = json.loads(json.dumps(solved))
        bad["frames"]["2"]["state"][1] = "moved"
        cases.append((self.write("f.json", bad), "/frames/2/state"))
        bad = json.loads(json.dumps(solved))
        bad["frames"]["3"]["xy"].pop()
        cases.append((self.write("g.json", bad), "/frames/3"))
        for path, msg in cases:
            with self.assertRaisesRegex(cf.CcapInputError, msg):
                cf.read_json(path, ["snapped", "solved"])

    def test_solved_needs_matching_shot(self):
        shot, solved = shot_and_solved()
        self.write("shot.json", shot)
        path = self.write("solved.json", solved)
        s, sh = cf.load_solved(path)
        self.assertEqual(len(sh["points"]), 4)
        shot["points"].append({})
        shot["parts"][0]["points"].append(4)
        self.write("shot.json", shot)
        with self.assertRaisesRegex(cf.CcapInputError, "do not match"):
            cf.load_solved(path)


if __name__ == "__main__":
    unittest.main(verbosity=2)
